"""Joint friction, the drive's current-loop lag and the one-sample computation delay in
the PD loop's plant (runtime_c/mg_loop.c; docs/runtime.md "Friction,
drive lag and delay").

- C against the numpy reference (refsim.PDLoop, written from docs/runtime.md, full
  (2n + N)-state stage systems) sample by sample, with every combination of effects;
- the C's default sub-steps against refsim's classical RK4 at 64 small steps per tick
  (a different integrator: the W-method's own error with steep friction);
- analytic cases on one rigid joint of inertia J: viscous friction under a constant
  torque (w -> tau/b, exponentially with the time constant J/b); the smooth Coulomb
  term below its level (the joint creeps at velocity atanh(tau/coulomb) instead of
  sticking: the approximation's stated error); the lag's step response
  tau (1 - exp(-bandwidth t)) and the rate it drives; the delay shifting the applied
  torque by exactly one sample (bit for bit);
- `modelgen simulate` on a description with friction and a drive runs (no refusal),
  moves off the friction-free run, and with --plant FILE puts them in the plant only.
Run with -s to see the figures."""
import ctypes
import json
import math
import re
from dataclasses import replace

import numpy as np
import pytest

from modelgen.checks import refsim
from modelgen.description import spec
from modelgen.native.cabi import LoopParams, _P
from modelgen.native.runtime import plant_effects
from test_plant import GAINS, TH0, lib, quintic_inputs

TS = 1e-3
FR = spec.Friction(viscous=0.05, coulomb=0.3, stribeck=0.5, stribeck_velocity=0.05,
                   velocity=0.01)


def _p(a):
    return a.ctypes.data_as(_P)


class FxPlant:
    """One mg_loop with the description's plant effects (plant_effects, the mapping
    simulate uses) through ctypes."""

    def __init__(self, robot, theta0, Kp, Kd, Ts=TS, integrator=None, nsub=0):
        L, model = lib(plain(robot))      # the effects are loop parameters, not model C
        L.mg_loop_applied.argtypes = [ctypes.c_void_p, _P]
        self.L, self.robot, self.model = L, robot, model
        self.N, self.n, self.no = robot.n_joints, robot.n_q, robot.n_out
        ws = L.mg_loop_work_size(ctypes.byref(model))
        self.s = (ctypes.c_double * 1024)()             # larger than mg_loop
        self.rw = np.zeros(ws.n_real)
        self.iw = (ctypes.c_longlong * max(ws.n_int, 1))()
        fr, bw, delay = plant_effects(robot)
        self.keep = [np.ascontiguousarray(np.atleast_1d(x), float)
                     for x in (Kp, Kd, theta0)] + [fr]
        self.lp = LoopParams(_p(self.keep[0]), _p(self.keep[1]), Ts, 0.0, 0.0, 0.0, 0,
                             _p(fr) if fr is not None else ctypes.cast(None, _P), bw, delay)
        st = L.mg_loop_init(self.s, ctypes.byref(model), ctypes.byref(self.lp),
                            _p(self.keep[2]), _p(self.rw), ws.n_real, self.iw, ws.n_int)
        assert st == 0, f"mg_loop_init: status {st}"
        if integrator is not None:
            assert L.mg_loop_set_integrator(self.s, integrator, nsub) == 0

    @property
    def nsub(self):
        return self.L.mg_loop_substeps(self.s)

    def state(self):
        q, v = np.zeros(self.n), np.zeros(self.n)
        assert self.L.mg_loop_state(self.s, _p(q), _p(v)) == 0
        return q, v

    def applied(self):
        t = np.zeros(self.N)
        assert self.L.mg_loop_applied(self.s, _p(t)) == 0
        return t

    def step(self, tau_ff, th_d, thd_d):
        ins = [np.ascontiguousarray(np.atleast_1d(x), float) for x in (tau_ff, th_d, thd_d)]
        tau, p, q = np.zeros(self.N), np.zeros(self.no), np.zeros(self.n)
        st = self.L.mg_loop_step(self.s, *map(_p, ins), _p(tau), _p(p), _p(q))
        assert st == 0, f"mg_loop_step: status {st}"
        return tau, p, q

    def run(self, tau_ff, th_d, thd_d):
        rows = [self.step(*x) for x in zip(tau_ff, th_d, thd_d)]
        return tuple(np.array(r) for r in zip(*rows))


def plain(r):
    return replace(r, bodies=tuple(replace(b, friction=None) for b in r.bodies),
                   actuator=None)


def with_effects(r, friction=FR, actuator=None):
    bodies = tuple(replace(b, friction=friction) for b in r.bodies)
    return replace(r, bodies=bodies, actuator=actuator)


ACTUATORS = {"none": None, "lag": spec.Actuator(bandwidth=800.0),
             "delay": spec.Actuator(delay=1),
             "lag+delay": spec.Actuator(bandwidth=2000.0, delay=1)}


# =========================================================== C against numpy

@pytest.mark.parametrize("name", ["single-link", "thesis-3dof"])
@pytest.mark.parametrize("act", list(ACTUATORS))
def test_c_matches_refsim_with_effects(name, act):
    """Friction with a Stribeck dip on every joint, with each drive: the C and refsim
    run the same contract (W with the friction slopes, the lag's exact block); they
    agree to roundoff over 300 ticks of a quintic move (1e-8 relative, as the
    friction-free comparison of tests/test_plant.py)."""
    r = with_effects(spec.load(name), actuator=ACTUATORS[act])
    Kp, Kd = GAINS[name]
    tff, th, thd = quintic_inputs(r.n_joints, 300, TS, th0=TH0[name])
    c = FxPlant(r, TH0[name], Kp, Kd)
    ref = refsim.PDLoop(r, Kp, Kd, TS, TH0[name])
    assert c.nsub == ref.n_sub
    bw = ACTUATORS[act].bandwidth if ACTUATORS[act] else 0.0
    assert c.nsub == max(1, math.ceil(TS * bw / 0.5))    # the lag's rule when it is faster
    tau, p, q = c.run(tff, th, thd)
    out = [ref.step(*x) for x in zip(tff, th, thd)]
    N = r.n_joints
    for what, a, b in (("tau", tau, [o[0] for o in out]), ("p", p, [o[1] for o in out]),
                       ("theta", q[:, :N], [o[2] for o in out]),
                       ("q_e", q[:, N:], [o[3] for o in out])):
        b = np.asarray(b)
        scale = np.abs(b).max(axis=0) + 1e-300
        err = (np.abs(a - b) / scale).max()
        assert err < 1e-8, f"{what}: relative error {err:.3g}"
    if bw:
        np.testing.assert_allclose(c.applied(), ref.ta, rtol=0,
                                   atol=1e-8 * np.abs(ref.ta).max())


@pytest.mark.parametrize("act", ["none", "lag+delay"])
def test_default_substeps_against_fine_rk4(act):
    """The C's ROS34PW2 at its own sub-steps against classical RK4 at 128 steps per tick
    (its own error: halving its step changes the result by < 1e-9) on single-link with
    steep friction (coulomb / velocity = 30 N m s/rad on the hub): the joint angle
    within 1e-5 rad over a 0.4 s move of 0.3 rad. The RK4 is the C's (mg_loop's RK4
    path, cheap at 128 sub-steps), checked here first against refsim's RK4 over 20
    ticks at 8 sub-steps (to 1e-8 relative)."""
    r = with_effects(spec.load("single-link"), actuator=ACTUATORS[act])
    Kp, Kd = GAINS["single-link"]
    th0 = TH0["single-link"]
    tff, th, thd = quintic_inputs(1, 400, TS, th0=th0)
    c = FxPlant(r, th0, Kp, Kd)
    _, _, q = c.run(tff, th, thd)
    ref = refsim.PDLoop(r, Kp, Kd, TS, th0, integrator="rk4", n_sub=8)
    qr = np.array([ref.step(*x)[2] for x in zip(tff[:20], th[:20], thd[:20])])
    _, _, qc = FxPlant(r, th0, Kp, Kd, integrator=1, nsub=8).run(tff[:20], th[:20], thd[:20])
    assert np.abs(qc[:, :1] - qr).max() < 1e-8 * np.abs(qr).max()
    fine = [FxPlant(r, th0, Kp, Kd, integrator=1, nsub=ns).run(tff, th, thd)[2][:, :1]
            for ns in (64, 128)]
    own = np.abs(fine[0] - fine[1]).max()
    err = np.abs(q[:, :1] - fine[1]).max()
    print(f"\n{act}: C ({c.nsub} sub-steps) vs RK4 x128 {err:.3g} rad; RK4 64/128 {own:.3g}")
    assert own < 1e-9
    assert err < 1e-5


# =========================================================== analytic cases

def rigid_joint(friction=None, actuator=None, inertia=0.02):
    """One rigid joint (no arm, no damping): J w' = tau_applied - tau_f(w)."""
    return spec.parse({
        "name": "rigid-joint", "description": "one rigid joint",
        "body": [dict({"hub": {"length": 0.5, "mass": 1.0, "inertia": inertia, "com": 0.0}},
                      **({"friction": friction} if friction else {}))],
        "end_effector": {"body": 1, "x": 0.5, "output": "angle"},
        "damping": {"d": 0.0, "joint": 0.0},
        **({"actuator": actuator} if actuator else {})})


def inertia(r):
    J = refsim.model(r).dyn(np.zeros(1), np.zeros(1))[0]
    assert J.shape == (1, 1)
    return float(J[0, 0])


def open_loop(r, tau, K, Ts=TS, nsub=0):
    """The plant alone (Kp = Kd = 0) under the constant command tau for K ticks: the
    joint rate and the applied torque after each tick."""
    c = FxPlant(r, [0.0], [0.0], [0.0], Ts, integrator=0 if nsub else None, nsub=nsub)
    w, ta = np.zeros(K), np.zeros(K)
    for k in range(K):
        c.step([tau], [0.0], [0.0])
        w[k] = c.state()[1][0]
        ta[k] = c.applied()[0]
    return w, ta, c


def test_viscous_exponential_approach():
    """J w' = tau - b w from rest: w(t) = tau/b (1 - exp(-b t / J)). J = 0.02 kg m^2,
    b = 0.1 N m s/rad (time constant 0.2 s), tau = 0.05 N m: w -> 0.5 rad/s. One
    ROS34PW2 step per 1 ms tick with W exact for this linear plant: the error is the
    stability function's (order 3): 1.2e-9 of tau/b over the second measured, bounded
    by 3e-9, and two sub-steps per tick cut it by about 2^3."""
    r = rigid_joint({"viscous": 0.1})
    J, b, tau = inertia(r), 0.1, 0.05
    assert abs(J - 0.02) < 1e-15
    K = 1000
    w, ta, c = open_loop(r, tau, K)
    assert c.nsub == 1
    t = TS * np.arange(1, K + 1)
    exact = tau / b * (1 - np.exp(-b * t / J))
    err = np.abs(w - exact).max()
    print(f"\nviscous: max |w - exact| {err:.3g} rad/s of {tau / b}")
    assert err < 3e-9 * tau / b
    w2, _, _ = open_loop(r, tau, K, nsub=2)
    ratio = err / np.abs(w2 - exact).max()
    print(f"one / two sub-steps: error ratio {ratio:.3g}")
    assert 6 < ratio < 10
    assert abs(w[-1] - tau / b * (1 - math.exp(-5))) < 3e-9
    np.testing.assert_array_equal(ta, tau)                 # no drive: applied = command


@pytest.mark.parametrize("ratio", [0.3, 0.6, 0.9])
def test_coulomb_stick_creep(ratio):
    """|tau| below the Coulomb level: a true Coulomb joint sticks (w = 0); the smooth
    model c tanh(w / v) creeps at w = v atanh(tau / c) (docs/runtime.md: its stated
    error, here 0.31, 0.69 and 1.47 v; under 2.65 v, the band where tanh is more than
    1 % off sign). v = 0.01 rad/s, c = 1 N m, J = 0.02: the creep settles with the time
    constant J v / (c (1 - ratio^2)) < 1.1 ms, so after 0.1 s w is at the creep speed
    to the integrator's error; the angle moved stays below 0.1 s x 1.5 v."""
    r = rigid_joint({"coulomb": 1.0, "velocity": 0.01})
    c_lvl, v = 1.0, 0.01
    w, _, c = open_loop(r, ratio * c_lvl, 100)
    creep = v * math.atanh(ratio)
    print(f"\nratio {ratio}: w {w[-1]:.6g} rad/s, creep {creep:.6g} ({c.nsub} sub-steps)")
    assert abs(w[-1] - creep) < 1e-6 * v
    assert 0 < w[-1] < 2.65 * v
    assert abs(c.state()[0][0]) < 0.1 * 1.5 * v
    # above the level it breaks away: w grows like (tau - c) t / J
    w2, _, _ = open_loop(r, 1.5 * c_lvl, 100)
    assert w2[-1] > 0.9 * 0.5 * 0.1 / 0.02


def test_stribeck_breakaway():
    """With stribeck = 2 coulomb the torque needed to move is about the breakaway level:
    tau = 1.5 coulomb (below it) creeps at a fraction of `velocity` ... the steady rate
    solves tau = (c + (s - c) exp(-(w/vs)^2)) tanh(w / v) (scipy brentq), which the
    plant reaches after 0.2 s."""
    from scipy.optimize import brentq
    fr = {"coulomb": 1.0, "stribeck": 2.0, "stribeck_velocity": 0.05, "velocity": 0.01}
    r = rigid_joint(fr)
    tau = 1.5
    w, _, _ = open_loop(r, tau, 200)
    f = lambda x: (1.0 + exp_(x)) * math.tanh(x / 0.01) - tau  # noqa: E731
    exp_ = lambda x: 1.0 * math.exp(-(x / 0.05) ** 2)          # noqa: E731
    ws = brentq(f, 1e-9, 0.02)     # the lower root: the slope there is positive (stable)
    print(f"\nstribeck: w {w[-1]:.6g}, steady {ws:.6g}")
    assert abs(w[-1] - ws) < 1e-6 * 0.01


def test_lag_step_response():
    """[actuator] bandwidth = 500 rad/s: the applied torque after a step of the command
    from 0 is tau (1 - exp(-500 t)), and the rate of J w' = tau_a is
    tau/J (t - (1 - exp(-500 t)) / 500). Sub-steps: h bandwidth <= 0.5, so 1 per 1 ms
    tick; the lag's block of W is exact, the error the stability function's at
    h bandwidth = 0.5 (order 3): measured 9.4e-4 of the step for tau_a and 3e-3 of
    tau / (J bandwidth) (the rate the lag costs) for w, bounded by 2e-3 and 5e-3; two
    and four sub-steps cut both by about 2^3 each."""
    r = rigid_joint(actuator={"bandwidth": 500.0})
    J, bw, tau = inertia(r), 500.0, 0.2
    K = 20
    t = TS * np.arange(1, K + 1)
    exact_ta = tau * (1 - np.exp(-bw * t))
    exact_w = tau / J * (t - (1 - np.exp(-bw * t)) / bw)
    errs = []
    for ns in (0, 2, 4):
        w, ta, c = open_loop(r, tau, K, nsub=ns)
        errs.append((np.abs(ta - exact_ta).max() / tau, np.abs(w - exact_w).max()))
        if ns == 0:
            assert c.nsub == 1
    print(f"\nlag: relative error of tau_a at 1, 2, 4 sub-steps {[e[0] for e in errs]}; "
          f"of w {[e[1] for e in errs]}")
    assert errs[0][0] < 2e-3
    assert errs[0][1] < 5e-3 * tau / (J * bw)
    for j in (0, 1):
        assert 6 < errs[0][j] / errs[1][j] < 10 and 6 < errs[1][j] / errs[2][j] < 10


def test_lag_pole_is_the_w_methods_stability_function():
    """The C plant's lag is a discrete pole R(-h bandwidth) per sub-step, R the stability
    function of ROS34PW2 with its exact W block (computed here from the method's
    coefficients, Rang & Angermann 2005): its effective bandwidth -ln R / h exceeds the
    true one by 0.255 % at the default h bandwidth = 0.5 (R(-0.5) = 0.605758 against
    e^-0.5 = 0.606531), 0.035 % at 4 sub-steps and 0.0047 % at 8 (order 3). A model that
    integrates the lag exactly (identify's) fits a bandwidth that much higher to a record
    of this plant: the +0.3 % of a 1000 rad/s lag."""
    P = refsim.PDLoop

    def R(z):
        k = np.zeros(4)
        for i in range(4):
            k[i] = z * (1 + P.ROS_A[i, :i] @ k[:i] + P.ROS_GIJ[i, :i] @ k[:i]) / (1 - P.ROS_G * z)
        return 1 + P.ROS_B @ k
    r = rigid_joint(actuator={"bandwidth": 1000.0})
    bias = []
    for ns in (0, 4, 8):
        _, ta, c = open_loop(r, 1.0, 5, nsub=ns)
        h = TS / c.nsub
        eff = -np.log(1 - ta) / (TS * np.arange(1, 6)) / 1000.0 - 1
        want = -np.log(R(-1000.0 * h)) / (1000.0 * h) - 1
        assert np.allclose(eff, want, rtol=1e-9, atol=1e-12), (eff, want)
        bias.append(want)
    print(f"\nlag's effective bandwidth, relative excess at 2, 4, 8 sub-steps: {bias}")
    assert 2.5e-3 < bias[0] < 2.6e-3 and bias[1] < bias[0] / 6 and bias[2] < bias[1] / 6


def test_delay_shifts_by_one_sample():
    """delay = 1: the run with commands c_k equals, bit for bit, the delay-free run with
    commands c_{k-1} (c_{-1} the torque at rest: 0 here), on thesis-3dof with friction
    and on single-link with a lag too. The torque output is the command itself."""
    for name, act in (("thesis-3dof", None), ("single-link", {"bandwidth": 800.0})):
        base = with_effects(spec.load(name))
        a0 = spec.Actuator(**act) if act else None
        a1 = spec.Actuator(**dict(act or {}, delay=1))
        N = base.n_joints
        tff = 2.0 * np.sin(2 * np.pi * 5 * TS * np.arange(200)[:, None] + np.arange(N))
        z = np.zeros_like(tff)
        th0 = TH0[name]
        d = FxPlant(replace(base, actuator=a1), th0, np.zeros(N), np.zeros(N))
        tau_d, _, q_d = d.run(tff, z + th0, z)
        shifted = np.vstack([np.zeros((1, N)), tff[:-1]])
        u = FxPlant(replace(base, actuator=a0), th0, np.zeros(N), np.zeros(N))
        _, _, q_u = u.run(shifted, z + th0, z)
        np.testing.assert_array_equal(tau_d, tff)
        np.testing.assert_array_equal(q_d, q_u)
        np.testing.assert_array_equal(d.state()[0], u.state()[0])
        assert np.abs(q_d[-1, :N] - th0).max() > 1e-3        # it did move


def test_effects_off_is_bit_for_bit():
    """NULL friction, bandwidth 0, delay 0 (every existing caller): the same numbers as a
    description without them; and zero-valued friction tables change nothing either."""
    r = spec.load("thesis-3dof")
    Kp, Kd = GAINS["thesis-3dof"]
    tff, th, thd = quintic_inputs(3, 100, TS, th0=TH0["thesis-3dof"])
    a = FxPlant(r, TH0["thesis-3dof"], Kp, Kd).run(tff, th, thd)
    from test_plant import Plant
    b = Plant(r, TH0["thesis-3dof"], Kp, Kd).run(tff, th, thd)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


# =========================================================== through modelgen simulate

def _cli(*args):
    from modelgen.cli import main
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(list(args))
    return rc, buf.getvalue()


def _fx_toml(tmp_path):
    """single-link with friction and a drive, as a TOML file."""
    from pathlib import Path
    text = (Path(spec.__file__).parent / "robots" / "single-link.toml").read_text()
    text = text.replace("tip = { length = 0.150", "friction = { viscous = 0.02, coulomb = 0.1 "
                        "}\ntip = { length = 0.150")
    text += "\n[actuator]\nbandwidth = 1000.0\ndelay = 1\n"
    p = tmp_path / "single-link-fx.toml"
    p.write_text(text)
    r = spec.load(p)
    assert r.bodies[0].friction.coulomb == 0.1 and r.actuator.delay == 1
    return p


def test_simulate_runs_with_effects(tmp_path):
    """`modelgen simulate` on a description with friction and a drive: no refusal; the
    closed loop differs from the friction-free run (the feedforward, which ignores
    friction, is the same); `--plant FILE` with that description under the
    friction-free model gives the same closed loop (the effects are the plant's)."""
    p = _fx_toml(tmp_path)
    gains = ("--kp", "15", "--kd", "25")          # the thesis' for single-link
    rc, out = _cli("simulate", str(p), "--manoeuvre", "single-link-slew", *gains, "--json")
    assert rc == 0
    fx = json.loads(out)
    rc, out = _cli("simulate", "single-link", "--manoeuvre", "single-link-slew", *gains,
                   "--json")
    base = json.loads(out)
    rc, out = _cli("simulate", "single-link", "--manoeuvre", "single-link-slew",
                   *gains, "--plant", str(p), "--json")
    assert rc == 0
    mis = json.loads(out)
    key = "closed_loop"
    assert fx["feedforward"] == base["feedforward"]
    assert fx[key] != base[key]
    assert mis[key] == fx[key]


# =========================================================== C conventions

DRIVER = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "single_link_model.h"
#include "mg_loop.h"
static double rw[20000];
static mg_int iw[2000];
int main(void) {
    const mg_model *M = &single_link_model;
    double Kp[1] = {15}, Kd[1] = {25}, th0[1] = {0.1};
    double fr[5] = {0.05, 0.3, 0.5, 0.05, 0.01}, tau[1], tff[1], th[1], thd[1] = {0};
    double ta[1], q[16];
    mg_loop lo;
    mg_loop_params lp;
    mg_worksize ws = mg_loop_work_size(M);
    int k, st, bad = 0;
    if (ws.n_real > sizeof rw / sizeof rw[0] || ws.n_int > sizeof iw / sizeof iw[0]) return 3;
    lp.Kp = Kp; lp.Kd = Kd; lp.Ts = 1e-3; lp.tau_max = 0; lp.quantum = 0; lp.noise = 0;
    lp.seed = 0; lp.friction = fr; lp.bandwidth = 2000.0; lp.delay = 2;
    if (mg_loop_init(&lo, M, &lp, th0, rw, ws.n_real, iw, ws.n_int) != MG_E_ARG) bad |= 1;
    lp.delay = 1; fr[4] = 0;
    if (mg_loop_init(&lo, M, &lp, th0, rw, ws.n_real, iw, ws.n_int) != MG_E_ARG) bad |= 2;
    fr[4] = 0.01; lp.bandwidth = -1;
    if (mg_loop_init(&lo, M, &lp, th0, rw, ws.n_real, iw, ws.n_int) != MG_E_ARG) bad |= 4;
    lp.bandwidth = 2000.0; fr[0] = strtod("nan", NULL);
    if (mg_loop_init(&lo, M, &lp, th0, rw, ws.n_real, iw, ws.n_int) != MG_E_NONFINITE) bad |= 8;
    fr[0] = 0.05;
    if (mg_loop_init(&lo, M, &lp, th0, rw, ws.n_real - 1, iw, ws.n_int) != MG_E_WORKSPACE)
        bad |= 16;
    if ((st = mg_loop_init(&lo, M, &lp, th0, rw, ws.n_real, iw, ws.n_int))) return 10 + st;
    for (k = 0; k < 400; ++k) {
        tff[0] = 0.5 * sin(0.03 * k);
        th[0] = th0[0] + 0.2 * (k > 100);
        if ((st = mg_loop_step(&lo, tff, th, thd, tau, NULL, q))) return 20 + st;
        if (mg_loop_applied(&lo, ta)) return 30;
        if (!(fabs(ta[0]) < 100) || !(fabs(q[0]) < 10)) bad |= 32;
    }
    printf("bad %d q %.6f ta %.6f\n", bad, q[0], ta[0]);
    return bad;
}
"""


def test_effects_in_c_under_sanitizers(tmp_path, cc):
    """mg_loop with friction, a lag and the delay in a C program built strict and run
    under AddressSanitizer + UndefinedBehaviorSanitizer: the refusals (delay 2, a zero
    velocity, a negative bandwidth, a NaN friction value, a workspace one short) and
    400 finite ticks in the workspace mg_loop_work_size gives."""
    import subprocess
    from pathlib import Path
    from modelgen.native.build import STRICT
    root = Path(__file__).resolve().parent.parent
    gen, rt = root / "generated" / "single-link", root / "runtime_c"
    main = tmp_path / "fx.c"
    main.write_text(DRIVER)
    exe = tmp_path / "fx"
    san = ["-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
           "-fno-omit-frame-pointer"]
    cmd = [cc, *STRICT, *san, "-I", str(rt), "-I", str(gen), "-o", str(exe), str(main),
           str(rt / "mg_loop.c"), str(rt / "mg_linalg.c"), str(rt / "mg_equil.c"),
           str(gen / "single_link_casadi.c"), str(gen / "single_link_model.c"), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr, r.stderr
    r = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.startswith("bad 0") and "nan" not in r.stdout
    assert "runtime error" not in r.stderr and "ERROR" not in r.stderr


# =========================================================== export, stream

def test_export_ode_with_effects_matches_the_loop_plant(tmp_path):
    """`modelgen export` of single-link with friction and a 800 rad/s lag:
    x = [q; qd; tau_a]; the saved ODE integrated by scipy (DOP853, rtol 1e-11) under a
    constant command of 1 N m from rest (the lag's state starting at 0, the rest
    torque) against the C loop's plant with Kp = Kd = 0 over 0.2 s: the joint angle
    within 1e-6 rad (measured 6.1e-7 of a 12 mrad move: the C's ROS34PW2 error at its
    2 sub-steps per tick), falling by more than 20 at four times the sub-steps (order 3:
    64), so the two describe the same plant. The implicit residual is zero on the ODE's
    own rates."""
    import casadi as ca
    from scipy.integrate import solve_ivp
    base = spec.load("single-link")
    r = with_effects(base, actuator=spec.Actuator(bandwidth=800.0))
    from modelgen.studies import export
    paths = export.export(r, tmp_path / "sl.casadi")
    text = export.describe(r, paths)
    n, N = r.n_q, 1
    assert f"x[{2 * n + N}]" in text and "tau_a" in text and "friction" in text
    ode = ca.Function.load(str(paths[0]))
    dae = ca.Function.load(str(paths[1]))
    u = np.array([1.0])
    x0 = np.zeros(2 * n + N)
    x0[0] = TH0["single-link"][0]
    sol = solve_ivp(lambda t, x: np.array(ode(x, u)).ravel(), (0, 0.2), x0, method="DOP853",
                    rtol=1e-11, atol=1e-13, dense_output=True)
    K = 200
    t = TS * np.arange(1, K + 1)
    ref = sol.sol(t)[0]
    errs = []
    for ns in (0, 8):
        c = FxPlant(r, TH0["single-link"], [0.0], [0.0], integrator=0, nsub=ns)
        qs = []
        for k in range(K):
            c.step(u, [0.0], [0.0])
            qs.append(c.state()[0][0])
        errs.append(np.abs(np.array(qs) - ref).max())
    print(f"\nexport ODE vs C plant: {errs} rad over a move of {abs(ref[-1] - x0[0]):.3g}")
    assert abs(ref[-1] - x0[0]) > 0.01
    assert errs[0] < 1e-6 and errs[1] < errs[0] / 20
    xm = sol.sol(0.1)
    assert np.abs(np.array(dae(np.array(ode(xm, u)).ravel(), xm, u))).max() < 1e-9


def test_export_and_stream_accept_effects_delay_noted(tmp_path):
    """export and stream run on a description with friction and a drive (exit 0); export
    says the delay is not in the ODE; the plant FMU refuses [actuator] (exit 2, naming
    the keys; tests/test_fmu_effects.py builds the FMUs that model the effects)."""
    p = _fx_toml(tmp_path)
    rc, out = _cli("export", str(p), "--casadi", str(tmp_path / "m.casadi"))
    assert rc == 0 and "delay = 1 is not in the ODE" in out
    import subprocess
    import sys
    r = subprocess.run([sys.executable, "-m", "modelgen.cli", "fmu", str(p), "--kind", "plant",
                        "--out", str(tmp_path / "p.fmu")], capture_output=True, text=True,
                       stdin=subprocess.DEVNULL, timeout=120)
    assert r.returncode == 2 and "[actuator] bandwidth = 1000, delay = 1" in r.stderr
    assert not (tmp_path / "p.fmu").exists()


# =========================================================== identify round trip

def test_identify_recovers_friction_from_a_simulated_record(tmp_path):
    """simulate single-link (friction viscous 0.02, coulomb 0.1 and the one-sample
    delay) -> the series CSV t, tau1 (the command the loop records), theta1 ->
    `modelgen identify --fit body.1.friction.viscous body.1.friction.coulomb` started at
    0.03, 0.15: noise-free, both come back within 1e-5 relative (measured 1e-6 and 6e-7;
    identify's own RK4 plant, not the C, generated the fit), with standard errors below
    1e-6. (A 1000 rad/s lag is left out: the C plant's W method treats the lag as the pole
    R(-h bandwidth), 0.255 % faster than the exact decay at its default sub-step, which
    biases a bandwidth fit by about +0.3 %; see test_lag_pole_is_the_w_methods_stability_function.)"""
    from pathlib import Path
    from modelgen.studies import simulate
    base = (Path(spec.__file__).parent / "robots" / "single-link.toml").read_text()
    text = base.replace("tip = { length = 0.150", "friction = { viscous = 0.02, coulomb = 0.1 "
                        "}\ntip = { length = 0.150") + "\n[actuator]\ndelay = 1\n"
    (tmp_path / "true.toml").write_text(text)
    r = spec.load(tmp_path / "true.toml")
    res = simulate.run(r, "single-link-slew", simulate.Settings(kp=[15.0], kd=[25.0]))
    o = res.out
    data = np.column_stack([res.traj.t - res.traj.t[0], o["tau"], o["q"][:, :1]])
    np.savetxt(tmp_path / "series.csv", data, delimiter=",", header="t,tau1,theta1",
               comments="")
    (tmp_path / "start.toml").write_text(text.replace("viscous = 0.02, coulomb = 0.1",
                                                      "viscous = 0.03, coulomb = 0.15"))
    rc, out = _cli("identify", str(tmp_path / "start.toml"), "--data",
                   str(tmp_path / "series.csv"), "--fit", "body.1.friction.viscous",
                   "body.1.friction.coulomb", "--out", str(tmp_path / "fit.toml"), "--json")
    assert rc == 0
    d = json.loads(out)
    assert d["converged"]
    est = {p["key"]: p for p in d["parameters"]}
    for key, true in (("body.1.friction.viscous", 0.02), ("body.1.friction.coulomb", 0.1)):
        print(f"\n{key}: {est[key]['estimate']:.9g} (true {true}, se {est[key]['se']:.3g})")
        assert abs(est[key]["estimate"] - true) < 1e-5 * true
        assert est[key]["se"] < 1e-6
    fitted = spec.load(tmp_path / "fit.toml")
    assert abs(fitted.bodies[0].friction.coulomb - 0.1) < 1e-6


def test_loop_failure_message_names_the_plant_and_the_drive(tmp_path, capsys):
    """single-link with a 300 rad/s lag and the delay, K_d = 1000 (K_d/J far above the
    lag): the PD loop's plant diverges while the feedforward's sample succeeds; exit 1
    with a message that says so (the closed-loop plant, the sample and its time, the
    drive, docs/runtime.md), not one that reads as the feedforward failing."""
    from pathlib import Path
    text = (Path(spec.__file__).parent / "robots" / "single-link.toml").read_text()
    p = tmp_path / "slow-drive.toml"
    p.write_text(text + "\n[actuator]\nbandwidth = 300.0\ndelay = 1\n")
    rc, out = _cli("simulate", str(p), "--manoeuvre", "single-link-slew", "--kp", "15",
                   "--kd", "1000")
    err = capsys.readouterr().err
    assert rc == 1 and out == "", (rc, out)
    m = re.search(r"the closed-loop plant diverged or became singular at sample (\d+) "
                  r"\(t = ([0-9.]+) s;", err)
    assert m, err
    assert float(m.group(2)) == pytest.approx(int(m.group(1)) * 1e-3)
    assert "[actuator] bandwidth = 300 rad/s, delay = 1" in err
    assert "Friction, drive lag and delay" in err and "feedforward's sample succeeded" in err
    # the same description with the thesis' K_d runs (the message is not always raised)
    rc, _ = _cli("simulate", str(p), "--manoeuvre", "single-link-slew", "--kp", "15",
                 "--kd", "25")
    assert rc == 0
