"""Python API for notebooks and scripts: the same runs as the command line, without files.

Worked example (the paper's Figs. 5-8 maneuver, shortened to 1.2 s)::

    >>> import flexsim
    >>> sc = flexsim.load_scenario("scenarios/seed_open_loop.yaml",
    ...                            ["simulation.duration=1.2"])
    >>> log = flexsim.simulate(sc)                    # a flexsim.results.log.Log, nothing written
    >>> t, theta = log["time"], log["theta"][:, 0]   # [s], [rad]
    >>> round(float(log["rigid/theta"][1000, 0]), 6)  # the rigid link reaches θ_f = 2 at T = 1 s
    2.0
    >>> from flexsim.results.log import write_log
    >>> _ = write_log(log, "results/seed.h5")         # what ``flexsim run`` writes ...
    >>> back = flexsim.read_log("results/seed.h5")    # ... and reads back

``simulate`` dispatches exactly as ``flexsim run`` does (``flexsim.system``: closed loop when a
``controller`` is given, prescribed joint motion for ``input.prescribe``, a chain for more than
the paper's single link, the exact engine for ``model.engine: exact``, else the single link of
Eqs. 54-55) and applies the same validity monitors
(``flexsim.results.monitors``), so the returned log holds the datasets and attributes
``flexsim run``
writes (bar the file's ``flexsim_version`` and ``created`` stamps).  Invalid input raises
``flexsim.errors.ScenarioError`` (``key``, ``message``); a diverged run raises
``flexsim.drivers.simulate.DivergenceError`` whose ``log`` is the partial log ``flexsim run`` keeps.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from flexsim.drivers.trajectory import DivergenceError
from flexsim.errors import ScenarioError
from flexsim.results.log import Log
from flexsim.results.log import read_log as _read_log
from flexsim.scenario import Scenario
from flexsim.scenario import load_scenario as _load_scenario

__all__ = ["DivergenceError", "ScenarioError", "build_model", "load_scenario", "read_log",
           "read_summary", "run", "run_sweep", "simulate", "write_run"]


def load_scenario(path: str | Path, overrides: Sequence[str] = (),
                  allow_outside: bool = False) -> Scenario:
    """Read and validate a scenario file, with ``KEY=VALUE`` overrides as ``--set`` takes them.

    Example::

        sc = flexsim.load_scenario("scenarios/seed_open_loop.yaml", ["links.0.EI=800"])
        sc.spec.links[0].EI  # 800.0

    Tables (``input.file``, ...) are read only from under the scenario's folder unless
    ``allow_outside``.  Raises ``ScenarioError`` naming the key for any invalid input.
    """
    return _load_scenario(path, list(overrides), allow_outside)


def _as_scenario(scenario: Scenario | str | Path, overrides: Sequence[str]) -> Scenario:
    if isinstance(scenario, Scenario):
        if overrides:
            raise ScenarioError("overrides", "give overrides to load_scenario, or pass a path")
        return scenario
    return load_scenario(scenario, overrides)


def build_model(scenario: Scenario | str | Path, overrides: Sequence[str] = ()) -> Any:
    """Assemble a scenario's run without running it (``flexsim.system.build_system``).

    Returns the built system of the scenario's kind of run: a ``flexsim.build.System``
    (single link), ``flexsim.build_chain.ChainSystem`` (chains), a closed-loop, prescribed or
    exact-engine system.  ``system.warnings`` holds the build's warnings (also written into the
    log's ``warnings`` attribute).

    Example::

        system = flexsim.build_model("scenarios/seed_open_loop.yaml")
        system.modes.omega  # the pinned-free frequencies [rad/s]
    """
    from flexsim.system import build_system

    return build_system(_as_scenario(scenario, overrides)).system


def simulate(scenario: Scenario | str | Path, overrides: Sequence[str] = (), *,
             raise_on_divergence: bool = True, law: Any = None) -> Log:
    """Run a scenario (a ``Scenario`` or a path) and return its log, as ``flexsim run`` would.

    Example::

        log = flexsim.simulate("scenarios/planar_two_link.yaml", ["simulation.duration=0.1"])
        log["theta"].shape       # (records, joints) [rad]
        log.attrs["n_links"]     # 2

    A run that diverges (non-finite state, or the runaway check of
    ``flexsim.results.monitors``) raises
    ``DivergenceError``; its ``log`` attribute is the partial log (``complete = False``).  With
    ``raise_on_divergence=False`` that partial log is returned instead.
    """
    res = run(scenario, overrides, law=law)
    if res.diverged is not None and raise_on_divergence:
        raise DivergenceError(res.diverged, res.log)
    return res.log


def run(scenario: Scenario | str | Path, overrides: Sequence[str] = (), *,
        law: Any = None) -> Any:
    """Run a scenario and return a ``flexsim.system.RunResult``: ``log``, ``summary`` (the
    numbers ``flexsim run --json`` prints), ``monitor_warnings`` and ``diverged`` (None, or
    why the run stopped).

    ``law``: a Python control law for a closed-loop scenario, called at every sample as
    ``law(t, measurements, reference)`` and returning the joint torques [N m] (one per joint:
    ψ first with a base rotation), in place of ``controller.law`` (whose sample time, delay,
    sensors and estimator still apply; ``flexsim.controllers.designs.CallableLaw``).
    ``measurements`` maps ``q``, ``q_dot`` (encoders, per joint), ``theta_hat``,
    ``theta_hat_dot`` (the estimated absolute angles of ``controller.feedback``) and, per
    distributed sensor i, ``s<i>_<kind>`` and ``s<i>_<kind>_rate``; ``reference`` maps
    ``theta``, ``theta_dot``, ``theta_ddot``.  Example (joint PD with rigid feedforward)::

        def pd(t, m, r):
            return 65.5 * r["theta_ddot"] + 900.0 * (r["theta"] - m["q"]) \
                + 60.0 * (r["theta_dot"] - m["q_dot"])

        res = flexsim.run("scenarios/control/exact_single.yaml", law=pd)

    A callable that returns the wrong shape or a non-finite value raises ``ScenarioError``
    (key ``law``).
    """
    from flexsim.system import Built, build_system, run_system

    built = build_system(_as_scenario(scenario, overrides))
    if law is not None:
        if built.kind.name != "closed-loop":
            raise ScenarioError("law", "a Python law needs a closed-loop scenario (controller, "
                                       "reference, sensors)")
        if not callable(law):
            raise ScenarioError("law", f"must be callable, got {type(law).__name__}")
        from flexsim.drivers.closed_loop_chain import with_user_law

        built = Built(built.kind, with_user_law(built.system, law))
    return run_system(built)


def write_run(result: Any, path: str | Path, plots: bool = True) -> list[Path]:
    """Write a ``run`` result's log to ``path`` (HDF5, atomically) and, with ``plots``, its
    figures beside it (``<path stem>_*.png``, ``flexsim.plots.plot_run``); return the plot
    paths.  A diverged run's partial log (``complete = False``) is written all the same; its
    figures are drawn when its records allow (none for fewer than two records or records too
    broken to draw: the log is what matters then).  This is what ``flexsim run`` writes.

    The output policy of the command line applies (``flexsim.results.outputs.check_outputs``):
    before anything is written, ``path`` must end in ``.h5``, and neither it nor any plot name
    derived from it may be one of the run's inputs (``result.inputs``: the scenario file and
    its tables), a folder, a link, a read-only or non-regular file; else ``ScenarioError``
    (key ``--out``).  The log and its plots are written as one set
    (``flexsim.results.outputs.output_set``): an error or Ctrl-C leaves every target as it was.
    """
    import numpy as np

    from flexsim.plots import plot_run
    from flexsim.results.log import write_log
    from flexsim.results.outputs import (
        RUN_SUFFIXES,
        check_output,
        check_outputs,
        output_set,
        run_outputs,
    )

    inputs = tuple(getattr(result, "inputs", ()) or ())
    path = check_output(path, inputs, RUN_SUFFIXES)
    check_outputs(run_outputs(path, plots), inputs)
    with output_set():
        write_log(result.log, path)
        if not plots:
            return []
        if result.diverged is None:
            return plot_run(result.log, path.with_suffix(""))
        if len(result.log["time"]) < 2:
            return []
        try:
            with np.errstate(all="ignore"):
                return plot_run(result.log, path.with_suffix(""))
        except Exception:  # a partial log with non-finite records may not plot
            return []


def run_sweep(path: str | Path, out_dir: str | Path, vary: Sequence[str] = (),
              overrides: Sequence[str] = (), *, zip_: bool = False, random: int | None = None,
              seed: int | None = None, workers: int | None = None, resume: bool = False,
              keep_histories: bool = False, plots: bool = False, allow_outside: bool = False,
              **kwargs: Any):
    """Parameter study (``flexsim sweep``): ``flexsim.sweep.load_sweep`` +
    ``flexsim.sweep.run_sweep`` (which takes the loaded ``Sweep``; this one takes the file).

    ``vary`` items are ``KEY=SPEC`` (``start:stop:count``, ``log:start:stop:count``, ``a,b,c``);
    further keyword arguments (``dask``, ``batch_size``, ``progress``, ``on_start``) go to
    ``run_sweep``.  Returns its ``SweepReport``; the table is ``out_dir/summary.h5`` (read it
    with ``flexsim.read_summary``, also ``flexsim.sweep.read_summary``).  ``resume=True``
    without ``vary`` reads the sweep's definition back from ``out_dir/summary.h5``.

    Example::

        rep = flexsim.run_sweep("scenarios/seed_open_loop.yaml", "results/sw",
                                ["input.maneuver_time=0.8:1.2:5"], ["simulation.duration=1.5"])
        table = flexsim.read_summary(rep.out_dir / "summary.h5")  # column -> array
    """
    from flexsim.sweep import load_sweep
    from flexsim.sweep import run_sweep as run_loaded

    sw = load_sweep(path, list(vary), list(overrides), zip_, random, seed, allow_outside,
                    resume_from=out_dir if resume and not vary else None)
    return run_loaded(sw, out_dir, workers, resume=resume, keep_histories=keep_histories,
                      plots=plots, **kwargs)


def read_summary(path: str | Path) -> dict[str, Any]:
    """A sweep's ``summary.h5`` as columns (``flexsim.sweep.read_summary``): ``case``, every
    varied key, every metric, each an array in case-row order.

    Example::

        rep = flexsim.run_sweep("scenarios/seed_open_loop.yaml", "results/sw",
                                ["input.maneuver_time=0.8:1.2:5"])
        table = flexsim.read_summary(rep.out_dir / "summary.h5")
        table["theta_error_end_rad"]

    Also ``flexsim.sweep.read_summary`` (the sweep package's function).  A missing or
    malformed file raises ``ScenarioError("SUMMARY", ...)``."""
    from flexsim.sweep import read_summary as _read_summary

    return _read_summary(path)



def read_log(path: str | Path) -> Log:
    """Read an HDF5 log written by ``flexsim run`` (or ``flexsim.results.log.write_log``).

    A missing, unreadable, non-HDF5 or malformed file (external or virtual storage, datasets
    that are not numbers or too large to read, no proper ``time`` series:
    ``flexsim.results.logcheck``) raises ``ScenarioError("LOG", ...)``.

    Example::

        log = flexsim.read_log("results/seed-open-loop.h5")
        log.units["tip_deflection"]  # 'm'
    """
    return _read_log(Path(path))
