"""Identification of descriptions with [gravity] and [model] stiffening
(modelgen/studies/identify.py): frequencies about the sagged equilibrium, time series on
the model with gravity.

References independent of the fit: `modelgen.planar.modes.natural_frequencies` on the
re-derived perturbed description (its own equilibrium, `planar/equilibrium.py`, and
linearisation), and records of the project's C plant (mg_loop through Runtime.replay)."""
import math

import numpy as np
import pytest

from modelgen.description import spec
from modelgen.planar import modes
from modelgen.studies import identify as idf

Ts = 1e-3
KEYS = ["body.1.arm.EI", "body.2.arm.EI", "payload.mass", "body.1.tip.mass"]
TRUTH = np.array([250.0, 90.0, 0.25, 0.37])
CONFIGS = (([0.0, 0.0], "free"), ([0.8, -0.5], "free"), ([1.5, 0.3], "locked"),
           ([-0.3, 1.2], "locked"))


def test_gravity_frequencies_noise_free_and_their_sensitivities():
    """vertical-2link (gravity along -y): three frequencies at four configurations, free
    and locked joints, of the perturbed arm from `modes` give back four keys to 1e-9;
    the eigenvalue sensitivities about the sagged equilibrium (dq*/dp included) agree
    with central differences (step 1e-4 relative: truncation ~1e-8 of the largest)."""
    robot = spec.load("vertical-2link")
    params = idf.parse_keys(robot, KEYS)
    true_robot = idf.with_values(robot, params, TRUTH)
    recs = [idf.FrequencyRecord(np.array(c), j, modes.natural_frequencies(true_robot, c, j)[:3],
                                None) for c, j in CONFIGS]
    res = idf.identify(robot, recs, KEYS)
    assert res.converged and res.identifiable, res.status
    np.testing.assert_allclose(res.estimate, TRUTH, rtol=1e-9)
    model = idf.AffineModel(robot, params)
    p = TRUTH * 1.01
    for rec in recs:
        w, dw = idf.frequencies_and_sensitivities(model, rec, p)
        ref = modes.natural_frequencies(idf.with_values(robot, params, p), rec.config,
                                        rec.joints)[:3]
        np.testing.assert_allclose(w, ref, rtol=1e-12)
        for k in range(len(KEYS)):
            e = np.zeros(len(KEYS))
            e[k] = 1e-4 * p[k]
            fd = (idf.frequencies_and_sensitivities(model, rec, p + e)[0]
                  - idf.frequencies_and_sensitivities(model, rec, p - e)[0]) / (2 * e[k])
            np.testing.assert_allclose(dw[:, k], fd, rtol=0, atol=1e-7 * np.abs(dw).max())
    # the sag matters: the same records fitted without [gravity] miss the truth
    flat = spec.parse({k: v for k, v in _data("vertical-2link").items() if k != "gravity"},
                      "<flat>")
    off = idf.identify(flat, recs, KEYS)
    assert np.max(np.abs(off.estimate / TRUTH - 1)) > 1e-3


def _data(name):
    from modelgen.description.spec import tomllib
    return tomllib.loads((spec.ROBOTS_DIR / f"{name}.toml").read_text())


@pytest.mark.slow
def test_gravity_and_stiffening_series_from_the_c_plant(tmp_path):
    """single-link hanging along gravity (direction +x at theta = 0) with the
    foreshortening model: a 0.3 s record of the PD loop around the perturbed C plant with
    1e-4 rad encoder noise; EI and the tip mass come back within 3 SE."""
    from modelgen.native.runtime import Runtime
    f = tmp_path / "hanging.toml"
    f.write_text((spec.ROBOTS_DIR / "single-link.toml").read_text()
                 + '\n[gravity]\ng = 9.81\ndirection = [1, 0]\n\n[model]\n'
                 'stiffening = "foreshortening"\n')
    robot = spec.load(f)
    keys = ["body.1.arm.EI", "body.1.tip.mass"]
    truth = np.array([40.0, 1.75])
    plant = idf.with_values(robot, idf.parse_keys(robot, keys), truth)
    t = np.arange(0, 0.3 + Ts / 2, Ts)
    thd = 0.3 * np.sin(2 * np.pi * 0.7 * t) + 0.1 * np.sin(2 * np.pi * 3.1 * t)
    thdd = (0.3 * 2 * np.pi * 0.7 * np.cos(2 * np.pi * 0.7 * t)
            + 0.1 * 2 * np.pi * 3.1 * np.cos(2 * np.pi * 3.1 * t))
    out = Runtime(robot).replay(np.zeros((t.size, 1)), thd[:, None], thdd[:, None], [0.0],
                                Ts=Ts, Kp=[20.0], Kd=[2.0], plant=plant)
    theta = out["q"][:, :1] + 1e-4 * np.random.default_rng(2).standard_normal((t.size, 1))
    res = idf.identify(robot, [idf.SeriesRecord(t, out["tau"], theta, None, "c")], keys)
    assert res.converged and res.identifiable, res.status
    assert np.all(np.abs(res.estimate - truth) < 3 * res.se), (res.estimate, res.se)
    assert np.all(res.se < 0.01 * truth) and math.isfinite(res.s2)


def test_a_mass_and_its_com_together_are_refused_for_series():
    """The first moment is their product: not affine together, refused before any fit."""
    robot = spec.load("single-link")
    params = idf.parse_keys(robot, ["body.1.tip.mass", "body.1.tip.com"])
    with pytest.raises(idf.IdentifyError, match="not affine in these keys"):
        idf.SeriesModel(robot, params).check_affine()
    idf.SeriesModel(robot, params[:1]).check_affine()
