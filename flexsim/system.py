"""Scenario -> System -> Log: the one place that decides what kind of run a scenario is.

Every entry point (``flexsim run``, ``flexsim.simulate``, ``flexsim converge``, the sweep's
per-case path, ``flexsim verify``) goes through ``build_system`` and ``run_system``, so the
same scenario gives the same answer everywhere (tested over every shipped scenario).

Kinds of run, chosen from the scenario once (``flexsim.scenario.kind.kind_name``; ``run_kind``
gives its build, driver and summary):

=====================  =====================================================================
``closed-loop``        a controller, on any arm and either engine (the one closed-loop driver,
                       ``flexsim.drivers.closed_loop_chain``: the single link's closed form, the
                       modal chain or the exact engine as the plant)
``exact``              ``model.engine: exact`` without a controller, open loop: the
                       geometrically exact plant (built by ``flexsim.build.build``, run by
                       ``flexsim.drivers.exact_run``)
``prescribed``         ``input.prescribe`` on any engine (``flexsim.drivers.prescribed``: the
                       ``prescribe`` and ``run_prescribed`` of the engine's record)
``chain``              open loop on the modal chain (``flexsim.build.build``: its engine's
                       builder, ``flexsim.build_chain``)
``single-link``        open loop on the closed form of Eqs. 54-55 (``flexsim.build.build``)
=====================  =====================================================================

The divergence policy lives here too (``run_system``): a non-finite state or the monitors'
runaway check ends the run; the partial log (``complete = False``) carries the monitors'
report, and ``RunResult.diverged`` says why.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.model.beam import link_shapes
from flexsim.results.log import Log
from flexsim.results.summary import summary
from flexsim.scenario import Scenario, ScenarioSpec
from flexsim.scenario.kind import (
    beyond_single_link,
    exact_engine,
    kind_name,
    paper_model,
    prescribes_motion,
)


@dataclass(frozen=True)
class RunKind:
    """The build and driver of one kind of run (module docstring) and the summary of its log
    (``flexsim.results.summary.summary``, the same function for every kind)."""

    name: str
    build: Callable[[Scenario], Any]
    simulate: Callable[[Any], Log]
    summary: Callable[[Log], dict[str, float]]


def _single_link() -> RunKind:
    from flexsim.build import build
    from flexsim.drivers.simulate import simulate

    return RunKind("single-link", build, simulate, summary)


def _chain() -> RunKind:
    from flexsim.build import build
    from flexsim.drivers.simulate_chain import simulate_chain

    return RunKind("chain", build, simulate_chain, summary)


def _build_loop(scenario: Scenario) -> Any:
    """The closed loop, its loop-designed shapers included (``flexsim.drivers.loop_map``)."""
    from flexsim.drivers.closed_loop_chain import build_chain_closed_loop
    from flexsim.drivers.loop_map import finish_loop

    return finish_loop(build_chain_closed_loop(scenario))


def _closed_loop() -> RunKind:
    from flexsim.drivers.closed_loop_chain import simulate_chain_closed_loop

    return RunKind("closed-loop", _build_loop, simulate_chain_closed_loop, summary)


def _prescribed() -> RunKind:
    from flexsim.drivers.prescribed import build_prescribed, simulate_prescribed

    return RunKind("prescribed", build_prescribed, simulate_prescribed, summary)


def _exact() -> RunKind:
    from flexsim.build import build
    from flexsim.drivers.exact_run import simulate_exact

    return RunKind("exact", build, simulate_exact, summary)


_KINDS: dict[str, Callable[[], RunKind]] = {
    "single-link": _single_link, "chain": _chain, "closed-loop": _closed_loop,
    "prescribed": _prescribed, "exact": _exact,
}


def kind_by_name(name: str) -> RunKind:
    """The ``RunKind`` called ``name`` (a value of ``kind_name``)."""
    return _KINDS[name]()


def run_kind(scenario: Scenario | ScenarioSpec) -> RunKind:
    """The ``RunKind`` of a scenario (or of its validated spec)."""
    spec = scenario.spec if isinstance(scenario, Scenario) else scenario
    return _KINDS[kind_name(spec)]()


@dataclass(frozen=True)
class Built:
    """A built run: its kind and the kind's system (``system.warnings``: build warnings)."""

    kind: RunKind
    system: Any
    #: the files the run reads (scenario file, tables): no output may replace them
    inputs: tuple[Path, ...] = ()
    scenario: Scenario | None = None   # set by ``build_system``: the run estimates its errors
    holding_torque: tuple[float, ...] | None = None   # initial.equilibrium: static

    @property
    def warnings(self) -> tuple[str, ...]:
        return tuple(self.system.warnings)

    def compile_note(self) -> str | None:
        """A line for the user when this run's compiled chain kernels are not in numba's disk
        cache yet (the first run on a machine compiles them; later runs load them), else
        None.  Only the chain engines' kernels take long enough to be worth saying."""
        from flexsim.build import engine_of

        base = getattr(self.system, "system", self.system)   # a closed loop's, a prescribed run's
        engine = engine_of(base)
        if engine.compiles is None or not engine.compiles(base,
                                                          self.kind.name == "closed-loop"):
            return self._variant_note()
        return f"compiling {engine.kernels} kernels (first run on this machine)"

    def _variant_note(self) -> str | None:
        """The note for a run on the paper's model whose estimates may run the nonlinear
        chain (the ``model`` variant, ``measures_model``) before its kernels are cached."""
        if not (estimates_apply(self) and paper_model(self.scenario.spec)):
            return None
        from flexsim.model.chain_nl import first_use_compiles

        if not first_use_compiles(stepped=False, planar=_planar_link(self.scenario.spec)):
            return None
        return ("where the fitted prediction warns, the paper model's deviation is measured on "
                "the nonlinear chain, whose kernels this first run on the machine compiles "
                "meanwhile")


def build_system(scenario: Scenario) -> Built:
    """Assemble a scenario's run; raises ``ScenarioError`` for inputs that cannot run."""
    from flexsim.results.outputs import scenario_inputs

    kind = run_kind(scenario)
    _warm_callers(scenario)
    system, holding = _build(kind, scenario)
    return Built(kind, system, tuple(scenario_inputs(scenario, scenario.path)), scenario,
                 holding)


def _build(kind: RunKind, scenario: Scenario) -> tuple[Any, tuple[float, ...] | None]:
    """(system, holding torques or None): the kind's build and, with
    ``initial.equilibrium: static``, the static start (``flexsim.model.statics``; open-loop
    runs only)."""
    from flexsim.errors import ScenarioError
    from flexsim.model.statics import static_start

    system = kind.build(scenario)
    if scenario.spec.initial.equilibrium != "static":
        return system, None
    key = "initial.equilibrium"
    if (kind.name not in ("single-link", "chain", "exact") or not hasattr(system, "x0")
            or prescribes_motion(scenario.spec)):
        raise ScenarioError(key, f"static is available for open-loop runs with torque inputs "
                                 f"(this is a {kind.name} run)")
    ini = scenario.spec.initial
    if ini.modal is not None or ini.tip_deflection is not None:
        raise ScenarioError(key, "static computes the initial shape: give it without "
                                 "initial.modal / initial.tip_deflection")
    system, T = static_start(system)
    return system, tuple(float(v) for v in T)


@dataclass(frozen=True)
class RunResult:
    """A finished (or diverged) run: the log with the monitors' report attached, the summary
    (the kind's headline numbers and the monitors' values) and, when it diverged, why."""

    log: Log
    summary: dict[str, float]
    monitor_warnings: tuple[str, ...]
    diverged: str | None
    #: the files the run read (``Built.inputs``); ``flexsim.write_run`` never writes over them
    inputs: tuple[Path, ...] = ()


def run_system(built: Built) -> RunResult:
    """Run a built system and apply the validity monitors (``flexsim.results.monitors``).

    Numpy's floating-point warnings are silenced: a run that overflows is caught by the
    divergence checks and reported once, in ``diverged``.
    """
    from flexsim.drivers.trajectory import DivergenceError
    from flexsim.results.monitors import monitor_run

    warming = _warm_model_variant(built)
    with np.errstate(all="ignore"):
        try:
            log = built.kind.simulate(built.system)
        except DivergenceError as exc:
            _stop_warm_up(warming)
            partial, rep = monitor_run(exc.log, built.system)
            partial = labelled(partial, built.system, diverged=True)[0]
            return RunResult(partial, {}, tuple(rep.warnings) if rep else (), str(exc),
                             built.inputs)
        log, rep = monitor_run(log, built.system)
        if rep is not None and rep.diverged:
            _stop_warm_up(warming)
            return RunResult(labelled(log, built.system, diverged=True)[0], {},
                             tuple(rep.warnings),
                             f"{rep.diverged_check} at t = {rep.diverged_at:.4g} s",
                             built.inputs)
        summary = built.kind.summary(log) | (rep.values() if rep is not None else {})
    log, notes = labelled(log, built.system)
    if built.holding_torque is not None:
        names = built.system.plant.coordinates
        summary |= {f"holding_torque_{c}_Nm": t for c, t in zip(names, built.holding_torque)}
        log = Log(log.data, log.units, {**log.attrs,
                                        "holding_torque": np.array(built.holding_torque)})
    warnings = (tuple(rep.warnings) if rep else ()) + notes
    if estimates_apply(built):
        if warming is not None and measures_model(built.scenario.spec, log):
            from numba.core import event  # its kernels in the disk cache before the variant
            # (numba is loaded: the child's kernels are cold)
            _prebuild_model_variant(built.scenario, warming)   # the parent's half
            with event.trigger_event(COMPILE_WAIT):   # (the CLI's compile note counts it)
                warming.wait()
        _stop_warm_up(warming)
        est, more = own_errors(built.scenario, log)
        summary |= est
        log.attrs.update(est)
        if "error_estimate_model_scaled" in est:   # measured: the fitted prediction is moot
            warnings = tuple(w for w in warnings if not w.startswith(FITTED_WARNING))
            for key in ("warnings", "monitor_warnings"):
                log.attrs[key] = "\n".join(w for w in str(log.attrs.get(key, "") or "")
                                           .splitlines() if not w.startswith(FITTED_WARNING))
        if more:
            log.attrs["warnings"] = "\n".join(x for x in (str(log.attrs.get("warnings", "")
                                                              or ""), *more) if x)
            warnings += tuple(more)
    return RunResult(log, summary, warnings, None, built.inputs)


def scenario_of(system: Any) -> Scenario | None:
    """The scenario a built system runs (``system.scenario``, or its inner system's)."""
    for _ in range(3):
        sc = getattr(system, "scenario", None)
        if isinstance(sc, Scenario):
            return sc
        system = getattr(system, "system", None)
        if system is None:
            return None
    return None


def labelled(log: Log, system: Any, diverged: bool = False) -> tuple[Log, tuple[str, ...]]:
    """The log with what its numbers are measured against (``flexsim.results.labels``:
    ``tip_deflection_frame``, ``modal_coordinates``) and the warning of a run that ends
    before its maneuver time T (the summary then reports the end of the run, not T)."""
    from flexsim.results.labels import label_attrs

    sc = scenario_of(system)
    attrs = dict(log.attrs)
    if sc is not None:
        shapes = [link_shapes(sc.spec, j)[0] for j in range(len(sc.spec.links))]
        attrs.update(label_attrs(sc.spec, shapes, log))
    notes: tuple[str, ...] = ()
    T, t = log.attrs.get("maneuver_time"), log.data.get("time")
    if T is not None:     # a prescribed law's end time is an array of one (or B) entries
        T = float(np.max(T))
    if (not diverged and T is not None and t is not None and len(t)
            and T > float(t[-1]) + 1e-12):
        notes = (f"the run ends at t = {float(t[-1]):.6g} s, before the maneuver time "
                 f"T = {T:.6g} s: the summary's values are at the end of the run, "
                 "not at T",)
        attrs["warnings"] = "\n".join(w for w in (str(attrs.get("warnings") or ""), notes[0])
                                      if w)
    return Log(log.data, log.units, attrs), notes


#: the monitors' fitted small-motion prediction (40 (w/L)²), superseded where the run measures
#: the paper model's deviation by its ``model`` variant
FITTED_WARNING = "small motion:"


#: the kinds of run that estimate their truncation and time-step errors by variants (the exact
#: engine reports its own discretisation error; a closed loop on the exact plant is judged by
#: ``flexsim verify``'s 8-segment loop, the modal closed loops estimate theirs)
ESTIMATED_KINDS = ("single-link", "chain", "prescribed", "closed-loop")


def estimated_kind(scenario: Scenario) -> bool:
    """Whether a scenario's run estimates its own errors by variants (``estimates_apply``,
    before building it): a modal run of an ``ESTIMATED_KINDS`` kind, not the exact plant
    (``estimated_spec``), of a scenario with its text (a sweep's batched cases have none)."""
    return estimated_spec(scenario.spec) and bool(scenario.text)


def estimated_spec(spec: ScenarioSpec) -> bool:
    """``estimated_kind`` of a validated spec: a modal run of an ``ESTIMATED_KINDS`` kind with
    ``simulation.estimates``, not the exact plant."""
    return (run_kind(spec).name in ESTIMATED_KINDS and spec.simulation.estimates
            and not exact_engine(spec))


#: the numba event kind of the wait for ``_warm_model_variant``'s child: part of what a first
#: run spends compiling (``flexsim run``'s note adds it to the compiles of its own process)
COMPILE_WAIT = "flexsim:compile-wait"


def _warm_model_variant(built: Built) -> Any:
    """On a cold numba cache, where a paper-model run's estimates will run the nonlinear chain
    (``Built._variant_note``), a child process that compiles that chain's integration into
    the disk cache (``_compile_model_variant``) while this process compiles and runs its own
    engine, then the variant's build (``_prebuild_model_variant``): on 2 cores the first run
    waits for the longest of the compiles, not their sum (measured: docs/benchmarks.md).  A
    plain ``python -c`` child fed the pickled scenario (multiprocessing's spawn would re-run
    an unguarded user script), silent; its failure costs nothing (the kernels then compile
    in this process as before).  The Popen, or None where there is nothing to warm."""
    if not estimates_apply(built) or built._variant_note() is None:
        return None
    return _child("_compile_model_variant", built.scenario)


def _child(function: str, scenario: Scenario) -> Any:
    """A ``python -c`` child that runs ``flexsim.system.<function>`` on the pickled
    ``scenario`` (fed on its stdin: multiprocessing's spawn would re-run an unguarded user
    script), silent; the Popen, or None where it could not start (a speed-up only)."""
    import pickle
    import subprocess
    import sys

    code = (f"import pickle, sys\nfrom flexsim.system import {function}\n"
            f"{function}(pickle.loads(sys.stdin.buffer.read()))\n")
    try:
        data = pickle.dumps(scenario)
        p = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        p.stdin.write(data)
        p.stdin.close()
    except Exception:  # noqa: BLE001 - a speed-up only
        return None
    return p


#: the children of ``_warm_callers`` still running (stopped when this process exits)
_CALLER_CHILDREN: list = []


def _nonlinear_callee(spec: ScenarioSpec) -> Any:
    """``chain_nl._case``, the per-case kernel an open loop on the general nonlinear chain
    calls by address (``flexsim.model.by_address``), or None for another kind of run.  Not
    the planar link's ``terms``: it compiles in 3-4 s, no longer than its callers, and a
    child did not shorten the seed link's first run (7.7, 8.9 s against 8.2, 8.3 s)."""
    if kind_name(spec) not in ("chain", "single-link") or paper_model(spec) \
            or _planar_link(spec):
        return None
    from flexsim.model import chain_nl

    return chain_nl._case


def _planar_link(spec: ScenarioSpec) -> bool:
    """Whether the scenario's nonlinear chain runs on the planar link's own kernel
    (``flexsim.model.single_link_nl.applies``)."""
    from flexsim.model import chain_nl, single_link_nl

    return single_link_nl.applies(len(spec.links), spec.base_rotation,
                                  spec.links[0].modes_out if spec.links else 1,
                                  chain_nl.POINTS_PER_PANEL)


def _warm_callers(scenario: Scenario) -> Any:
    """On a cold numba cache, an open loop on the general nonlinear chain: a child process
    that compiles the kernels that call its per-case kernel (``_nonlinear_callee``) into the
    disk cache (``_compile_callers``) while this process compiles that kernel itself, the
    longest single compile (``chain_nl._case``, 6-9 s).  The callers take its address as an
    argument (``flexsim.model.by_address``), so they compile without it: on 2 cores the first
    run waits for the longest compile, not the sum (the Fig. 2 arm on the defaults, cold:
    14.0, 12.6 s wall against 18.5, 16.0 s without the child, side by side).  Where this
    process reaches a caller first, it compiles it too (numba writes each cache entry whole,
    so either copy serves).  A ``_child``, only from the main thread of the main process and
    where a core is idle (``_idle_core``: on a busy machine, a test suite's workers, it
    would only compete); its failure costs nothing.  The Popen, or None."""
    import multiprocessing
    import threading

    try:
        callee = _nonlinear_callee(scenario.spec)
        if callee is None or multiprocessing.parent_process() is not None \
                or threading.current_thread() is not threading.main_thread():
            return None
        if not _idle_core():
            return None     # the child would only compete with this process
        from flexsim.model.kernel_policy import not_cached

        if not not_cached(callee):
            return None
    except Exception:  # noqa: BLE001 - a speed-up only
        return None
    child = _child("_compile_callers", scenario)
    if child is not None:
        if not _CALLER_CHILDREN:
            import atexit

            atexit.register(lambda: [_stop_warm_up(c) for c in _CALLER_CHILDREN])
        _CALLER_CHILDREN.append(child)
    return child


def _idle_core() -> bool:
    """Whether a core is idle for a helper process: the load average below the cores less a
    half, and no other thread runnable now beyond the cores less one (``/proc/loadavg``'s
    running count, where there is one: the load average lags a minute behind, and a test
    suite's workers start their cold compiles together)."""
    import os

    cores = os.cpu_count() or 1
    if os.getloadavg()[0] > cores - 0.5:
        return False
    try:
        running = int(Path("/proc/loadavg").read_text().split()[3].split("/")[0])
    except (OSError, ValueError, IndexError):
        return True
    return running < cores      # (this process is one of them)


def _compile_callers(scenario: Scenario) -> None:
    """(In the child of ``_warm_callers``.)  The scenario built without its start check, then
    its terms and its integration called with the callee's address and token replaced by
    zeros: each caller compiles for the run's own signatures (into the disk cache), and its
    first call of the callee refuses the token (``call_at``'s TypeError, before any call), so
    nothing runs and the callee never compiles here; then the torque records' kernel."""
    from flexsim.build_chain import START_CHECK
    from flexsim.model import chain_nl, chain_numba

    chain_nl._address = lambda *args: (0, 0)
    token = START_CHECK.set(False)
    try:
        system, _ = _build(run_kind(scenario), scenario)
    finally:
        START_CHECK.reset(token)
    m = system.nl
    x0 = np.atleast_2d(system.x0)
    for call in (lambda: chain_nl.evaluate(m, x0[:, :m.n], x0[:, m.n:2 * m.n]),
                 lambda: chain_nl.integrate(m, system.torque, x0, system.dt, 2, 1,
                                            records=True)):
        try:
            with np.errstate(all="ignore"):
                call()
        except TypeError:
            pass
    profiles = getattr(system.torque, "profiles", (system.torque,))
    rec = chain_numba.pack_inputs(tuple(profiles))
    if rec is not None:
        chain_numba.finish_records(np.zeros(1), np.zeros((1, 1, x0.shape[1])),
                                   np.zeros(1, np.int64), 0, 1, float(system.dt), rec,
                                   len(profiles))


def _stop_warm_up(child: Any) -> None:
    """End a warm-up child whose kernels the run will not use after all (a run that
    diverged, or whose fitted prediction holds, so no model variant runs: ``measures_model``,
    known only after the run).  numba writes each cache file whole (a temporary file, then a
    rename), so a child stopped mid-compile leaves no broken entry."""
    if child is None or child.poll() is not None:
        return
    child.terminate()
    try:
        child.wait(timeout=10)
    except Exception:  # noqa: BLE001 - the child is stopped or gone either way
        child.kill()


def _compile_model_variant(scenario: Scenario) -> None:
    """(In the child of ``_warm_model_variant``.)  The model variant of ``scenario`` as
    ``own_errors`` runs it, for four steps (a loop: two samples), built without its start
    check; an open loop only integrated (the rigid arm's start and the log would evaluate
    the terms), a closed loop simulated, without the monitors: the integration's kernels,
    with the signatures of the real variant, land in numba's disk cache.  The kernels of the
    check and the monitors (the terms at given states) are the parent's share
    (``_prebuild_model_variant``), compiled there at the same time; of a closed loop the
    child takes the plant's kernels, the parent the control model's.  (The same split for a
    run on the defaults themselves, a child compiling its integration while the parent
    builds, was tried: the child alone takes as long as the whole sequential compile; on the
    Fig. 2 arm on the defaults, cold, 13.7-14.2 s wall with it against 13.4-14.4 s without.)"""
    from flexsim.build_chain import START_CHECK
    from flexsim.results import estimates as E
    from flexsim.scenario import with_overrides

    spec = scenario.spec
    h = spec.controller.sample_time if spec.controller is not None else 0.0
    T = max(4 * spec.simulation.dt, 2 * (h or 0.0))
    variant = with_overrides(scenario, [*E.PHYSICS_MODEL, f"simulation.duration={T!r}"],
                             keep_text=False)
    token = START_CHECK.set(False)
    try:
        kind = run_kind(variant)
        system, _ = _build(kind, variant)
    finally:
        START_CHECK.reset(token)
    from flexsim.drivers.closed_loop_chain import ChainClosedLoop, warm_kernels

    with np.errstate(all="ignore"):
        if kind.name == "chain":    # open loop: the integration (the rigid arm's: the same)
            from flexsim.drivers.simulate_chain import run_plant_batch

            run_plant_batch(system.plant, system.torque, system.x0, system.dt,
                            system.n_steps, system.record_every)
        elif isinstance(system, ChainClosedLoop):   # a loop: the plant's kernels (the control
            warm_kernels(system, "plant")           # model's are the parent's)
        else:
            kind.simulate(system)


def _prebuild_model_variant(scenario: Scenario, child: Any = None) -> None:
    """(In the parent, while ``_warm_model_variant``'s child compiles the integration.)  The
    model variant's build, start check included: its kernels (the nonlinear chain's terms at
    given states, which the monitors use as well) compile here; of a closed loop, the build
    without the check and its control model's terms (``warm_kernels``).  The planar link's
    ``terms`` (the general chain's ``_case``) is a kernel of both halves: the build waits
    until the child has it in the disk cache (or has ended), then loads it, so no core
    compiles it twice (on a loaded machine a second compile costs wall time).  A speed-up
    only: a failure is left to the real variant to report."""
    from flexsim.build_chain import START_CHECK
    from flexsim.drivers.closed_loop_chain import ChainClosedLoop, warm_kernels
    from flexsim.results import estimates as E
    from flexsim.scenario import with_overrides

    try:
        variant = with_overrides(scenario, list(E.PHYSICS_MODEL), keep_text=False)
        kind = run_kind(variant)
        if kind.name == "chain":
            _await_case_kernel(variant, child)
            _build(kind, variant)
        elif kind.name == "closed-loop":   # a loop: its control model's kernels (the plant's
            token = START_CHECK.set(False)  # terms, the check's, are the child's)
            try:
                system, _ = _build(kind, variant)
            finally:
                START_CHECK.reset(token)
            if isinstance(system, ChainClosedLoop):
                with np.errstate(all="ignore"):
                    warm_kernels(system, "control")
    except Exception:  # noqa: BLE001 - a speed-up only
        pass


def _await_case_kernel(scenario: Scenario, child: Any, timeout_s: float = 300.0) -> None:
    """Wait until ``child`` (a Popen, or None: no wait) has the per-case kernel of
    ``scenario``'s nonlinear chain in numba's disk cache (``single_link_nl.terms`` for the
    planar link, ``chain_nl._case`` otherwise: a kernel of both halves, which the child's
    integration compiles first), or has ended, or ``timeout_s`` has passed
    (``_prebuild_model_variant``)."""
    import time

    from flexsim.model import chain_nl, single_link_nl
    from flexsim.model.kernel_policy import not_cached

    if child is None:
        return
    kernel = single_link_nl.terms if _planar_link(scenario.spec) else chain_nl._case
    t_end = time.monotonic() + timeout_s
    while not_cached(kernel) and child.poll() is None and time.monotonic() < t_end:
        time.sleep(0.05)


def estimates_apply(built: Built) -> bool:
    """Whether ``run_system`` estimates the run's own errors (``own_errors``): a scenario
    built by ``build_system`` (the sweep's batched cases are not), a modal kind of run
    (``ESTIMATED_KINDS``) and ``simulation.estimates`` true."""
    return built.scenario is not None and estimated_kind(built.scenario)


def own_errors(scenario: Scenario, log: Log) -> tuple[dict[str, float], list[str]]:
    """The run's truncation and time-step estimates (``flexsim.results.estimates``): the
    scenario with one mode fewer per link (a closed loop: one more), and at twice the step
    (half of it near RK4's limit), each run as ``run_system`` runs it (without estimates of
    its own); their summary entries and warnings."""
    from flexsim.results import estimates as E

    spec = scenario.spec
    lengths = np.array([L.length for L in spec.links])
    out: dict[str, float] = {}
    warnings: list[str] = []
    more = run_kind(scenario).name == "closed-loop"   # a loop: one mode more (spillover)
    variants, halved = estimate_variants(spec, log, more)
    for name, ov, div, st in variants:
        if ov is None:
            out |= dict.fromkeys(E.estimate_names(name), 0.0)
            continue
        variant, why, refused = _variant(scenario, ov)
        if refused and name == "dt":   # the other step: 2·dt beyond RK4's limit or no divisor
            halved = not halved        # of a loop's sample time: dt/2; dt/2 refused: 2·dt
            ov, div, st = E.half_dt_variant(spec) if halved else E.doubled_dt_variant(spec)
            variant, why, refused = _variant(scenario, ov)
        vals = E.estimate(name, log, variant, lengths, div, st)
        out |= vals
        w = E.warning(name, vals, why, halved and name == "dt", more, refused)
        if w:
            warnings.append(w)
    return out, warnings


def estimate_variants(spec: ScenarioSpec, log: Log, loop: bool
                      ) -> tuple[list[tuple[str, list[str] | None, float, int]], bool]:
    """The variants that estimate a run's own errors (``own_errors``; a sweep's batched
    ``flexsim.sweep.estimates``): (name, overrides or None where there is nothing to vary,
    divisor of the difference, stride of the run's records) for the modes (a closed loop,
    ``loop``: one mode more), the time step (2·dt, or dt/2 near RK4's limit) and, where
    ``measures_model``, the paper's model; and whether the step variant is at dt/2."""
    from flexsim.results import estimates as E

    fewer, m_stride = E.mode_variant(spec, loop)
    dt_ov, dt_div, stride, halved = E.step_variant(spec, log)
    variants = [("modes", fewer, 1.0, m_stride), ("dt", dt_ov, dt_div, stride)]
    if measures_model(spec, log):
        variants.append(("model", list(E.PHYSICS_MODEL), 1.0, 1))
    return variants, halved


def measures_model(spec: ScenarioSpec, log: Log) -> bool:
    """Whether a run measures the paper model's deviation by its ``model`` variant: a run on
    the paper's model that is a chain (several links, base rotation, out of plane, gravity in
    the plane: where the fitted prediction is blind, e.g. 0.02 % on the Fig. 2 arm that is off
    by 370 %), or a single link whose fitted prediction warns (the variant confirms it, as on
    the seed maneuver, or clears it, as on the stiffened spin-up).  A single planar link the
    fit finds well inside small motions runs no variant: the fit holds there (measured 2.1 %
    against verify's 3.5 % on θ_f = 1 rad, T = 2 s)."""
    from flexsim.results.monitors import GEOMETRIC_DEVIATION_LIMIT

    if not paper_model(spec):
        return False
    fit = float(log.attrs.get("monitor_predicted_modal_deviation", float("inf")))
    return beyond_single_link(spec) or not fit <= GEOMETRIC_DEVIATION_LIMIT


def _variant(scenario: Scenario, overrides: list[str]) -> tuple[Log | None, str | None, bool]:
    """One estimate variant of ``scenario``, run as ``run_system`` runs it without estimates
    of its own: (its log or None, why not, whether it was refused as input rather than
    diverged).  A refused variant (2·dt beyond RK4's limit, a step cap) never fails the run."""
    from flexsim.scenario import with_overrides

    try:
        res = run_system(Built(*_built_parts(with_overrides(scenario, overrides, keep_text=False))))
    except ScenarioError as exc:
        return None, str(exc), True
    return (res.log if res.diverged is None else None), res.diverged, False


def _built_parts(scenario: Scenario) -> tuple[RunKind, Any, tuple, None, tuple[float, ...] | None]:
    """The ``Built`` fields (kind, system, inputs, scenario, holding torques) of a scenario
    without the scenario (so its run estimates nothing); a static start is started alike
    (``_build``)."""
    kind = run_kind(scenario)
    system, holding = _build(kind, scenario)
    if getattr(system, "rigid_arm", False):     # a variant's log needs no rigid arm
        system = replace(system, rigid_arm=False)
    return kind, system, (), None, holding
