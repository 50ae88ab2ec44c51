from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "scenarios" / "seed_open_loop.yaml"


@pytest.fixture
def seed_path() -> Path:
    return SEED


#: The paper's reduced model (second-order field, quadratic kinetic energy, no orientation
#: constraints): the ``model`` section of tests that check the paper's equations; flexsim's
#: defaults are exact kinematics, the full energy and orientation constraints.
PAPER_MODEL = {"kinematics": "second-order", "kinetic_energy": "quadratic",
               "orientation_constraints": False}
