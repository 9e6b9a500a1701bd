"""Encoder noise in the C PD loop (runtime_c/mg_loop.c; docs/runtime.md "Encoder noise").

References: published test vectors of splitmix64 and xoshiro256**; a plain-Python rewrite
of the generator (modelgen.checks.refsim.encoder_normals) that must give the C's normals
bit for bit; the normal distribution (moments and scipy's Kolmogorov-Smirnov test) for
the draws; the numpy loop refsim.PDLoop fed the same noise sequence for a noisy run;
digests of the runtime's output from before the noise existed for noise = 0.
"""
import ctypes
import hashlib
import json
import math

import numpy as np
import pytest

from modelgen.checks import refsim
from modelgen.cli import main
from modelgen.description import spec
from modelgen.native.cabi import Rng, StatusError
from modelgen.native.runtime import Runtime
from modelgen.planar import kinematics
from modelgen.studies import manoeuvres
from modelgen.studies import simulate as S

SL = spec.load("single-link")
K, TS = 400, 1e-3


@pytest.fixture(scope="module")
def rt():
    return Runtime(SL)


def _synthetic():
    t = np.arange(K) * TS
    return ((0.5 * np.sin(2 * np.pi * 2 * t))[:, None], (0.3 * np.sin(2 * np.pi * t))[:, None],
            (0.3 * 2 * np.pi * np.cos(2 * np.pi * t))[:, None])


def _digest(o):
    return hashlib.sha256(b"".join(np.ascontiguousarray(o[k]).tobytes()
                                   for k in ("tau", "p_tip", "q"))).hexdigest()


# ------------------------------------------------------------------ the generator

def test_generator_matches_published_vectors(rt):
    L = rt.lib
    L.mg_rng_seed.argtypes = [ctypes.POINTER(Rng), ctypes.c_uint64]
    L.mg_rng_next.argtypes = [ctypes.POINTER(Rng)]
    L.mg_rng_next.restype = ctypes.c_uint64
    g = Rng()
    L.mg_rng_seed(ctypes.byref(g), 0)
    # splitmix64 from 0: its first outputs (the reference implementation's)
    assert g.s[0] == 0xE220A8397B1DCDAF and g.s[1] == 0x6E789E6AA1B965F4
    assert g.s[2] == 0x06C45D188009454F and g.s[3] == 0xF88BB8A8724C81EC
    assert g.has_spare == 0
    # xoshiro256** 1.0 from the state {1, 2, 3, 4}
    g.s[0], g.s[1], g.s[2], g.s[3] = 1, 2, 3, 4
    got = [L.mg_rng_next(ctypes.byref(g)) for _ in range(4)]
    assert got == [11520, 0, 1509978240, 1215971899390074240]


@pytest.mark.parametrize("seed", [0, 1, 42, 2**63 - 1, 2**64 - 1])
def test_c_normals_equal_the_python_rewrite_bit_for_bit(rt, seed):
    c = rt.normals(seed, 2001)                 # odd: the last pair's sine is left over
    assert np.array_equal(c, refsim.encoder_normals(seed, 2001))
    assert np.all(np.isfinite(c)) and np.abs(c).max() < math.sqrt(-2 * math.log(2.0**-53))


def test_c_normals_are_standard_normal(rt):
    from scipy import stats
    N = 400_000
    z = rt.normals(2026, N)
    # 5 sigma of each estimator: mean 1/sqrt(N), std ~ 1/sqrt(2N), P(|z|<1) binomial
    assert abs(z.mean()) < 5 / math.sqrt(N)
    assert abs(z.std() - 1) < 5 / math.sqrt(2 * N)
    p1 = 0.6826894921370859
    assert abs(np.mean(np.abs(z) < 1) - p1) < 5 * math.sqrt(p1 * (1 - p1) / N)
    assert abs(np.mean(z ** 3)) < 5 * math.sqrt(15 / N)        # skew: var(z^3) = 15
    assert stats.kstest(z, "norm").pvalue > 1e-6
    # consecutive draws (the cos and sin of one pair, and across pairs) uncorrelated
    assert abs(np.corrcoef(z[:-1], z[1:])[0, 1]) < 5 / math.sqrt(N)
    assert not np.array_equal(z[:1000], rt.normals(2027, 1000))


# ------------------------------------------------------------------ noise = 0

# noise = 0 must leave the loop as it was. When the noise was added, the outputs of these
# replays were compared bit for bit with the runtime from before the change (sha256 of
# tau, p_tip, q: equal); a stored digest would tie the suite to one compiler and libm, so
# what stays here is the part that does not: without noise the seed is never read, and
# passing noise = 0 explicitly is the default run, bit for bit.
@pytest.mark.parametrize("case, kw", [("exact", {}),
                                      ("quantised", {"quantum": 2 * np.pi / 4000,
                                                     "tau_max": 1.0})])
def test_noise_zero_ignores_the_seed_and_is_the_default_run(rt, case, kw):
    tf, td, tdd = _synthetic()
    ref = _digest(rt.replay(tf, td, tdd, [0.0], TS, [15.0], [25.0], **kw))
    for seed in (0, 99):
        o = rt.replay(tf, td, tdd, [0.0], TS, [15.0], [25.0], noise=0.0, seed=seed, **kw)
        assert _digest(o) == ref, f"{case}: noise = 0 with seed {seed} changed the output"


def test_tiny_noise_with_quantisation_is_the_quantised_run(rt):
    """A noise far below the encoder resolution: the same measured angles, and the rate
    path is the quantised one either way, so the same bits."""
    tf, td, tdd = _synthetic()
    kw = dict(quantum=2 * np.pi / 4000, tau_max=1.0)
    a = rt.replay(tf, td, tdd, [0.0], TS, [15.0], [25.0], **kw)
    b = rt.replay(tf, td, tdd, [0.0], TS, [15.0], [25.0], noise=1e-300, seed=5, **kw)
    assert _digest(a) == _digest(b)


# ------------------------------------------------------------------ the loop's noise

def test_loop_adds_sigma_times_the_stream_and_differentiates_it(rt):
    """Kp = 1, Kd = 0, zero references: tau_k = -theta_m,k, so theta_m - theta is the
    noise the loop added; Kp = 0, Kd = 1: tau_k = -(theta_m,k - theta_m,k-1) / Ts."""
    sigma, seed = 2e-3, 77
    z = sigma * refsim.encoder_normals(seed, K).reshape(K, 1)
    zero = np.zeros((K, 1))
    o = rt.replay(zero, zero, zero, [0.1], TS, [1.0], [0.0], noise=sigma, seed=seed)
    th = o["q"][:, :1]
    added = -o["tau"] - th
    # theta_m = theta + z rounded once: |error| <= ulp(theta_m) ~ 2.2e-16 |theta_m|
    np.testing.assert_allclose(added, z, rtol=0, atol=4e-16 * (np.abs(th).max() + 1e-2))
    o = rt.replay(zero, zero, zero, [0.1], TS, [0.0], [1.0], noise=sigma, seed=seed)
    thm = o["q"][:, :1] + z
    assert o["tau"][0, 0] == 0.0                           # no previous measurement
    rate = np.diff(thm, axis=0) / TS
    np.testing.assert_allclose(-o["tau"][1:], rate, rtol=0, atol=1e-12 * np.abs(rate).max()
                               + 4e-16 * 0.2 / TS)
    assert abs(np.std(rate) / (math.sqrt(2) * sigma / TS) - 1) < 5 / math.sqrt(K)


def test_noisy_c_run_matches_the_numpy_loop_fed_the_same_sequence(rt):
    tr = manoeuvres.get("single-link-slew", SL)
    n = 600
    samples = (tr.p[:n], tr.pd[:n], tr.pdd[:n])
    th0 = kinematics.ik(SL, tr.p[0])
    sigma, seed = 1e-4, 7
    c = rt.simulate(samples, theta0=th0, params={"mu": 0.75, "lambda": 30, "damping": 0.03, "joint_damping": 0.01},
                    Kp=[15.0], Kd=[25.0], noise=sigma, seed=seed)
    ff = dict(tau_ff=c["tau_ff"], theta_d=c["theta_d"], thetad_d=c["thetad_d"])
    seq = sigma * refsim.encoder_normals(seed, n).reshape(n, 1)
    loop = refsim.PDLoop(SL, [15.0], [25.0], TS, th0, D=None, noise=seq)
    ref = np.array([np.concatenate([a[0], a[1]]) for a in
                    (loop.step(ff["tau_ff"][k], ff["theta_d"][k], ff["thetad_d"][k])
                     for k in range(n))])
    tau_r, p_r = ref[:, :1], ref[:, 1:2]
    # the noise moves the torque by Kd sqrt(2) sigma / Ts ~ 3.5 N m per tick: compared at
    # the arithmetic's level (the deterministic loop matches to 1e-8, test_runtime.py)
    scale = np.abs(tau_r).max()
    assert np.abs(c["tau"] - tau_r).max() < 1e-8 * scale
    assert np.abs(c["p_tip"] - p_r).max() < 1e-8 * np.abs(p_r).max()
    # and the noise mattered: the run without it is far away
    c0 = rt.simulate(samples, theta0=th0, params={"mu": 0.75, "lambda": 30, "damping": 0.03, "joint_damping": 0.01},
                     Kp=[15.0], Kd=[25.0])
    assert np.abs(c0["tau"] - tau_r).max() > 1e3 * 1e-8 * scale


def test_same_seed_same_bits_other_seed_other_run():
    s = lambda seed: S.Settings(noise=1e-4, seed=seed)                   # noqa: E731
    a, b, c = (S.run(SL, "single-link-slew", s(x)) for x in (3, 3, 4))
    for k in ("tau", "p_tip", "q"):
        assert np.array_equal(a.out[k], b.out[k])
    assert not np.array_equal(a.out["tau"], c.out["tau"])
    j = S.as_json(a)["settings"]
    assert j["noise"] == 1e-4 and j["seed"] == 3
    assert "encoder noise: standard deviation 0.0001 rad" in S.table(a)


@pytest.mark.parametrize("noise, status", [(-1e-3, "bad argument"),
                                           (float("nan"), "non-finite")])
def test_c_refuses_a_bad_noise(rt, noise, status):
    tf, td, tdd = _synthetic()
    with pytest.raises(StatusError) as e:
        rt.replay(tf, td, tdd, [0.0], TS, [15.0], [25.0], noise=noise)
    assert status in str(e.value)


# ------------------------------------------------------------------ command line

def _refused(capsys, argv, *words):
    with pytest.raises(SystemExit) as e:
        raise SystemExit(main(argv))
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    for w in words:
        assert w in err, (w, err)


SIM = ["simulate", "single-link", "--manoeuvre", "single-link-slew"]


@pytest.mark.parametrize("extra, word", [
    (["--noise", "-1e-4"], "--noise"), (["--noise", "nan"], "--noise"),
    (["--noise", "2"], "--noise: 2.0 is outside [0, 1] rad"),
    (["--seed", "3"], "--seed 3: applies with --noise > 0"),
    (["--noise", "0", "--seed", "3"], "--seed 3"),
    (["--noise", "1e-4", "--seed", "-1"], "--seed"),
    (["--noise", "1e-4", "--seed", str(2**64)], "--seed"),
    (["--noise", "1e-4", "--seed", "1.5"], "--seed")])
def test_cli_refuses_bad_noise_and_seed(capsys, tmp_path, extra, word):
    _refused(capsys, SIM + extra + ["--out", str(tmp_path / "o")], word)
    assert not (tmp_path / "o").exists()


def test_cli_noise_and_seed_reach_the_run(capsys):
    assert main(SIM + ["--noise", "1e-4", "--seed", "3", "--json"]) == 0
    j = json.loads(capsys.readouterr().out)
    assert j["settings"]["noise"] == 1e-4 and j["settings"]["seed"] == 3
    ref = S.run(SL, "single-link-slew", S.Settings(noise=1e-4, seed=3))
    assert j["closed_loop"]["L2"]["angle"] == float(ref.cl_metrics["L2"][0])


# ------------------------------------------------------------------ sweep

MC = """
[sweep]
design = "random"
seed = 5
chunk = 2
samples = 4

[fixed]
robot = "single-link"
manoeuvre = "single-link-slew"

[dims.noise]
values = [1e-4]
"""


def test_sweep_noise_dimension_is_a_monte_carlo_over_the_row_seeds(tmp_path):
    pytest.importorskip("pyarrow")
    from modelgen.studies import sweep
    p = tmp_path / "mc.toml"
    p.write_text(MC)
    sweep.sweep(p, tmp_path / "a", workers=0, progress=False)
    t = sweep.read(tmp_path / "a").to_pydict()
    assert t["status"] == ["ok"] * 4 and t["noise"] == [1e-4] * 4
    assert len(set(t["seed"])) == 4 and len(set(t["cl_L2_tip"])) == 4
    # a row is its own simulate run with the row's seed, bit for bit
    i = 2
    res = S.run(SL, "single-link-slew", S.Settings(noise=1e-4, seed=t["seed"][i]))
    assert t["cl_L2_angle"][i] == float(res.cl_metrics["L2"][0])
    # the same spec again: the same rows
    sweep.sweep(p, tmp_path / "b", workers=0, progress=False)
    u = sweep.read(tmp_path / "b").to_pydict()
    assert u["cl_L2_tip"] == t["cl_L2_tip"] and u["seed"] == t["seed"]


@pytest.mark.parametrize("seed", [-1, 2**64, 1.5])
def test_python_refuses_a_seed_c_would_wrap(rt, seed):
    tf, td, tdd = _synthetic()
    with pytest.raises(ValueError, match="seed"):
        rt.replay(tf, td, tdd, [0.0], TS, [15.0], [25.0], noise=1e-4, seed=seed)
