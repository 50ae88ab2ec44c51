import sys
from pathlib import Path

import pytest

# Python's bytecode cache on, whatever PYTHONDONTWRITEBYTECODE says (some CI images set it):
# without it both xdist workers re-run pytest's assertion rewriting of every test module
# (~5 s each) and every process the suite starts (CLI runs, sweep pools, the compile child)
# compiles flexsim's modules from source again.  The caches go to ``__pycache__``
# (git-ignored); nothing a test checks depends on them.
sys.dont_write_bytecode = False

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
