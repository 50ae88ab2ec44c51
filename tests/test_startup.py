"""Start-up (issue 12): what the commands import, and the root finder that keeps scipy.optimize
out of a run.  No timings here (those are in benchmarks/bench_speed.py): the checks are on
which modules a fresh process has loaded."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from flexsim.model.beam import SHAPE_DEFS, _brentq

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "scenarios" / "seed_open_loop.yaml"
HEAVY = ("numpy", "scipy", "numba", "matplotlib", "h5py", "dask", "flexsim.scenario")


def loaded_after(args: list[str], names: tuple[str, ...], cwd: Path) -> list[str]:
    """The modules of ``names`` loaded once ``flexsim ARGS`` has run in a fresh process."""
    code = ("import json, sys\nfrom flexsim.cli import app\ntry:\n    app(sys.argv[1:])\n"
            "except SystemExit:\n    pass\n"
            f"print(json.dumps([m for m in {list(names)!r} if m in sys.modules]))\n")
    r = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                       cwd=cwd, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_help_imports_nothing_heavy(tmp_path):
    assert loaded_after(["--help"], HEAVY, tmp_path) == []
    assert loaded_after(["--version"], HEAVY, tmp_path) == []


def test_run_without_plots_imports_no_plotting_dask_or_optimize(tmp_path):
    got = loaded_after(["run", str(SEED), "--no-plots", "--out", str(tmp_path / "x.h5")],
                       ("matplotlib", "dask", "distributed", "scipy.optimize"), tmp_path)
    assert got == []
    assert (tmp_path / "x.h5").stat().st_size


@pytest.mark.parametrize("shape", ["pinned-free", "clamped-free", "free-free"])
def test_brentq_is_scipys_to_the_bit(shape):
    from scipy.optimize import brentq

    for a in range(1, 51):
        lo, hi = SHAPE_DEFS[shape].bracket(a)
        f = SHAPE_DEFS[shape].characteristic

        for xtol, rtol in ((1e-15, 1e-15), (1e-12, 1e-10), (2e-12, 8.881784197001252e-16)):
            assert _brentq(f, lo, hi, xtol, rtol, 200) == brentq(f, lo, hi, xtol=xtol,
                                                                  rtol=rtol, maxiter=200)
