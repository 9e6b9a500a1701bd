"""The serial arms of pybullet_data (the `pybullet` package, a test extra) through modelgen:
regenerates tests/data/pybullet_corpus.md, the table tests/test_urdf_corpus.py checks.

    PYTHONPATH=. python3 tests/data/pybullet_corpus.py          # writes the table
    PYTHONPATH=. python3 tests/data/pybullet_corpus.py --quick  # classification only

A file is a *serial arm* when Pinocchio loads it (fixed base) and its revolute joints form
one chain (no two revolute joints hang from the same revolute ancestor; prismatic joints,
such as gripper fingers, may hang anywhere). Each serial arm is loaded by modelgen with its
defaults (no --end, --lock) and then run through `modelgen check` (the generated C against
CasADi, Pinocchio, central differences). A file refused for an inertia that breaks the
triangle inequality is also tried with --balance-inertia (urdf.load(balance_inertia=True)).
"""
from __future__ import annotations

import glob
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
TABLE = HERE / "pybullet_corpus.md"

# why modelgen may refuse a serial arm that Pinocchio loads: the physical or declared
# limits of the model (words of the SpecError's message -> the class in the table)
REASONS = {
    "triangle inequality": "inertia no body has (triangle inequality)",
    "not positive semi-definite": "inertia no body has (negative moment)",
    "must have zero inertia where it moves": "massless link with inertia that moves",
    "prismatic joints are not supported": "prismatic joint moves the chain",
    "M(q) would be singular": "M(q) singular by construction",
}


def data_path() -> Path:
    import pybullet_data
    return Path(pybullet_data.getDataPath())


def _quiet_pinocchio(path):
    from modelgen.checks import spatial
    import pinocchio as pin
    try:
        return spatial._build_from_urdf(pin, str(path)), ""
    except spatial.PinocchioUnavailable as e:
        return None, str(e)


def is_serial(model) -> bool:
    """Pinocchio model: at least one revolute joint, the revolute joints one chain."""
    rev = [i for i in range(1, model.njoints) if "R" in model.joints[i].shortname()
           .replace("JointModel", "")[:1]]
    if not rev:
        return False
    anc = {}
    for i in rev:
        p = model.parents[i]
        while p != 0 and p not in rev:
            p = model.parents[p]
        anc.setdefault(p, []).append(i)
    return all(len(v) == 1 for v in anc.values())


def classify(path: Path):
    """(status, detail, arm or None): status "accepted", "accepted with --balance-inertia"
    or "refused"; detail the refusal's class and message, or the arm's notes."""
    from modelgen.description import urdf
    from modelgen.description.spec import SpecError
    try:
        arm = urdf.load(path)
        return "accepted", "; ".join(arm.notes), arm
    except SpecError as e:
        msg = f"{e.key}: {e.message}"
        cls = next((v for k, v in REASONS.items() if k in e.message), "UNEXPLAINED")
        if "triangle inequality" in e.message:
            try:
                arm = urdf.load(path, balance_inertia=True)
                return "accepted with --balance-inertia", "; ".join(arm.notes), arm
            except SpecError as e2:
                msg = f"{e2.key}: {e2.message}"
                cls = next((v for k, v in REASONS.items() if k in e2.message), "UNEXPLAINED")
        return "refused", f"{cls}: {msg}", None


def corpus():
    """Every serial arm of pybullet_data: [(relative path, Pinocchio nv)] and the counts of
    the other files by why they are not serial arms."""
    root = data_path()
    arms, other = [], {"Pinocchio cannot load it": 0, "nothing moves (nv = 0)": 0,
                       "not one revolute chain (legged robots, hands, vehicles)": 0}
    for f in sorted(glob.glob(str(root / "**" / "*.urdf"), recursive=True)):
        model, _ = _quiet_pinocchio(f)
        if model is None:
            other["Pinocchio cannot load it"] += 1
        elif model.nv == 0:
            other["nothing moves (nv = 0)"] += 1
        elif not is_serial(model):
            other["not one revolute chain (legged robots, hands, vehicles)"] += 1
        else:
            arms.append((os.path.relpath(f, root), model.nv))
    return arms, other


def main(argv) -> int:
    quick = "--quick" in argv
    from modelgen.checks import harness, spatial
    import pybullet
    arms, other = corpus()
    rows = []
    for rel, nv in arms:
        status, detail, arm = classify(data_path() / rel)
        checked = ""
        if arm is not None and not quick:
            res = spatial.check(arm, n_samples=10, tol=1e-10, cflags=("-O0",))
            checked = harness.summary(arm.name, res).split(": ", 1)[1]
            skipped = [r.detail for r in res if r.skipped]
            if skipped:
                checked += " (" + "; ".join(skipped) + ")"
        rows.append((rel, nv, status, checked, detail))
        print(rel, "|", status, "|", checked, "|", detail[:120], flush=True)
    if quick:
        return 0
    ver = getattr(pybullet, "__version__", None) or _dist_version("pybullet")
    lines = ["# The serial arms of pybullet_data through modelgen", "",
             f"Generated by `tests/data/pybullet_corpus.py` from pybullet {ver}'s "
             "pybullet_data; checked by tests/test_urdf_corpus.py. Each file is loaded "
             "with its defaults (no --end, --lock); `check` is `modelgen check` (10 "
             "samples, tolerance 1e-10 against Pinocchio).", "",
             "| file | Pinocchio nv | modelgen | check | reason or notes |",
             "|---|---|---|---|---|"]
    for rel, nv, status, checked, detail in rows:
        d = detail.replace("|", "\\|").replace(str(data_path()) + os.sep, "")
        lines.append(f"| {rel} | {nv} | {status} | {checked or '-'} | {d or '-'} |")
    lines += ["", "Other URDF files of pybullet_data (not serial arms):", ""]
    lines += [f"- {k}: {v}" for k, v in other.items()]
    TABLE.write_text("\n".join(lines) + "\n")
    print(f"wrote {TABLE}")
    return 0


def _dist_version(name):
    import importlib.metadata as md
    return md.version(name)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
