"""flexsim: dynamics and control of robots with flexible arms (Baruh & Tadikonda).

The Python API (``flexsim.api``) is re-exported here::

    import flexsim
    sc = flexsim.load_scenario("scenarios/seed_open_loop.yaml", ["simulation.duration=1.2"])
    log = flexsim.simulate(sc)          # the log ``flexsim run`` would write
    res = flexsim.run(sc)               # log, summary, monitor warnings, diverged
    flexsim.write_run(res, "results/seed.h5")  # the log and plots flexsim run writes
    log2 = flexsim.read_log("results/seed-open-loop.h5")
    rep = flexsim.run_sweep("scenarios/seed_open_loop.yaml", "results/sw",
                            ["input.maneuver_time=0.8:1.2:5"])     # a parameter study
    table = flexsim.read_summary("results/sweep-seed-open-loop/summary.h5")  # a sweep's rows

``flexsim.run_sweep`` is the sweep API function; ``flexsim.sweep`` is the sweep package
(``from flexsim.sweep import load_sweep``; the single link's driver is
``flexsim.drivers.simulate``).  The functions are loaded on first use,
so ``import flexsim`` (and the CLI's start) stays light.
"""

from __future__ import annotations

from typing import Any

from flexsim import _cache
from flexsim._version import __version__

_cache.configure()   # numba's cache folder per kernel source (before numba is imported)

__all__ = ["build_model", "load_scenario", "read_log", "read_summary", "run", "run_sweep",
           "simulate", "write_run"]
_ = __version__   # re-exported: flexsim.__version__ (kept in flexsim._version, a leaf)


def __getattr__(name: str) -> Any:
    if name in __all__:
        from flexsim import api

        return getattr(api, name)
    raise AttributeError(f"module 'flexsim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
