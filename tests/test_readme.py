"""The README's Python example runs as written (in a scratch folder)."""
import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def test_readme_python_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks
    monkeypatch.chdir(tmp_path)
    ns = {}
    for b in blocks:
        exec(compile(b, "README.md", "exec"), ns)
    from modelgen.checks.numref import NumericModel
    ref = NumericModel(ns["robot"])
    assert ns["M"].shape == (7, 7)                    # thesis-3dof: n_q = 7
    assert np.abs(ns["M"] - ref.mass(ns["q"])).max() <= 1e-12 * np.abs(ns["M"]).max()
    assert np.allclose(ns["qdd"], ref.forward_dynamics(ns["q"], ns["qd"], np.ones(3)),
                       rtol=1e-10, atol=1e-10)
    assert ns["res"].metrics["closed_loop"]["L2"].shape == (3,)
    assert len(ns["df"]) == len(ns["res"].t) and ns["w"].shape == (4,)
