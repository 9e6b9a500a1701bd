import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: takes more than a few seconds")


@pytest.fixture(scope="session")
def cc():
    c = shutil.which("cc") or shutil.which("gcc")
    if not c:
        pytest.fail("a C compiler is required")
    return c
