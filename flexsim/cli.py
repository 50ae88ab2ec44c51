"""Command line: ``flexsim run``, ``flexsim table1`` (thin layer over the library).

Exit status: 0 success; 2 invalid input (one line ``error: <key>: <message>`` on stderr, no
traceback); 3 the simulation diverged (the log up to that point is kept, attribute
``complete = False``); 1 anything else (set FLEXSIM_DEBUG=1 for the traceback).
"""

from __future__ import annotations

import json
import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from flexsim.errors import ScenarioError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None,
                  help="Simulate robots with flexible arms (Baruh & Tadikonda).")
# messages are plain text: no markup, no :emoji: codes, no wrapping (paths stay whole)
err = Console(stderr=True, highlight=False, emoji=False, markup=False, soft_wrap=True)
out = Console(highlight=False, emoji=False, markup=False, soft_wrap=True)

EXIT_INVALID, EXIT_DIVERGED, EXIT_FAILED = 2, 3, 1


def _version(value: bool) -> None:
    if value:
        from flexsim import __version__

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
                                       "items by index: links.0.EI=800); repeatable")]
AllowOutside = Annotated[bool, typer.Option(
    "--allow-outside", help="read table files (input.file, reference.file) also from outside "
                            "the scenario file's folder")]


def _guard(fn):
    """Run a command body, turning domain errors into one line and an exit status.

    numpy's floating-point warnings are silenced: a run that overflows is caught by the
    divergence checks and reported once, in words."""
    import numpy as np

    try:
        with np.errstate(all="ignore"):
            return fn()
    except ScenarioError as exc:
        err.print(f"error: {exc}", markup=False, soft_wrap=True)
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


def _safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "run"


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
    no_plots: Annotated[bool, typer.Option("--no-plots", help="write the log only")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
    allow_outside: AllowOutside = False,
) -> None:
    """Simulate a scenario: HDF5 log, PNG plots beside it, and a summary table.

    Single links, chains, closed loops and prescribed motion, as the scenario says; validity
    monitors (small motions, RK4 margin, divergence) in the summary.  Exit status: 0 success,
    2 invalid input (one line naming the key), 3 diverged (the log so far is kept, marked
    complete = False), 1 anything else.
    """

    def body() -> None:
        from flexsim.results.log import write_log
        from flexsim.results.outputs import scenario_inputs
        from flexsim.scenario import load_scenario
        from flexsim.system import build_system, run_system

        sc = load_scenario(scenario, set_ or [], allow_outside)
        built = build_system(sc)
        path = out_file or Path("results") / f"{_safe_name(sc.name)}.h5"
        _check_writable(path, scenario_inputs(sc, scenario), suffixes=(".h5",))
        for w in built.warnings:
            err.print(f"warning: {w}", markup=False)
        steps = getattr(built.system, "n_steps", None)
        with err.status(f"simulating {sc.name} ({built.kind.name}"
                        + (f", {steps} RK4 steps" if steps else "") + ") ...",
                        spinner="dots") if err.is_terminal and not as_json else _nothing():
            res = run_system(built)
        if res.diverged is not None:
            write_log(res.log, path)
            plots = [] if no_plots else _partial_plots(res.log, path)
            err.print(f"error: diverged: {res.diverged}; partial log (complete = False) in "
                      f"{path}" + (", plots of the run so far beside it" if plots else ""),
                      markup=False)
            raise typer.Exit(EXIT_DIVERGED)
        for w in res.monitor_warnings:
            err.print(f"warning: {w}", markup=False)
        write_log(res.log, path)
        plots = [] if no_plots else _plots(res.log, path)
        s = res.summary
        if as_json:
            print(json.dumps({"log": str(path), "plots": [str(p) for p in plots], **s}))
        else:
            _print_summary(sc.name, s, path, plots)

    _guard(body)


class _nothing:
    """A context manager that does nothing (no spinner when not on a terminal)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> bool:
        return False


def _partial_plots(log, path: Path) -> list[Path]:
    """The plots of a diverged run's partial log (none if the records are too few or too
    broken to draw: the log is what matters then)."""
    import numpy as np

    if len(log["time"]) < 2:
        return []
    try:
        with np.errstate(all="ignore"):
            return _plots(log, path)
    except Exception:  # a partial log with non-finite records may not plot
        return []


def _plots(log, path: Path) -> list[Path]:
    from flexsim.plots import plot_run

    return plot_run(log, path.with_suffix(""))


_LABELS = {
    "theta_final_rad": ("target θ_f", "rad"),
    "maneuver_time_s": ("maneuver time T", "s"),
    "theta_at_T_rad": ("θ(T), flexible", "rad"),
    "rigid_theta_at_T_rad": ("θ(T), rigid link", "rad"),
    "theta_end_rad": ("θ at end of run", "rad"),
    "max_abs_tip_deflection_m": ("max |tip deflection|", "m"),
    "max_abs_torque_Nm": ("peak |torque|", "N m"),
    "work_at_T_J": ("work W(T) (Eq. 57)", "J"),
    "work_end_J": ("work at end of run", "J"),
    "residual_elastic_energy_J": ("elastic energy at end of run", "J"),
    "max_abs_tracking_error_rad": ("max |θ_a − θ| (tracking error)", "rad"),
    "rms_tracking_error_rad": ("RMS tracking error", "rad"),
    "tracking_error_at_T_rad": ("tracking error at end of reference", "rad"),
    "max_abs_rate_error_rad_s": ("max |θ̇_a − θ̇|", "rad/s"),
    "rms_rate_error_rad_s": ("RMS rate error", "rad/s"),
    "max_abs_rigid_torque_Nm": ("peak |I₁ θ̈_a| (rigid arm)", "N m"),
    "reference_end_rad": ("reference at end of run", "rad"),
}


def _print_summary(name: str, s: dict[str, float], path: Path, plots: list[Path]) -> None:
    table = Table(title=f"flexsim run: {name}")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("unit")
    for key, (label, unit) in _LABELS.items():
        if key in s:
            table.add_row(label, f"{s[key]:.6g}", unit)
    for key, value in s.items():  # per-joint / per-link entries: the unit is in the name
        if key not in _LABELS and isinstance(value, (int, float)):
            stem, unit = key, ""
            for suffix, u in (("_rad_s", "rad/s"), ("_rad", "rad"), ("_Nm", "N m"),
                              ("_m", "m"), ("_J", "J"), ("_s", "s")):
                if key.endswith(suffix):
                    stem, unit = key[: -len(suffix)], u
                    break
            table.add_row(stem.replace("_", " "), f"{value:.6g}", unit)
    out.print(table)
    out.print(f"log: {path}" + (f"  plots: {path.with_suffix('')}_*.png" if plots else ""),
              markup=False)


@app.command("table1")
def table1_cmd(
    modes: Annotated[int, typer.Option("--modes", help="number of elastic modes")] = 4,
    as_json: Annotated[bool, typer.Option("--json", help='print {"h": [[...]], "m": [...], '
                                                         '"k": [...]}')] = False,
    mass: Annotated[float, typer.Option("--mass", help="mass per length m [kg/m]")] = 4.015,
    EI: Annotated[float, typer.Option("--EI", help="bending stiffness EI [N m^2]")] = 756.65,
    length: Annotated[float, typer.Option("--length", help="length L [m]")] = 3.657,
    shape: Annotated[str, typer.Option(
        "--shape", help="pinned-free | free-free | clamped-free")] = "pinned-free",
) -> None:
    """Table 1 of the paper: stiffening h_ij, modal mass m_ii, stiffness k_ii = ω_i² [1/s²]."""

    def body() -> None:
        import math

        from flexsim.model.beam import SHAPES
        from flexsim.table1 import PAPER, table1

        if not 1 <= modes <= 50:
            raise ScenarioError("--modes", f"must be between 1 and 50, got {modes}")
        for opt, v in (("--mass", mass), ("--EI", EI), ("--length", length)):
            if not (math.isfinite(v) and v > 0):
                raise ScenarioError(opt, f"must be a finite number > 0, got {v}")
        if shape not in SHAPES:
            raise ScenarioError("--shape", f"must be one of {', '.join(SHAPES)}, got {shape!r}")
        tab = table1(modes, shape, length, mass, EI)
        if as_json:
            print(json.dumps(tab.as_dict()))
            return
        t = Table(title=f"Table 1: h_ij, m_ii, k_ii ({shape}, m = {mass:g} kg/m, "
                        f"EI = {EI:g} N m², L = {length:g} m)")
        t.add_column("")
        for j in range(modes):
            t.add_column(f"h, j = {j + 1}", justify="right")
        t.add_column("m_ii", justify="right")
        t.add_column("k_ii [1/s²]", justify="right")
        for i in range(modes):
            t.add_row(f"i = {i + 1}", *[f"{v:.3f}" for v in tab.h[i]], f"{tab.m[i]:.3f}",
                      f"{tab.k[i]:.2f}")
        out.print(t)
        if (shape, mass, EI, length) == ("pinned-free", 4.015, 756.65, 3.657):
            printed = ", ".join(f"{v:.2f}" for v in PAPER["k"][:modes])
            out.print(f"paper prints k_ii = {printed}: ours are ~0.05 % higher, as the given "
                      "EI, m, L imply (see README).", markup=False)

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
        "--batch-size", help="cases per vectorised batch [default: 2500]")] = None,
    no_plots: Annotated[bool, typer.Option("--no-plots", help="write the tables only")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the report as JSON")] = False,
    allow_outside: AllowOutside = False,
    verify: Annotated[bool, typer.Option(
        "--verify", help="also run every case on the exact engine and add the deviation "
                         "columns verify_* (flexsim verify's scaled deviations)")] = False,
    verify_tol: Annotated[float, typer.Option(
        "--verify-tolerance", help="tolerance of --verify's verify_within_tolerance")] = 0.05,
) -> None:
    """Parameter study: vary scenario keys over a grid, a zip or a random sample."""

    def body() -> None:
        import rich.progress as rp

        from flexsim.sweep import default_out_dir, load_sweep, run_sweep

        if batch_size is not None and batch_size < 1:
            raise ScenarioError("--batch-size", f"must be >= 1, got {batch_size}")
        if dask is not None and not dask.strip():
            raise ScenarioError("--dask", "give a scheduler address or 'local'")
        resume_from = None
        if resume and not vary:     # the definition may come back from OUT/summary.h5
            resume_from = out_dir or default_out_dir(_scenario_name(scenario))
        sw = load_sweep(scenario, vary or [], set_ or [], zip_, random, seed, allow_outside,
                        resume_from=resume_from)
        target = out_dir or default_out_dir(sw.name)
        bar = rp.Progress(rp.TextColumn("sweep"), rp.BarColumn(), rp.MofNCompleteColumn(),
                          rp.TextColumn("{task.fields[rate]:>8} cases/s"),
                          rp.TimeElapsedColumn(), rp.TextColumn("ETA"),
                          rp.TimeRemainingColumn(), console=err, disable=as_json)
        state: dict = {}

        def on_start(total: int, done: int) -> None:
            state["task"] = bar.add_task("sweep", total=total, completed=done, rate="-")
            state["t0"], state["n"] = __import__("time").perf_counter(), 0
            bar.start()

        def progress(n_new: int, _steps: int) -> None:
            state["n"] += n_new
            dt = __import__("time").perf_counter() - state["t0"]
            bar.update(state["task"], advance=n_new, rate=f"{state['n'] / max(dt, 1e-9):.0f}")

        try:
            rep = run_sweep(sw, target, workers, dask, resume, keep_histories, batch_size,
                            not no_plots, progress, on_start, overwrite=overwrite,
                            verify=verify_tol if verify else None)
        except KeyboardInterrupt as exc:
            bar.stop()
            n_rows = getattr(exc, "n_rows", 0)
            if n_rows:
                err.print(f"interrupted: {n_rows} of {exc.n_cases} cases are in "
                          f"{exc.summary}; run again with --resume to complete the sweep")
            else:
                err.print(f"interrupted: no case finished; nothing written to {target}")
            raise typer.Exit(130) from None
        finally:
            bar.stop()
        for w in rep.warnings:
            err.print(f"warning: {w}", markup=False)
        info = {"out": str(rep.out_dir), "cases": rep.n_cases, "run": rep.n_run,
                "batches": rep.n_batches, "diverged": rep.diverged,
                "small_motion_violated": rep.small_motion_violated,
                "plan_s": round(rep.seconds_plan, 3), "run_s": round(rep.seconds_run, 3),
                "case_steps": rep.case_steps,
                "case_steps_per_s": rep.case_steps / rep.seconds_run if rep.seconds_run else 0,
                "plots": [str(p) for p in rep.plots]}
        if as_json:
            print(json.dumps(info))
        else:
            out.print(f"sweep {sw.name}: {rep.n_run} of {rep.n_cases} cases run in "
                      f"{rep.n_batches} batches ({rep.seconds_run:.2f} s, "
                      f"{info['case_steps_per_s']:.3g} case-steps/s); diverged: "
                      f"{rep.diverged}; small-motion violated: {rep.small_motion_violated}",
                      markup=False)
            out.print(f"table: {rep.out_dir}/summary.h5, summary.csv"
                      + (f"  plots: {len(rep.plots)} PNG" if rep.plots else ""), markup=False)

    _guard(body)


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
    no_plots: Annotated[bool, typer.Option("--no-plots", help="print only")] = False,
    as_json: Annotated[bool, typer.Option(
        "--json", help='print {"speed": [...], "in_plane": [[...], ...], '
                       '"out_of_plane": [[...], ...]} [rad/s]')] = False,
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
        from flexsim.scenario import MAX_MODES, load_scenario

        sc = load_scenario(scenario, set_ or [], allow_outside)
        if n_modes is not None and not 1 <= n_modes <= MAX_MODES:
            raise ScenarioError("--modes", f"must be between 1 and {MAX_MODES}, got {n_modes}")
        speeds = parse_speeds(speed) if speed is not None else None
        c = campbell(sc, speeds, joint, n_modes)
        plots = []
        if not no_plots:
            stem = out_stem or Path("results") / f"modes-{_safe_name(sc.name)}"
            _check_writable(Path(f"{stem}_campbell.png"))
            plots = plot_campbell(c, stem, hz)
        if as_json:
            print(json.dumps(c.as_json()))
            return
        t = Table(title=f"flexsim modes: {sc.name} ({c.model}, joint {c.joint}) [rad/s]")
        t.add_column("Ω [rad/s]", justify="right")
        t.add_column("μ", justify="right")
        n_in, n_out = c.in_plane.shape[1], c.out_of_plane.shape[1]
        for j in range(n_in):
            t.add_column(f"in {j + 1}", justify="right")
        for j in range(n_out):
            t.add_column(f"out {j + 1}", justify="right")
        for i, W in enumerate(c.speed):
            cells = [f"{v:.5g}" if v == v else "unstable"
                     for v in (*c.in_plane[i], *c.out_of_plane[i])]
            t.add_row(f"{W:.4g}", f"{W * c.scale:.4g}", *cells)
        out.print(t)
        link1 = " of link 1" if len(sc.spec.links) > 1 else ""
        out.print(f"λ = ω·{c.scale:.5g} s, μ = Ω·{c.scale:.5g} s (√(mL⁴/EI){link1})"
                  + (f"; plots: {', '.join(str(p) for p in plots)}" if plots else ""),
                  markup=False)
        for note in c.notes:
            out.print(f"note: {note}", markup=False)

    _guard(body)


@app.command("converge")
def converge_cmd(
    scenario: ScenarioArg,
    modes: Annotated[str, typer.Option("--modes", help="mode counts: START:STOP, a,b,c")] = "1:6",
    metric: Annotated[list[str] | None, typer.Option(
        "--metric", help="summary/monitor key to tabulate; repeatable")] = None,
    set_: SetOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="print every metric as JSON")] = False,
    allow_outside: AllowOutside = False,
) -> None:
    """Mode-count convergence: the run's metrics against the number of elastic modes."""

    def body() -> None:
        from flexsim.analysis.converge import convergence, parse_modes

        rep = convergence(scenario, parse_modes(modes), set_ or [], metric, allow_outside)
        if as_json:
            print(json.dumps(rep.as_json()))
            return
        from flexsim.analysis.converge import metric_label

        t = Table(title=f"flexsim converge: {rep.name} (dt = {rep.dt:.4g} s for every row)")
        t.add_column("modes", justify="right")
        for k in rep.shown:
            t.add_column(metric_label(k), justify="right")
        if any(rep.diverged):
            t.add_column("note")
        for i, n in enumerate(rep.modes):
            cells = [f"{rep.metrics[k][i]:.6g}" if k in rep.metrics else "-" for k in rep.shown]
            note = [f"diverged: {rep.diverged[i]}" if rep.diverged[i] else ""]
            t.add_row(str(n), *cells, *(note if any(rep.diverged) else []))
        out.print(t)
        out.print(f"columns: {rep.legend()}", markup=False)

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
    no_plots: Annotated[bool, typer.Option("--no-plots", help="write the logs only")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the result as JSON")] = False,
    allow_outside: AllowOutside = False,
) -> None:
    """Run the scenario on the modal engine and on the exact engine and compare them.

    Prints the deviations (max and final: frame angles, encoders, tip position, tip
    deflections, work, residual elastic energy) and each divided by its scale.  Exit status 0
    when every scaled deviation is within --tolerance, 4 when not, 3 if the exact run
    diverged, 2 for invalid input."""

    def body() -> None:
        from flexsim.analysis.verify import EXIT_OUT_OF_TOLERANCE, plot_verify, verify
        from flexsim.results.log import write_log

        v = verify(scenario, set_ or [], tolerance, allow_outside)
        folder = out_dir or Path("results") / f"verify-{_safe_name(v.name)}"
        paths = [folder / "modal.h5", folder / "exact.h5"]
        for p in paths:
            _check_writable(p)
        write_log(v.modal, paths[0])
        write_log(v.exact, paths[1])
        plots = ([] if no_plots or v.exact_diverged
                 else plot_verify(v, folder / _safe_name(v.name)))
        if as_json:
            print(json.dumps({**v.as_json(), "logs": [str(p) for p in paths],
                              "plots": [str(p) for p in plots]}))
        else:
            t = Table(title=f"flexsim verify: {v.name} (modal engine against the exact engine)")
            for col in ("quantity", "max |Δ|", "final |Δ|", "unit", "scale", "max/scale"):
                t.add_column(col, justify="left" if col == "quantity" else "right")
            for d in v.deviations:
                t.add_row(d.quantity, f"{d.max:.4g}", f"{d.final:.4g}", d.unit,
                          f"{d.scale:.4g}", f"{d.relative:.3g}")
            out.print(t)
            for n in v.notes:
                out.print(f"note: {n}", markup=False)
            verdict = "within" if v.within_tolerance else "NOT within"
            out.print(f"modal engine {verdict} tolerance {tolerance:g}; logs: "
                      f"{', '.join(str(p) for p in paths)}"
                      + (f"; plot: {', '.join(str(p) for p in plots)}" if plots else ""),
                      markup=False)
        if v.exact_diverged is not None:
            err.print(f"error: diverged: exact engine: {v.exact_diverged}", markup=False)
            raise typer.Exit(EXIT_DIVERGED)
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
) -> None:
    """Export a run log for spreadsheets: <stem>.csv (time and the root datasets), then
    <stem>_energy.csv, <stem>_rigid.csv, ... one per group; headers like theta_1 \\[rad]."""

    def body() -> None:
        from flexsim.results.export import export_csv

        for p in export_csv(log_file, out_dir):
            out.print(str(p), markup=False)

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

        log = read_log(log_file)
        path = out_file or log_file.with_suffix(".gif")
        _check_writable(path)
        out.print(f"animation: {animate(log, path, fps, frames)}", markup=False)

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

        log = read_log(log_file)
        stem = out_stem or log_file.with_suffix("")
        target = Path(f"{stem}.h5")
        _check_writable(target)
        try:
            plots = _plots(log, target)
        except KeyError as exc:
            raise ScenarioError("LOG", f"{log_file} lacks dataset {exc}; not a complete flexsim "
                                       "run log") from None
        for p in plots:
            out.print(str(p), markup=False)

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
        import numpy as np

        from flexsim.analysis.linearize import linearize, write_linear
        from flexsim.scenario import load_scenario

        sc = load_scenario(scenario, set_ or [], allow_outside)
        lm = linearize(sc, speed)
        path = out_file or Path("results") / f"linear-{_safe_name(sc.name)}.h5"
        _check_writable(path)
        files = write_linear(lm, path)
        for w in lm.warnings:
            err.print(f"warning: {w}", markup=False)
        poles = lm.poles()
        if as_json:
            print(json.dumps({"files": [str(f) for f in files], "states": list(lm.states),
                              "inputs": list(lm.inputs), "outputs": list(lm.outputs),
                              "equilibrium": lm.is_equilibrium,
                              "poles_real": poles.real.tolist(),
                              "poles_imag": poles.imag.tolist()}))
            return
        w = np.sort(poles.imag[poles.imag > 1e-9])
        n_in = len(lm.inputs)
        out.print(f"flexsim linearize: {sc.name} about Ω = {speed:g} rad/s: {len(lm.states)} "
                  f"states, {n_in} input{'s' if n_in != 1 else ''} ({', '.join(lm.inputs)}), "
                  f"{len(lm.outputs)} outputs ({', '.join(lm.outputs)})", markup=False)
        out.print("elastic frequencies [rad/s]: " + ", ".join(f"{v:.6g}" for v in w),
                  markup=False)
        out.print(f"written: {', '.join(str(f) for f in files)}", markup=False)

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
