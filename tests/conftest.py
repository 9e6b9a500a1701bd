import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: takes more than a few seconds")
    # One fresh build cache per test session, shared by the session's subprocesses and,
    # under pytest-xdist, by every worker (set here in the controller, before the workers
    # start, so they inherit it; the cache is safe for concurrent builds: the first
    # finished build of a key wins and the others use it), so no test depends on what an
    # earlier run or the user left in ~/.cache.
    import os
    import tempfile
    if "MODELGEN_CACHE" not in os.environ:
        os.environ["MODELGEN_CACHE"] = tempfile.mkdtemp(prefix="modelgen-test-cache-")


@pytest.fixture(scope="session")
def cc():
    c = shutil.which("cc") or shutil.which("gcc")
    if not c:
        pytest.fail("a C compiler is required")
    return c


def sigint_default():
    """preexec_fn of a child whose Ctrl-C behaviour is under test: SIGINT at its default
    disposition, so the child's Python installs its KeyboardInterrupt handler even when
    this test run was started with SIGINT ignored (a background job, nohup, some CI
    runners), which every child would otherwise inherit."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_DFL)
