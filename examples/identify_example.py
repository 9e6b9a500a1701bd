"""Worked example of `modelgen identify` (docs/identification.md, "Worked example").

A "real" thesis-3dof whose arms are 8 % stiffer and 10 % softer than the description
says and whose payload is 2.6 kg instead of 2.385 kg is "measured": hammer tests at
three configurations (four frequencies each, 0.3 % seeded noise). `modelgen identify`
fits the three keys; the fitted description's frequencies at a fourth configuration
(not measured) and its tracking, when its feedforward drives the real arm, are compared
with the nominal description's.

    python3 examples/identify_example.py [--out DIR]
"""
import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from modelgen.description import spec                  # noqa: E402
from modelgen.planar import modes                      # noqa: E402
from modelgen.studies import identify as idf           # noqa: E402

KEYS = ["body.1.arm.EI", "body.2.arm.EI", "payload.mass"]
REAL = [36.882 * 1.08, 36.882 * 0.9, 2.6]
CONFIGS = ([0.0, 0.0, 0.0], [0.0, 1.0, 0.5], [0.0, -1.2, 1.0])


def modelgen(*args) -> str:
    r = subprocess.run([sys.executable, "-m", "modelgen.cli", *args], capture_output=True,
                       text=True)
    if r.returncode:
        sys.exit(f"modelgen {' '.join(args)} failed ({r.returncode}):\n{r.stderr}")
    return r.stdout


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="build/identify-example")
    out = Path(ap.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    nominal = spec.load("thesis-3dof")
    # the real arm (unknown in practice): the description with other values
    real = idf.with_values(nominal, idf.parse_keys(nominal, KEYS), REAL)
    real_toml = out / "real.toml"
    real_toml.write_text(idf.dumps_toml(idf.fitted_data(idf.Result(
        robot=nominal, fitted=real, keys=KEYS, nominal=None, estimate=np.array(REAL),
        se=None, correlation=None, ci95=None, singular_values=None, inseparable=[],
        residuals=[], status="", iterations=0, converged=True, dof=0, s2=0.0, cost=0.0,
        params=idf.parse_keys(nominal, KEYS))), "the 'real' arm of the example"))
    # the measurement: hammer tests, drives off (joints free), 0.3 % noise
    rng = np.random.default_rng(2026)
    text = ""
    for cfg in CONFIGS:
        w = modes.natural_frequencies(real, cfg, "free")[:4]
        w = w * (1 + 0.003 * rng.standard_normal(w.size))
        text += (f"[[measurement]]\nconfig = {cfg}\njoints = \"free\"\n"
                 f"frequencies = {[round(float(x), 3) for x in w]}\n"
                 f"sigma = {[round(float(x) * 0.003, 4) for x in w]}\n\n")
    (out / "hammer.toml").write_text(text)
    fitted = out / "fitted.toml"
    print(modelgen("identify", "thesis-3dof", "--data", str(out / "hammer.toml"), "--fit",
                   *KEYS, "--out", str(fitted), "--report", str(out / "report")))
    # frequencies at a configuration that was not measured
    cfg = [0.0, 0.5, -0.8]
    print(f"frequencies at {cfg} (rad/s, joints free):")
    for name, r in (("nominal", nominal), ("fitted", spec.load(fitted)), ("real", real)):
        print(f"  {name:<8} " + " ".join(f"{v:9.3f}" for v in
                                         modes.natural_frequencies(r, cfg, "free")[:4]))
    # tracking: each model's feedforward driving the real arm in the PD loop, and what
    # each model predicts for its own feedforward (its own plant)
    gains = ["--kp", "125", "75", "60", "--kd", "100", "50", "25"]
    print("line manoeuvre, modified-tip feedforward inside the PD loop, closed-loop L2 tip "
          "error (m s^1/2, m s^1/2, rad s^1/2):")
    for name, ref, plant in (("nominal model, predicted", "thesis-3dof", None),
                             ("nominal ff on the real arm", "thesis-3dof", real_toml),
                             ("fitted model, predicted", str(fitted), None),
                             ("fitted ff on the real arm", str(fitted), real_toml)):
        extra = ["--plant", str(plant)] if plant else []
        res = json.loads(modelgen("simulate", ref, "--manoeuvre", "line", *extra, *gains,
                                  "--json"))
        cl = res["closed_loop"]["L2"]
        print(f"  {name:<27} " + "  ".join(f"{k} {v:.4g}" for k, v in cl.items()))

if __name__ == "__main__":
    main()
