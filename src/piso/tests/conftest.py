"""Shared fixtures: paths to the project's shared real data (../shared/data)."""

import os
from pathlib import Path

import pytest
from hypothesis import settings

# Examples are checked for what they give, not for how fast: no per-example deadline
# (a shared or slow CI machine turned the 200 ms default into spurious failures).
settings.register_profile("piso", deadline=None)
settings.load_profile("piso")

_REPO = Path(__file__).resolve().parents[3]


def shared_data_dir():
    """The shared data folder: $PISO_SHARED_DATA, else ../shared/data beside the clone."""
    env = os.environ.get("PISO_SHARED_DATA")
    return Path(env) if env else _REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data():
    path = shared_data_dir()
    if not path.is_dir():
        pytest.skip(f"shared data not found at {path}")
    return path


@pytest.fixture(scope="session")
def skymaps(shared_data):
    return shared_data / "skymaps"


@pytest.fixture(scope="session")
def catalogs(shared_data):
    return shared_data / "catalogs"
