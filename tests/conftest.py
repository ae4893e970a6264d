from pathlib import Path

import pytest

from hil.config.rigfile import load_rig

ROOT = Path(__file__).resolve().parent.parent
PROFILES = ROOT / "profiles"


@pytest.fixture(scope="session")
def sim_rig():
    return load_rig(PROFILES / "rigs" / "simulated.toml")
