"""Command line: ``flexsim run``, ``flexsim table1`` (thin layer over the library).

Exit status: 0 success; 2 invalid input (one line ``error: <key>: <message>`` on stderr, no
traceback); 3 the simulation diverged (the log up to that point is kept, attribute
``complete = False``); 1 anything else (set FLEXSIM_DEBUG=1 for the traceback).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

from flexsim.errors import ScenarioError, one_line

#: a run whose kernels took longer than this to compile [s] says so on stderr
COMPILE_NOTE_S = 0.5

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None,
                  help="Simulate robots with flexible arms (Baruh & Tadikonda).")
# messages are plain text: no markup, no :emoji: codes, no wrapping (paths stay whole)
err = Console(stderr=True, highlight=False, emoji=False, markup=False, soft_wrap=True)
out = Console(highlight=False, emoji=False, markup=False, soft_wrap=True)

EXIT_INVALID, EXIT_DIVERGED, EXIT_FAILED = 2, 3, 1


def _version(value: bool) -> None:
    if value:
        from flexsim._version import __version__

        out.print(f"flexsim {__version__}", markup=False)
        raise typer.Exit()


@app.callback()
def _main(version: Annotated[bool, typer.Option(
        "--version", help="print the version and exit", callback=_version,
        is_eager=True)] = False) -> None:
    pass

#: shared option: tables (torque, reference, angle) outside the scenario's folder
ScenarioArg = Annotated[Path, typer.Argument(help="scenario YAML file", show_default=False,
                                            metavar="SCENARIO")]
LogArg = Annotated[Path, typer.Argument(help="HDF5 run log", show_default=False,
                                        metavar="LOG.h5")]
SetOpt = Annotated[list[str] | None, typer.Option(
    "--set", metavar="KEY=VALUE", help="override a scenario key, KEY=VALUE (dotted path, list "
                                       "items by index: links[0].EI=800 or links.0.EI=800); "
                                       "repeatable")]
AllowOutside = Annotated[bool, typer.Option(
    "--allow-outside", help="read table files (input.file, reference.file) also from outside "
                            "the scenario file's folder")]
JsonOpt = Annotated[bool, typer.Option("--json", help="print the result as one JSON object")]
NoPlotsOpt = Annotated[bool, typer.Option("--no-plots", help="write the data only, no PNG plots")]


def _guard(fn):
    """Run a command body, turning domain errors into one line and an exit status.

    numpy's floating-point warnings are silenced: a run that overflows is caught by the
    divergence checks and reported once, in words."""
    import numpy as np

    try:
        with np.errstate(all="ignore"):
            return fn()
    except ScenarioError as exc:
        err.print(f"error: {one_line(exc)}", markup=False, soft_wrap=True)
        raise typer.Exit(EXIT_INVALID) from None
    except typer.Exit:
        raise
    except KeyboardInterrupt:
        err.print("interrupted: no result written")
        raise typer.Exit(130) from None
    except Exception as exc:  # pragma: no cover - reported, not expected
        if os.environ.get("FLEXSIM_DEBUG"):
            raise
        err.print(f"error: internal: {exc.__class__.__name__}: {exc}", markup=False,
                  soft_wrap=True)
        raise typer.Exit(EXIT_FAILED) from None


def _log_warnings(*logs: Any) -> list[str]:
    """The warnings run logs carry (build and end-of-run warnings, the monitors'), each once,
    in order: what ``--json`` reports beside the numbers."""
    seen: list[str] = []
    for log in logs:
        for key in ("warnings", "monitor_warnings"):
            for w in str(log.attrs.get(key) or "").split("\n"):
                if w and w not in seen:
                    seen.append(w)
    return seen


def _safe_name(name: str) -> str:
    from flexsim.results.outputs import safe_name

    return safe_name(name)


def _say(lines: list[Any]) -> None:
    """Print a report (``flexsim.report``): rich tables and plain lines.  Nothing is cut:
    every table column folds (never "…"), and off a terminal (a pipe, a file) a table is
    printed at its natural width, whatever ``COLUMNS`` says (``flexsim.report.full_width``)."""
    from flexsim.report import full_width

    for item in lines:
        width = full_width(item, out)
        if width is None:
            out.print(item, markup=False)
            continue
        before = out.width
        out.width = width
        try:
            out.print(item, markup=False, crop=False)
        finally:
            out.width = before


def _scenario_name(path: Path) -> str:
    """A scenario file's ``name`` (its stem when it has none or cannot be read: the error
    comes from the loader that follows)."""
    from flexsim.scenario import _read_yaml

    try:
        data = _read_yaml(Path(path))
    except (ScenarioError, OSError):
        return Path(path).stem
    name = data.get("name") if isinstance(data, dict) else None
    return str(name) if name else Path(path).stem


def _check_writable(path: Path, inputs: Sequence[Path] = (),
                    suffixes: Sequence[str] | None = None) -> None:
    """Refuse an output target before any work (``flexsim.results.outputs.check_output``): not a
    regular writable file or new, one of ``inputs`` (the scenario file and the tables it reads:
    ``flexsim.results.outputs.scenario_inputs``), a suffix not in ``suffixes`` (default: any file
    kind
    flexsim writes; ``flexsim run`` passes ``(".h5",)``), under /proc, /sys, /dev, a name
    too long.  Creates nothing; raises ``ScenarioError("--out", ...)``."""
    from flexsim.results.outputs import OUTPUT_SUFFIXES, check_output

    check_output(path, inputs, OUTPUT_SUFFIXES if suffixes is None else suffixes)


@app.command()
def run(
    scenario: ScenarioArg,
    out_file: Annotated[Path | None, typer.Option(
        "--out", help="HDF5 log to write [default: results/<scenario name>.h5]")] = None,
    set_: SetOpt = None,
    no_plots: NoPlotsOpt = False,
    as_json: JsonOpt = False,
    allow_outside: AllowOutside = False,
) -> None:
    """Simulate a scenario: HDF5 log, PNG plots beside it, and a summary table.

    Single links, chains, closed loops and prescribed motion, as the scenario says; validity
    monitors (small motions, RK4 stability, divergence) and the run's own error estimates
    (modes, time step; the exact engine's discretisation) in the summary.  Exit status: 0 success,
    2 invalid input (one line naming the key), 3 diverged (the log so far is kept, marked
    complete = False), 1 anything else.
    """

    def body() -> None:
        from flexsim.api import write_run
        from flexsim.report import run_summary
        from flexsim.results.outputs import check_outputs, run_outputs, scenario_inputs
        from flexsim.scenario import load_scenario
        from flexsim.system import COMPILE_WAIT, run_system

        sc = load_scenario(scenario, set_ or [], allow_outside)
        path = out_file or Path("results") / f"{_safe_name(sc.name)}.h5"
        inputs = scenario_inputs(sc, scenario)
        _check_writable(path, inputs, suffixes=(".h5",))
        check_outputs(run_outputs(path, not no_plots), inputs)   # every name, before the run
        from numba.core import event

        built, said, in_build = _build_noted(sc, as_json)
        steps = getattr(built.system, "n_steps", None)

        with _Progress(f"simulating {sc.name}", err.is_terminal and not as_json,
                       f"simulating {sc.name} ({built.kind.name}"
                       + (f", {steps} RK4 steps" if steps else "") + ") ..."), \
                event.install_listener("numba:compile", said), \
                event.install_listener("numba:compile", event.TimingListener()) as compiled, \
                event.install_listener(COMPILE_WAIT, event.TimingListener()) as waited:
            res = run_system(built)
        spent = sum(t.duration for t in (in_build, compiled, waited) if t.done)
        if spent > COMPILE_NOTE_S and not as_json:
            err.print(f"note: compiled flexsim's kernels in {spent:.1f} s (first run on this "
                      "machine; numba keeps them in its disk cache for the next runs)",
                      markup=False)
        if res.diverged is None:
            for w in res.monitor_warnings:
                err.print(f"warning: {w}", markup=False)
        plots = write_run(res, path, not no_plots)
        if res.diverged is not None:
            err.print(f"error: diverged: {res.diverged}; partial log (complete = False) in "
                      f"{path}" + (", plots of the run so far beside it" if plots else ""),
                      markup=False)
            raise typer.Exit(EXIT_DIVERGED)
        frame = res.log.attrs.get("tip_deflection_frame")
        if as_json:
            print(json.dumps({"log": str(path), "plots": [str(p) for p in plots],
                              **res.summary, "tip_deflection_frame": frame,
                              "warnings": [*built.warnings, *res.monitor_warnings]}))
        else:
            _say(run_summary(sc.name, res.summary, path, plots, frame))

    _guard(body)


def _build_noted(sc: Any, as_json: bool) -> tuple[Any, Any, Any]:
    """``flexsim run``'s build, its warnings and compile note on stderr: (the built run, the
    compile-note listener (``_compile_note``), the timing of the build's compiles)."""
    from numba.core import event

    from flexsim.system import build_system

    said = _compile_note("run", as_json)
    with event.install_listener("numba:compile", said), \
            event.install_listener("numba:compile", event.TimingListener()) as in_build:
        built = build_system(sc)      # (a chain's start check compiles its terms)
    for w in built.warnings:
        err.print(f"warning: {w}", markup=False)
    if built.kind.name == "closed-loop":
        from flexsim.drivers.loop_map import loop_warnings

        for w in loop_warnings(built.system, sc.spec.simulation.duration):
            err.print(f"warning: {w}", markup=False)
    note = built.compile_note()
    if note and not as_json and not said.said:
        said.said = True
        err.print(f"note: {note}", markup=False)
    return built, said, in_build


def _compiles_noted(as_json: bool, what: str) -> Any:
    """A context in which this process's first numba compile says, once, that the command
    compiles (``_compile_note``): a cold sweep's planning builds its cases in this process."""
    from numba.core import event

    return event.install_listener("numba:compile", _compile_note(what, as_json))


def _compile_note(what: str, quiet: bool = False) -> Any:
    """A numba compile listener that says on stderr, once, that the command (``what``: run,
    sweep) compiles, when the first compile starts, in the build (a chain's start check) or
    in the run; its ``said`` also stands for the engine's own note (``Built.compile_note``)
    printed after the build; ``quiet`` (``--json``): nothing.
    (numba is imported here, not with the CLI: ``flexsim --help`` does not load it.)"""
    from numba.core import event

    class CompileNote(event.Listener):
        def __init__(self) -> None:
            self.said = quiet

        def on_start(self, ev: Any) -> None:
            if not self.said:
                self.said = True
                err.print(f"note: compiling flexsim's kernels (first {what} on this machine) "
                          "...", markup=False)

        def on_end(self, ev: Any) -> None:
            pass

    return CompileNote()


class _Progress:
    """% and ETA of a long computation on stderr (``flexsim.progress``): on a terminal only, and
    only once it has run ~2 s (before that, ``spinner``'s line, if given); nothing on a pipe."""

    DELAY_S = 2.0

    def __init__(self, what: str, enabled: bool, spinner: str | None = None) -> None:
        import time

        self.what, self.enabled, self.spinner = what, enabled, spinner
        self._clock = time.monotonic
        self.bar = self.status = None

    def __enter__(self):
        from flexsim.progress import reporting

        self.t0 = self._clock()
        if self.enabled and self.spinner:
            self.status = err.status(self.spinner, spinner="dots")
            self.status.start()
        self._ctx = reporting(self.sink if self.enabled else None)
        self._ctx.__enter__()
        return self

    def sink(self, fraction: float) -> None:
        if self.bar is None:
            if self._clock() - self.t0 < self.DELAY_S or fraction >= 1.0:
                return
            import rich.progress as rp

            if self.status is not None:
                self.status.stop()
                self.status = None
            self.bar = rp.Progress(rp.TextColumn(self.what), rp.BarColumn(),
                                   rp.TaskProgressColumn(), rp.TimeElapsedColumn(),
                                   rp.TextColumn("ETA"), rp.TimeRemainingColumn(),
                                   console=err, transient=True)
            self.task = self.bar.add_task(self.what, total=1.0)
            self.bar.start()
        # never backwards: a computation that runs a second pass (the exact engine's error
        # estimate) holds the bar until it passes the first
        self.bar.update(self.task, completed=max(fraction, self.bar.tasks[0].completed))

    def __exit__(self, *exc) -> bool:
        self._ctx.__exit__(*exc)
        if self.status is not None:
            self.status.stop()
        if self.bar is not None:
            self.bar.stop()
        return False


class _nothing:
    """A context manager that does nothing (no spinner when not on a terminal)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> bool:
        return False


@app.command("table1")
def table1_cmd(
    modes: Annotated[int, typer.Option("--modes", help="number of elastic modes")] = 4,
    as_json: Annotated[bool, typer.Option("--json", help='print {"h": [[...]], "m": [...], '
                                                         '"k": [...]}')] = False,
    mass: Annotated[float, typer.Option("--mass", help="mass per length m [kg/m]")] = 4.015,
    EI: Annotated[float, typer.Option("--EI", help="bending stiffness EI [N m^2]")] = 756.65,
    length: Annotated[float, typer.Option("--length", help="length L [m]")] = 3.657,
    shape: Annotated[str, typer.Option(
        "--shape", help="admissible functions: pinned-free, free-free, clamped-free, ... (an "
                        "unknown name lists them all)")] = "pinned-free",
) -> None:
    """Table 1 of the paper: stiffening h_ij, modal mass m_ii, stiffness k_ii = ω_i² [1/s²]."""

    def body() -> None:
        from flexsim.report import table1_report
        from flexsim.table1 import table1

        tab = table1(modes, shape, length, mass, EI)      # (its bounds: flexsim.scenario.bounds)
        if as_json:
            print(json.dumps(tab.as_dict()))
        else:
            _say(table1_report(tab, modes, shape, mass, EI, length))

    _guard(body)


@app.command("sweep")
def sweep_cmd(
    scenario: Annotated[Path, typer.Argument(help="scenario YAML file (may hold a sweep: "
                                                  "section)", show_default=False,
                                             metavar="SCENARIO")],
    vary: Annotated[list[str] | None, typer.Option(
        "--vary", metavar="KEY=SPEC", help="KEY=SPEC: start:stop:count, "
                                           "log:start:stop:count or a,b,c; repeatable")] = None,
    zip_: Annotated[bool, typer.Option("--zip", help="pair the value lists instead of the "
                                                     "full grid")] = False,
    random: Annotated[int | None, typer.Option(
        "--random", help="N random samples of the varied ranges")] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="seed for --random "
                                                               "[default: 0]")] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", metavar="KEY=VALUE", help="fixed override KEY=VALUE for every case; "
                                           "repeatable")] = None,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="output folder [default: results/sweep-<scenario name>, or "
                      "results/<scenario name> when that starts with 'sweep']")] = None,
    workers: Annotated[int | None, typer.Option(
        "--workers", help="local processes [default: the machine's cores]")] = None,
    dask: Annotated[str | None, typer.Option(
        "--dask", help="run batches on a Dask scheduler ADDRESS, or 'local' for a "
                       "LocalCluster")] = None,
    resume: Annotated[bool, typer.Option(
        "--resume", help="run only the cases missing from OUT/summary.h5; without --vary the "
                         "sweep's definition is read back from there")] = False,
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="replace the sweep in OUT (its summary, histories and plots; "
                            "without --resume or --overwrite an OUT holding a summary.h5 is "
                            "refused)")] = False,
    keep_histories: Annotated[bool, typer.Option(
        "--keep-histories", help="also write every case's log to OUT/histories/")] = False,
    batch_size: Annotated[int | None, typer.Option(
        "--batch-size", help="cases per vectorised batch [default: 640]")] = None,
    no_plots: NoPlotsOpt = False,
    as_json: JsonOpt = False,
    allow_outside: AllowOutside = False,
    verify: Annotated[bool, typer.Option(
        "--verify", help="also run every case on the exact engine and add the deviation "
                         "columns verify_* (flexsim verify's scaled deviations)")] = False,
    verify_tol: Annotated[float, typer.Option(
        "--verify-tolerance", help="tolerance of --verify's verify_within_tolerance")] = 0.05,
    estimates: Annotated[bool | None, typer.Option(
        "--estimates/--no-estimates", help="each case's own error estimates (modes, time "
                                           "step, the paper's model) as flexsim run gives "
                                           "them, columns error_estimate_*, and the "
                                           "warnings of those above threshold (default: "
                                           "on; off is 1.7-7x faster)")] = True,
) -> None:
    """Parameter study: vary scenario keys over a grid, a zip or a random sample."""

    def body() -> None:
        from flexsim.sweep import default_out_dir, load_sweep, run_sweep

        _check_sweep_options(batch_size, verify_tol, workers, dask)
        # without --vary, --resume reads the sweep's definition back from OUT/summary.h5
        resume_from = (out_dir or default_out_dir(_scenario_name(scenario))
                       if resume and not vary else None)
        sw = load_sweep(scenario, vary or [], set_ or [], zip_, random, seed, allow_outside,
                        resume_from=resume_from)
        target = out_dir or default_out_dir(sw.name)
        bar = _SweepProgress(disable=as_json)
        try:
            with _compiles_noted(as_json, "sweep"):   # planning builds the cases here (a
                rep = run_sweep(sw, target, workers, dask, resume, keep_histories,  # chain's
                                batch_size, not no_plots, bar.advance, bar.start,  # start
                                overwrite=overwrite,                   # check compiles)
                                verify=verify_tol if verify else None, estimates=estimates)
        except KeyboardInterrupt as exc:
            bar.stop()
            _say_interrupted(exc, target)
            raise typer.Exit(130) from None
        finally:
            bar.stop()
        _say_sweep(sw.name, rep, as_json)

    _guard(body)


def _check_sweep_options(batch_size: int | None, verify_tol: float, workers: int | None,
                         dask: str | None) -> None:
    """Refuse `flexsim sweep`'s bad option values before the scenario is read."""
    from flexsim.scenario.bounds import check_tolerance
    from flexsim.sweep.execute import check_workers

    if batch_size is not None and batch_size < 1:
        raise ScenarioError("--batch-size", f"must be >= 1, got {batch_size}")
    check_tolerance(verify_tol, "--verify-tolerance")   # the bound of verify --tolerance
    check_workers(workers)
    if dask is not None and not dask.strip():
        raise ScenarioError("--dask", "give a scheduler address or 'local'")


def _say_interrupted(exc: KeyboardInterrupt, target: Path) -> None:
    """What an interrupted sweep left behind (the rows the summary holds, if any)."""
    n_rows = getattr(exc, "n_rows", 0)
    if n_rows:
        err.print(f"interrupted: {n_rows} of {exc.n_cases} cases are in "
                  f"{exc.summary}; run again with --resume to complete the sweep")
    else:
        err.print(f"interrupted: no case finished; nothing written to {target}")



def _say_sweep(name: str, rep: Any, as_json: bool) -> None:
    """A finished sweep's warnings (stderr) and report (stdout: the table or ``--json``)."""
    from flexsim.report import sweep_report

    for w in rep.warnings:
        err.print(f"warning: {w}", markup=False)
    info, lines = sweep_report(name, rep)
    if as_json:
        print(json.dumps({**info, "warnings": list(rep.warnings)}))
    else:
        _say(lines)


class _SweepProgress:
    """The sweep's progress bar on stderr: cases done, cases/s, elapsed time and ETA."""

    def __init__(self, disable: bool) -> None:
        import time

        import rich.progress as rp

        self._clock = time.perf_counter
        self.bar = rp.Progress(rp.TextColumn("sweep"), rp.BarColumn(), rp.MofNCompleteColumn(),
                               rp.TextColumn("{task.fields[rate]:>8} cases/s"),
                               rp.TimeElapsedColumn(), rp.TextColumn("ETA"),
                               rp.TimeRemainingColumn(), console=err, disable=disable)

    def start(self, total: int, done: int) -> None:
        self.task = self.bar.add_task("sweep", total=total, completed=done, rate="-")
        self.t0, self.n = self._clock(), 0
        self.bar.start()

    def advance(self, n_new: int, _steps: int) -> None:
        self.n += n_new
        rate = self.n / max(self._clock() - self.t0, 1e-9)
        self.bar.update(self.task, advance=n_new, rate=f"{rate:.0f}")

    def stop(self) -> None:
        self.bar.stop()


@app.command("modes")
def modes_cmd(
    scenario: ScenarioArg,
    speed: Annotated[str | None, typer.Option(
        "--speed", help="START:STOP:COUNT or a,b,c [rad/s] [default: 0 to the spin-up's "
                        "omega_s, or to 3 ω_1, 51 values]")] = None,
    joint: Annotated[str | None, typer.Option(
        "--joint", help="locked (prescribed motion) | free (no torque) [default: locked when "
                        "the input is prescribed, else free]")] = None,
    n_modes: Annotated[int | None, typer.Option(
        "--modes", help="modes per direction [default: the link's]")] = None,
    set_: SetOpt = None,
    out_stem: Annotated[Path | None, typer.Option(
        "--out", help="plot stem [default: results/modes-<scenario name>]")] = None,
    no_plots: NoPlotsOpt = False,
    as_json: Annotated[bool, typer.Option(
        "--json", help='print {"speed": [...], "in_plane": [[...], ...], '
                       '"out_of_plane": [[...], ...], "warnings": [...]} [rad/s]')] = False,
    allow_outside: AllowOutside = False,
    hz: Annotated[bool, typer.Option("--hz", help="plot frequencies in Hz (the table stays "
                                                  "in rad/s)")] = False,
) -> None:
    """Frequencies linearised about steady rotation against speed, and the Campbell plot.

    Chains, base rotation and out-of-plane modes (modes_out) go through the chain engine,
    linearised about the initial configuration: the base turning at Ω (base_rotation), else the
    whole arm turning rigidly about joint 1; velocity (gyroscopic) terms are left out."""

    def body() -> None:
        from flexsim.analysis.modes import campbell, parse_speeds, plot_campbell
        from flexsim.report import modes_report
        from flexsim.results.outputs import (
            CAMPBELL_PLOTS,
            check_outputs,
            plot_paths,
            scenario_inputs,
        )
        from flexsim.scenario import MAX_MODES, load_scenario

        sc = load_scenario(scenario, set_ or [], allow_outside)
        if n_modes is not None and not 1 <= n_modes <= MAX_MODES:
            raise ScenarioError("--modes", f"must be between 1 and {MAX_MODES}, got {n_modes}")
        speeds = parse_speeds(speed) if speed is not None else None
        stem = out_stem or Path("results") / f"modes-{_safe_name(sc.name)}"
        if not no_plots:      # every derived name, before the work
            check_outputs(plot_paths(stem, CAMPBELL_PLOTS), scenario_inputs(sc, scenario))
        c = campbell(sc, speeds, joint, n_modes)
        plots = []
        if not no_plots:
            plots = plot_campbell(c, stem, hz)
        if as_json:
            print(json.dumps({**c.as_json(), "warnings": list(c.notes)}))
        else:
            _say(modes_report(c, sc.name, len(sc.spec.links), plots))

    _guard(body)


@app.command("converge")
def converge_cmd(
    scenario: ScenarioArg,
    modes: Annotated[str, typer.Option("--modes", help="mode counts: START:STOP, a,b,c")] = "1:6",
    dt: Annotated[str | None, typer.Option(
        "--dt", help="time steps [s], decreasing (a,b,c): a time-step study at the scenario's "
                     "modes instead of the mode counts")] = None,
    metric: Annotated[list[str] | None, typer.Option(
        "--metric", help="summary/monitor key to tabulate; repeatable")] = None,
    set_: SetOpt = None,
    as_json: JsonOpt = False,
    allow_outside: AllowOutside = False,
) -> None:
    """Convergence: the run's metrics, and its own error estimates, against the number of
    elastic modes (or, with --dt, against the time step)."""

    def body() -> None:
        from flexsim.analysis.converge import convergence, parse_dts, parse_modes
        from flexsim.report import converge_report

        dts = parse_dts(dt) if dt is not None else None
        rep = convergence(scenario, None if dts else parse_modes(modes), set_ or [], metric,
                          allow_outside, dts)
        if as_json:
            print(json.dumps(rep.as_json()))
        else:
            _say(converge_report(rep))

    _guard(body)


@app.command("verify")
def verify_cmd(
    scenario: ScenarioArg,
    tolerance: Annotated[float, typer.Option(
        "--tolerance", help="largest scaled deviation accepted (0.05 = 5 %; the scales are "
                            "listed in the table)")] = 0.05,
    set_: SetOpt = None,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="folder for both logs and the overlay plot "
                      "[default: results/verify-<scenario name>]")] = None,
    no_plots: NoPlotsOpt = False,
    as_json: JsonOpt = False,
    allow_outside: AllowOutside = False,
) -> None:
    """Run the scenario on the modal engine and on the exact engine and compare them.

    Prints the deviations (max and final: frame angles, encoders, tip position, tip
    deflections, work, residual vibration energy), each divided by its scale, with the exact
    run's own error (judge/scale) and the verdict it allows.  Exit status 0 when every
    quantity is within --tolerance whatever the judge's error, 4 when one is not, 5 when the
    judge's own error is too large to tell, 3 if the exact run diverged, 2 for invalid
    input."""

    def body() -> None:
        from flexsim.analysis.verify import (
            EXIT_OUT_OF_TOLERANCE,
            EXIT_UNDECIDED,
            UNDECIDED,
            verify,
            verify_outputs,
            write_verify,
        )
        from flexsim.report import verify_report
        from flexsim.results.outputs import check_outputs, scenario_inputs
        from flexsim.scenario import load_scenario

        sc = load_scenario(scenario, set_ or [], allow_outside)
        folder = out_dir or Path("results") / f"verify-{_safe_name(sc.name)}"
        check_outputs(verify_outputs(folder, sc.name, not no_plots),   # before the two runs
                      scenario_inputs(sc, scenario))
        with _Progress(f"verify {sc.name}", err.is_terminal and not as_json,
                       "verify: the modal and the exact engine ..."):
            v = verify(scenario, set_ or [], tolerance, allow_outside)
        paths, plots = write_verify(v, folder, not no_plots, scenario_inputs(sc, scenario))
        if as_json:
            print(json.dumps({**v.as_json(), "logs": [str(p) for p in paths],
                              "plots": [str(p) for p in plots],
                              "warnings": _log_warnings(v.modal, v.exact)}))
        else:
            _say(verify_report(v, tolerance, paths, plots))
        if v.exact_diverged is not None:
            err.print(f"error: diverged: exact engine: {v.exact_diverged}", markup=False)
            raise typer.Exit(EXIT_DIVERGED)
        if v.verdict == UNDECIDED:
            raise typer.Exit(EXIT_UNDECIDED)
        if not v.within_tolerance:
            raise typer.Exit(EXIT_OUT_OF_TOLERANCE)

    _guard(body)


@app.command("export")
def export_cmd(
    log_file: LogArg,
    csv: Annotated[bool, typer.Option("--csv", help="one CSV per group of the log, units in "
                                                    "the headers (the only format so far)")
                   ] = True,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="folder for the CSV files [default: the log's folder]")] = None,
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="replace existing CSV files of these names even when no earlier "
                            "export wrote them")] = False,
) -> None:
    """Export a run log for spreadsheets: <stem>.csv (time and the root datasets), then
    <stem>_energy.csv, <stem>_rigid.csv, ... one per group; headers like theta_1 \\[rad]."""

    def body() -> None:
        from flexsim.results.export import export_csv

        _say([str(p) for p in export_csv(log_file, out_dir, overwrite)])

    _guard(body)


@app.command("animate")
def animate_cmd(
    log_file: LogArg,
    out_file: Annotated[Path | None, typer.Option(
        "--out", help="animation to write, .gif (Pillow) or .mp4 (needs ffmpeg on PATH) "
                      "[default: the log's name with .gif]")] = None,
    fps: Annotated[int, typer.Option("--fps", help="frames per second of the animation")] = 20,
    frames: Annotated[int | None, typer.Option(
        "--frames", help="number of frames, spread evenly over the run [default: the records, "
                         "at most 100]")] = None,
) -> None:
    """Animate a run log: the deformed arm (mode shapes × modal coordinates), time and angles."""

    def body() -> None:
        from flexsim.api import read_log
        from flexsim.plots.animate import animate
        from flexsim.results.logcheck import check_drawable

        path = out_file or log_file.with_suffix(".gif")
        _check_writable(path, [log_file])
        log = read_log(log_file)
        check_drawable(log.data, log.attrs, log_file)
        with _Progress(f"animate {path.name}", err.is_terminal, "drawing frames ..."):
            written = animate(log, path, fps, frames)
        out.print(f"animation: {written}", markup=False)

    _guard(body)


@app.command("plot")
def plot_cmd(
    log_file: LogArg,
    out_stem: Annotated[Path | None, typer.Option(
        "--out", help="stem of the PNG files [default: beside the log, <log stem>_*.png]")] = None,
) -> None:
    """Redraw a run log's figures (the PNGs that flexsim run draws beside its log)."""

    def body() -> None:
        from flexsim.api import read_log
        from flexsim.plots import plot_run
        from flexsim.results.logcheck import check_drawable
        from flexsim.results.outputs import RUN_PLOTS, check_outputs, output_set, plot_paths

        stem = out_stem or log_file.with_suffix("")
        _check_writable(Path(f"{stem}.h5"))
        check_outputs(plot_paths(stem, RUN_PLOTS), [log_file])
        log = read_log(log_file)
        check_drawable(log.data, log.attrs, log_file)
        try:
            with output_set():
                plots = plot_run(log, Path(stem))
        except KeyError as exc:
            raise ScenarioError("LOG", f"{log_file} lacks dataset {exc}; not a complete flexsim "
                                       "run log") from None
        _say([str(p) for p in plots])

    _guard(body)


@app.command("linearize")
def linearize_cmd(
    scenario: ScenarioArg,
    speed: Annotated[float, typer.Option(
        "--speed", help="steady rotation rate Ω to linearise about [rad/s] (0: rest)")] = 0.0,
    out_file: Annotated[Path | None, typer.Option(
        "--out", help="FILE.h5 or FILE.mat; both are written [default: "
                      "results/linear-<scenario name>.h5 and .mat]")] = None,
    set_: SetOpt = None,
    as_json: Annotated[bool, typer.Option(
        "--json", help='print {"files": [...], "states": [...], "inputs": [...], "outputs": '
                       '[...], "equilibrium": true, "poles_real": [...], "poles_imag": [...]}'
    )] = False,
    allow_outside: AllowOutside = False,
) -> None:
    """Linear model A, B, C, D about rest or steady rotation (states y, ẏ; inputs the joint
    torques; outputs the encoders and their rates, then the configured sensors (single link) or
    the tip deflections (chains)), to HDF5 and MATLAB .mat.

    A point that is not an equilibrium (gravity) is linearised all the same; a warning says
    so and the files keep the dropped force as residual_force.  In Python,
    flexsim.analysis.linearize.to_statespace(lm) gives a python-control StateSpace."""

    def body() -> None:
        from flexsim.analysis.linearize import linear_outputs, linearize, write_linear
        from flexsim.report import linearize_report
        from flexsim.results.outputs import check_outputs, scenario_inputs
        from flexsim.scenario import load_scenario

        sc = load_scenario(scenario, set_ or [], allow_outside)
        path = out_file or Path("results") / f"linear-{_safe_name(sc.name)}.h5"
        inputs = scenario_inputs(sc, scenario)
        check_outputs(linear_outputs(path), inputs)         # both files, before the work
        lm = linearize(sc, speed)
        files = write_linear(lm, path, inputs)
        for w in lm.warnings:
            err.print(f"warning: {w}", markup=False)
        info, lines = linearize_report(lm, sc.name, speed, files)
        if as_json:
            print(json.dumps({**info, "warnings": list(lm.warnings)}))
        else:
            _say(lines)

    _guard(body)


@app.command("loop")
def loop_cmd(
    scenario: ScenarioArg,
    plant: Annotated[str | None, typer.Option(
        "--plant", help="modal or exact: the plant to analyse the loop on [default: the "
                        "scenario's model.engine]")] = None,
    modes: Annotated[int | None, typer.Option(
        "--modes", help="elastic modes of every link (the modal plant's, the control "
                        "model's default) [default: the scenario's]")] = None,
    along: Annotated[float, typer.Option(
        "--along", help="seconds of the run's start the loop is also linearised along "
                        "(on its own trajectory; 0: about the start only)")] = 0.05,
    set_: SetOpt = None,
    as_json: Annotated[bool, typer.Option(
        "--json", help='print {"spectral_radius": ..., "worst_frequency_rad_s": ..., '
                       '"worst_damping_ratio": ..., "verdict": ..., "resolution": ..., '
                       '"marginal_band": ...}')] = False,
    allow_outside: AllowOutside = False,
) -> None:
    """Linearise the sampled closed loop (sensing, estimation, law, delay, hold, plant) about
    the start: the spectral radius max|z| of its sample-to-sample map, the worst eigenvalue's
    frequency and damping, the modes the loop does not reach, and stable / marginal /
    unstable (marginal: |max|z| - 1| within max(1e-6, 10 x the printed resolution)); and
    along the first --along seconds of its run (unstable there: unstable).  Writes nothing."""

    def body() -> None:
        from flexsim.analysis.loop import format_report, loop_analysis
        from flexsim.scenario import load_scenario

        sc = load_scenario(scenario, set_ or [], allow_outside)
        rep = loop_analysis(sc, plant, modes, along)
        if as_json:
            print(json.dumps(rep.as_dict()))
        else:
            _say(format_report(rep).splitlines())

    _guard(body)


def main() -> None:  # console-script entry point
    # A command keeps what it imported (numba's typing tables, scipy, pydantic: ~10^5 objects)
    # to its end: fewer young-generation passes over them while it runs, and none at exit,
    # where the interpreter's teardown would otherwise spend ~0.3 s collecting them (atexit
    # runs before that teardown; gc.freeze moves every object out of the collector's sight).
    import atexit
    import gc

    gc.set_threshold(10_000, 10, 10)
    atexit.register(gc.freeze)
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
