"""Interruption and concurrency of `modelgen generate`: the output folder after a kill,
concurrent runs on one folder.

- A `modelgen generate` process killed with SIGKILL at a random moment leaves the output
  folder complete: byte-identical to what it held before, or (killed after the atomic
  swap) byte-identical to the complete new output, never a mixture or a partial folder.
  Kills land anywhere in the process (plain runs) and, with the file writes slowed down
  by a wrapper around os.fsync, inside the write phase itself.
- What a SIGKILL leaves beside the folder (its hidden `.NAME.tmp-*` temp folder: no
  `finally` runs) is removed by the next successful run, so nothing accumulates.
- Two concurrent runs into one folder (different --modes) end with the folder equal to
  exactly one of the two complete outputs (codegen.render of each).
"""
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from modelgen.description import spec
from modelgen.emit import folder
from modelgen.emit import planar as codegen

ROOT = Path(__file__).resolve().parent.parent
ROBOT = "thesis-3dof"
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))

# the CLI with every fsync slowed down, announcing the start of the write phase, and a
# pause right after the atomic swap (before the old folder is removed)
SLOW_WRITER = """
import os, sys, time
from modelgen.emit import folder
real, first = os.fsync, [True]
def slow(fd):
    if first[0]:
        first[0] = False
        sys.stderr.write("WRITING\\n"); sys.stderr.flush()
    time.sleep(0.03)
    real(fd)
os.fsync = slow
swap = folder._exchange
def paused_swap(a, b):
    ok = swap(a, b)
    sys.stderr.write("SWAPPED\\n"); sys.stderr.flush()
    time.sleep(1.0)
    return ok
folder._exchange = paused_swap
from modelgen.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _cli(*args):
    return [sys.executable, "-m", "modelgen.cli", *args]


def _slow_cli(*args):
    return [sys.executable, "-c", SLOW_WRITER, *args]


def _folder(d: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())} if d.is_dir() else {}


def _siblings(d: Path) -> list[str]:
    """Everything beside the folder except the folder (locks live elsewhere)."""
    return sorted(p.name for p in d.parent.iterdir()
                  if p.name != d.name)


@pytest.fixture(scope="module")
def outputs():
    r = spec.load(ROBOT)
    return {k: codegen.render(r.with_modes(k)) for k in (2, 3, 6)}


def _generate(out: Path, modes: int):
    r = subprocess.run(_cli("generate", ROBOT, "--modes", str(modes), "--out", str(out)),
                       env=ENV, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return r


def test_sigkill_midway_leaves_a_complete_folder(tmp_path, outputs):
    out = tmp_path / "out"
    _generate(out, 2)
    assert _folder(out) == outputs[2]
    t0 = time.perf_counter()
    _generate(out, 6)                          # how long a whole run takes here
    full = time.perf_counter() - t0
    rng = random.Random(6)
    seen = {"old": 0, "new": 0}
    stale_after_kill = []
    for i in range(9):
        before = _folder(out)
        old_k = 2 if before == outputs[2] else 6
        new_k = 6 if old_k == 2 else 2
        where = ("anywhere", "writing", "swapped")[i % 3]
        cmd = (_cli if where == "anywhere" else _slow_cli)(
            "generate", ROBOT, "--modes", str(new_k), "--out", str(out))
        p = subprocess.Popen(cmd, env=ENV, cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
        if where == "anywhere":
            time.sleep(rng.uniform(0.2, 1.0) * full)
        else:      # kill inside the write phase (9 files, 30 ms per fsync) or after the swap
            line = p.stderr.readline()
            assert line.strip() == "WRITING", line + p.stderr.read()
            if where == "writing":
                time.sleep(rng.uniform(0.0, 0.25))
            else:
                line = p.stderr.readline()
                assert line.strip() == "SWAPPED", line + p.stderr.read()
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=60)
        p.stderr.close()
        after = _folder(out)
        assert after in (outputs[old_k], outputs[new_k]), (
            f"kill {i} ({where}): the folder is neither the old nor the new complete "
            f"output: {sorted(after)}")
        seen["old" if after == outputs[old_k] else "new"] += 1
        if where == "swapped":
            assert after == outputs[new_k]
        stale_after_kill += _siblings(out)
        # what the kill left beside the folder is removed by the next good run
        k = rng.choice((2, 6))
        folder.write(outputs[k], out)
        assert _folder(out) == outputs[k]
        assert _siblings(out) == [], f"stale entries not cleaned up: {_siblings(out)}"
    print(f"SIGKILL outcomes: {seen}; left behind by the kills: {stale_after_kill}")
    assert seen["old"] >= 3 and seen["new"] >= 3
    assert all(n.startswith(".out.tmp-") for n in stale_after_kill)


def test_cleanup_spares_lookalikes(tmp_path, outputs):
    """Only this folder's own stale temp folders are removed, nothing else beside it."""
    out = tmp_path / "out"
    (tmp_path / ".out.tmp-abcd1234").mkdir()              # stale, as a SIGKILL leaves it
    (tmp_path / ".out.tmp-abcd1234" / "x.c").write_text("partial")
    (tmp_path / ".out.old-123-456").mkdir()               # stale fallback leftover
    keep = [".out.tmp-notmine-longer", "out.tmp-abcd1234", ".outer.tmp-abcd1234",
            ".out.tmp-abcd1234.txt", "notes.txt"]
    for name in keep[:3]:
        (tmp_path / name).mkdir()
    for name in keep[3:]:
        (tmp_path / name).write_text("mine")
    folder.write(outputs[2], out)
    assert _folder(out) == outputs[2]
    assert _siblings(out) == sorted(keep)


def test_fallback_without_renameat2_killed_between_its_renames(tmp_path, outputs,
                                                              monkeypatch):
    """Without renameat2 the swap is two renames (dest -> .NAME.old-*, tmp -> dest); a run
    killed between them leaves no dest. The next run puts the previous output back before
    it writes, so the folder is never lost, and leaves nothing stale."""
    out = tmp_path / "out"
    folder.write(outputs[2], out)
    os.rename(out, tmp_path / ".out.old-4242-1")            # as that kill leaves it
    (tmp_path / ".out.tmp-zzzzzzzz").mkdir()                 # and its half-written tmp
    (tmp_path / ".out.tmp-zzzzzzzz" / "thesis_3dof_model.h").write_text("partial")
    monkeypatch.setattr(folder, "_exchange", lambda a, b: False)
    renames, real_rename = [], os.rename

    def recording_rename(a, b):
        renames.append((Path(a).name, Path(b).name))
        return real_rename(a, b)

    monkeypatch.setattr(os, "rename", recording_rename)
    folder.write(outputs[6], out)
    assert _folder(out) == outputs[6]
    assert _siblings(out) == []
    assert renames[0] == (".out.old-4242-1", "out")          # the previous output, back
    assert renames[1][0] == "out" and renames[1][1].startswith(".out.old-")
    assert renames[2][0].startswith(".out.tmp-") and renames[2][1] == "out"


def test_two_concurrent_runs_end_with_one_complete_output(tmp_path, outputs):
    out = tmp_path / "out"
    winners = []
    rng = random.Random(2)
    for i in range(3):
        procs = []
        for k in rng.sample((2, 3), 2):    # random order, random stagger
            procs.append(subprocess.Popen(
                _cli("generate", ROBOT, "--modes", str(k), "--out", str(out)), env=ENV,
                cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
            time.sleep(rng.uniform(0.0, 0.5))
        for p in procs:
            _, err = p.communicate(timeout=300)
            assert p.returncode == 0, err
        got = _folder(out)
        match = [k for k in (2, 3) if got == outputs[k]]
        assert len(match) == 1, f"run {i}: folder is not one complete output: {sorted(got)}"
        winners.append(match[0])
        assert _siblings(out) == []
    print(f"last writer per round: {winners}")
