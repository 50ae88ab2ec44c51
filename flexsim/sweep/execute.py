"""Running a sweep (``run_sweep``): the output folder's policy (lock, ``--resume``,
``--overwrite``, clean-up of a failed start), planning, the batches in this process, in a local
process pool (spawned workers with a parent-death watchdog, started while the cases are
planned) or on Dask, the periodic and final summary writes, Ctrl-C (``SweepInterrupted``),
``--verify`` and the plots (``flexsim.sweep.plots``).

Batches reach the pool and Dask as ``flexsim.sweep.kernel.run_batch_task`` (a module-level
function: it pickles by reference), with their estimates' variants as ``_batch_task`` (the
same, then ``estimate_rows`` in the same process); this module's name for
``run_batch_task`` is the one a test replaces.
"""

from __future__ import annotations

import copy
import gc
import json
import math
import os
import re
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.results.metrics import is_metric
from flexsim.results.outputs import (
    check_output,
    check_outputs,
    check_target,
    folder_lock,
    read_manifest,
    write_manifest,
)
from flexsim.scenario import apply_override, validate
from flexsim.scenario.bounds import check_tolerance
from flexsim.sweep.estimates import (
    ESTIMATE_BATCH,
    estimate_keys,
    estimate_rows,
    estimate_warnings,
)
from flexsim.sweep.kernel import BatchResult, run_batch_task
from flexsim.sweep.plan import (
    DEFAULT_BATCH,
    HISTORY_BATCH,
    Batch,
    lane_aligned,
    plan_batches,
)
from flexsim.sweep.plots import plot_sweep
from flexsim.sweep.spec import SweepDef, attr_text, one_line
from flexsim.sweep.store import SummaryStore

# ------------------------------------------------------------------------------ runners ---

def _worker_init(parent: int) -> None:
    """Start-up of a pool worker: it exits when the sweep that started it is gone, also after
    ``kill -9`` of the sweep (Linux: ``PR_SET_PDEATHSIG``; everywhere: a watchdog thread that
    polls the parent pid), and leaves Ctrl-C to the sweep (which stops the pool).  It then
    loads the compiled kernel (numba's import and start, ~0.5 s: paid while the sweep plans
    its cases when the pool starts first, ``_start_pool``) and, at its exit, skips the
    collector's passes over numba's objects (``gc.freeze``: the sweep waits for its workers to
    end)."""
    import atexit
    import threading

    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)
        except (OSError, AttributeError):    # pragma: no cover - no prctl
            pass
    if os.getppid() != parent:               # the sweep died before this worker started
        os._exit(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="flexsim-parent-watch", daemon=True).start()
    atexit.register(gc.freeze)
    try:
        from flexsim.model.single_link_numba import warm_up

        warm_up()
    except Exception:  # noqa: BLE001 - a batch that needs the kernel reports it
        pass


def _worker_started() -> None:
    """A task that does nothing: submitting one starts a pool worker."""


#: thread counts of the numerical libraries, 1 in pool workers (the pool runs one per core)
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _start_pool(workers: int) -> Any:
    """A process pool of ``workers`` started now (each worker: ``_worker_init``), the
    numerical libraries' thread counts set to 1 in their environment."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in saved:
        os.environ[k] = "1"
    _quiet_resource_tracker()
    try:
        with _children_ignore_sigint():
            ex = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                     initializer=_worker_init, initargs=(os.getpid(),))
            _quiet_feeder(ex)
            try:
                for _ in range(workers):     # each submit spawns a worker while none is idle
                    ex.submit(_worker_started)
            except BaseException:
                _stop_pool(ex, [])
                raise
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return ex


@contextmanager
def _children_ignore_sigint() -> Iterator[None]:
    """Processes spawned inside ignore Ctrl-C from their first instruction: SIGINT's
    disposition is ``SIG_IGN`` while they are spawned (an ignored signal stays ignored through
    ``exec``, and Python keeps it so), where before a Ctrl-C during their start-up printed a
    traceback per worker.  This process blocks SIGINT meanwhile (on Linux a blocked signal is
    kept pending even while ignored) and gets a Ctrl-C of that moment when the handler and
    the mask are restored.  Main thread only; elsewhere a no-op."""
    import threading

    if (threading.current_thread() is not threading.main_thread()
            or not hasattr(signal, "pthread_sigmask")):
        yield
        return
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, handler if handler is not None
                      else signal.default_int_handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


#: the resource tracker's shutdown warning after ``kill -9`` of a sweep (it then unlinks the
#: pool's semaphores, as it should; the warning only alarms)
_TRACKER_FILTER = "ignore:resource_tracker:UserWarning"


def _quiet_feeder(ex: Any) -> None:
    """The pool's call-queue feeder thread writes to a pipe that ``_stop_pool`` closes: an
    ``OSError`` there (a pool being stopped) is not reported; anything else is, as before."""
    q = getattr(ex, "_call_queue", None)
    report = getattr(q, "_on_queue_feeder_error", None)
    if report is None:                       # pragma: no cover - another Python
        return

    def quiet(e: BaseException, obj: Any) -> None:
        if not isinstance(e, OSError):
            report(e, obj)

    q._on_queue_feeder_error = quiet


def _quiet_resource_tracker() -> None:
    """Let multiprocessing's resource tracker (started with the pool, with this process's
    ``-W`` options) clean up after a killed sweep without printing "leaked semaphore"."""
    if _TRACKER_FILTER not in sys.warnoptions:
        sys.warnoptions.append(_TRACKER_FILTER)


def _stop_pool(ex: Any, futs: list) -> None:
    """Stop a pool at once (error, Ctrl-C, closed early): cancel, terminate, join, then shut
    the executor down.  The workers go first (SIGTERM: they end without a word), so that none
    is left reading its start-up data from a pipe just closed (each such worker printed a
    traceback).  The futures are not cancelled here: the executor's manager thread marks
    them broken once it sees the workers gone (cancelling them first made it raise
    ``InvalidStateError`` in that thread, a traceback on the terminal)."""
    del futs                                 # (kept in the signature for the callers)
    procs = list((getattr(ex, "_processes", None) or {}).values())
    for p in procs:
        try:
            p.terminate()
        except (OSError, AttributeError, ValueError):
            pass
    for p in procs:
        try:
            p.join(5)
        except (OSError, AttributeError, ValueError, AssertionError):
            pass
    ex.shutdown(wait=False)


@contextmanager
def _numba_threads(workers: int) -> Iterator[None]:
    """In-process batches use at most ``workers`` of numba's threads (``--workers 1``: one
    core), restored after."""
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(workers, numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _batch_task(batch: Batch, sweep: SweepDef | None = None, keep_logs: bool = True
                ) -> BatchResult:
    """One batch's task where it runs (this process, a pool worker or Dask): the batch
    (``run_batch_task``) and, with ``sweep`` (a sweep that estimates), its cases' estimate
    columns (``_estimates_of``) in ``extra["estimates"]``, so that the variants run on every
    worker rather than all in the parent after the batches (measured: a 1,000-case gain
    sweep with its estimates ran on one core); its logs go back only where ``keep_logs``
    (``--keep-histories``)."""
    res = run_batch_task(batch)
    if sweep is not None:
        res.extra["estimates"], res.extra["estimates_lost"] = _estimates_of(sweep, res)
        if not keep_logs:
            res.logs = None
    return res


def _estimates_of(sweep: SweepDef, res: BatchResult
                  ) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    """The ``error_estimate_*`` columns of a finished batch (its logs kept): its variants
    batched (``estimate_rows``), the cases they cannot take as ``flexsim run`` runs them
    (``_estimate_rows``); and per estimate the cases whose variant ran but did not run to
    its end (``estimate_warnings``' ``lost``)."""
    cols, serial, ran = estimate_rows(sweep, res)
    if serial.size:
        at = np.searchsorted(serial, np.asarray(res.case_ids))
        mine = np.isin(res.case_ids, serial)
        one, one_ran = _estimate_rows(sweep, serial)
        for k, col in one.items():
            cols[k] = np.where(mine, col[np.minimum(at, serial.size - 1)], cols[k])
        for name, r in one_ran.items():
            ran[name] = np.where(mine, r[np.minimum(at, serial.size - 1)], ran[name])
    lost = {name: int((r & np.isnan(cols[f"error_estimate_{name}_scaled"])).sum())
            for name, r in ran.items()}
    return cols, lost


def _task_for(sweep: SweepDef, keep_histories: bool) -> Callable[[Batch], BatchResult] | None:
    """What each batch runs: ``_batch_task`` with the sweep where it estimates (its variants
    beside the batch), else ``run_batch_task`` (None)."""
    if sweep.estimates is False:
        return None
    return partial(_batch_task, sweep=sweep, keep_logs=keep_histories)


def _results(batches: list[Batch], workers: int, pool: Any, dask: str | None,
             task: Callable[[Batch], BatchResult] | None) -> Iterator[BatchResult]:
    """The batches' results as they finish, on Dask (``dask``) or here and in a local pool."""
    if dask:
        return _batches_dask(batches, dask, workers, task)
    return _batches_local(batches, workers, pool, task)


def _batches_local(batches: list[Batch], workers: int, pool: Any = None,
                   task: Callable[[Batch], BatchResult] | None = None
                   ) -> Iterator[BatchResult]:
    """The batches' results as they finish: in this process (one worker or one batch) or in
    a pool of ``workers`` processes (``pool``: one started already, ``_start_pool``; this
    generator shuts it down); each batch by ``task`` (a picklable ``_batch_task``;
    default: ``run_batch_task``)."""
    task = task or run_batch_task
    if pool is None and (workers <= 1 or len(batches) <= 1):
        with _numba_threads(workers):
            for b in batches:
                yield task(b)
        return
    from concurrent.futures import as_completed

    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    if pool is None:
        for k in saved:
            os.environ[k] = "1"
    ex = pool
    futs: list = []
    finished = False
    try:
        if ex is None:
            ex = _start_pool(min(workers, len(batches)))   # no idle workers
        futs = [ex.submit(task, b) for b in batches]
        for fut in as_completed(futs):
            yield fut.result()
        finished = True
    finally:
        if pool is None:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        if ex is not None:
            if finished:
                ex.shutdown(wait=True)
            else:                            # error, Ctrl-C or closed early: stop the workers
                _stop_pool(ex, futs)


def _batches_dask(batches: list[Batch], address: str, workers: int,
                  task: Callable[[Batch], BatchResult] | None = None) -> Iterator[BatchResult]:
    """Connect to the scheduler (or start a LocalCluster) now, so that a bad address fails
    before any work; the returned iterator yields the results as they finish."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ScenarioError("--dask", "needs dask: pip install 'flexsim[dask]'") from None
    cluster = None
    try:
        if address == "local":
            cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1,
                                   processes=True, dashboard_address=None)
            client = Client(cluster)
        else:
            try:
                client = Client(address, timeout=15)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                raise ScenarioError("--dask", f"cannot connect to scheduler {address!r}: "
                                              f"{one_line(exc)}") from None
    except BaseException:
        if cluster is not None:
            cluster.close()
        raise
    return _dask_results(client, cluster, batches, task or run_batch_task)


def _dask_results(client: Any, cluster: Any, batches: list[Batch],
                  task: Callable[[Batch], BatchResult]) -> Iterator[BatchResult]:
    from dask.distributed import as_completed

    try:
        try:
            futs = [client.submit(task, b, pure=False) for b in batches]
            for _, res in as_completed(futs, with_results=True):
                yield res
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


@dataclass
class SweepReport:
    """What a sweep did: counts and timing [s]."""

    n_cases: int
    n_run: int
    n_batches: int
    seconds_plan: float
    seconds_run: float
    case_steps: int
    integration_seconds: float        # summed over batches (worker time)
    diverged: int
    small_motion_violated: int
    warnings: list[str]
    plots: list[Path]
    out_dir: Path


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during ``run_sweep``: ``n_rows`` of ``n_cases`` cases of this sweep are in
    ``summary`` (0: none finished, nothing of this sweep was written)."""

    def __init__(self, summary: Path, n_rows: int, n_cases: int) -> None:
        super().__init__(f"{n_rows} of {n_cases} cases in {summary}")
        self.summary, self.n_rows, self.n_cases = summary, n_rows, n_cases


def run_sweep(sweep: SweepDef, out_dir: str | Path, workers: int | None = None,
              dask: str | None = None, resume: bool = False, keep_histories: bool = False,
              batch_size: int | None = None, plots: bool = True,
              progress: Callable[[int, int], None] | None = None,
              on_start: Callable[[int, int], None] | None = None,
              overwrite: bool = False, verify: float | None = None,
              estimates: bool | None = True) -> SweepReport:
    """Plan, run (locally, in processes or on Dask) and write a sweep; see ``flexsim.sweep``.

    ``progress(n_new, case_steps)`` is called after each batch; ``on_start(n_total, n_done)``
    once before the first batch runs.  The folder is locked while the sweep runs; one that
    holds a summary.h5 is refused unless ``resume`` (continue it) or ``overwrite`` (replace
    it, once the first new case finished); a folder this call created is removed again if it
    fails before writing anything.  Ctrl-C raises ``SweepInterrupted`` (a KeyboardInterrupt)
    saying how many cases summary.h5 holds.  Guarantees: ``flexsim.results.outputs``.
    ``verify``: a tolerance; every case is also run on the exact engine and compared
    (``flexsim.analysis.verify``), adding the columns ``verify_*`` (one case at a time, in this
    process).  ``estimates``: each case's own error estimates (modes, time step, the paper's
    model: ``flexsim.results.estimates``), the columns ``error_estimate_*``, every case that
    estimates them (``flexsim.system.estimated_kind``) as ``flexsim run`` gives them, each
    variant run for the batch's cases as batches (``flexsim.sweep.estimates``): True (the
    default) every case, closed loops included, None the open-loop cases, False none; the
    report's warnings count the cases whose estimate exceeds ``flexsim run``'s threshold or
    whose variant did not run to its end.  Measured: 1.7x a 200-case seed sweep on the
    defaults, 7x a 1,000-case one on the paper's model (whose model variant is a run on the
    defaults), 3.7x a 200-case Fig. 11 gain sweep (docs/errors.md).  Exact-engine cases carry
    their own ``exact_error_estimate_*`` always.
    """
    out = Path(out_dir)
    workers = check_workers(workers)
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(batch_size, int)
                                   or batch_size < 1):
        raise ScenarioError("--batch-size", f"must be an integer >= 1, got {batch_size!r}")
    if verify is not None:
        verify = check_tolerance(verify, "--verify-tolerance")
    if resume and overwrite:
        raise ScenarioError("--overwrite", "give either --resume or --overwrite, not both")
    if verify != sweep.verify or estimates is not sweep.estimates:   # part of the identity
        sweep = replace(sweep, verify=verify,
                        estimates=None if estimates is None else bool(estimates))
    _check_sweep_folder(sweep, out, keep_histories, plots)
    created = _make_folder(out)
    ok = False
    try:
        with folder_lock(out):
            try:
                rep = _run_locked(sweep, out, workers, dask, resume, keep_histories, batch_size,
                                  plots, progress, on_start, overwrite, verify)
            except KeyboardInterrupt as exc:
                if isinstance(exc, SweepInterrupted):
                    raise
                raise SweepInterrupted(out / "summary.h5", _rows_on_disk(out, sweep),
                                       len(sweep.cases)) from None
        ok = True
        return rep
    finally:
        if not ok and created is not None:
            _remove_empty(out, created)


MANIFEST = ".flexsim-sweep.json"   # what the sweeps in this folder wrote (relative names)


def check_workers(workers: int | None) -> int:
    """``--workers``: a whole number from 1 to 4 × the machine's cores (default: the cores)."""
    cores = os.cpu_count() or 1
    if workers is None:
        return cores
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 4 * cores:
        raise ScenarioError("--workers", f"must be a whole number from 1 to {4 * cores} (4 × "
                                         f"the {cores} cores), got {workers!r}")
    return workers


def sweep_outputs(sweep: SweepDef, out: Path, keep_histories: bool, plots: bool,
                  todo: list[int] | None = None) -> list[Path]:
    """Every file a sweep may write in ``out``: the tables, the case logs of ``todo`` (all
    cases by default) with ``keep_histories``, and (``plots``) for each plotted metric both
    names it may take (``<metric>_vs_<key>.png``, ``heatmap_<metric>.png``)."""
    names = [out / "summary.h5", out / "summary.csv"]
    if plots and sweep.keys:
        for m in sweep.metrics:
            names.append(out / f"{m}_vs_{sweep.keys[0]}.png".replace("/", "_"))
            names.append(out / f"heatmap_{m}.png".replace("/", "_"))
    if keep_histories:
        ids = range(len(sweep.cases)) if todo is None else todo
        names += [out / "histories" / f"case_{int(i):06d}.h5" for i in ids]
    return names


def _check_sweep_folder(sweep: SweepDef, out: Path, keep_histories: bool,
                        plots: bool = True) -> None:
    """Refuse a sweep folder before anything is made: not a folder, under /proc, /sys, /dev,
    unwritable, or tables, plots or case logs that cannot be written (a link, a folder, an
    input of the sweep: the scenario file or a table)."""
    if os.path.lexists(out) and not os.path.isdir(out):
        raise ScenarioError("--out", f"{out} exists and is not a folder")
    check_target(out / "summary.h5")
    inputs = [sweep.base_dir / f for f in sweep.input_files]
    if sweep.source is not None:
        inputs.append(sweep.source)
    check_output(out / "summary.h5", inputs, (".h5",))
    check_output(out / "summary.csv", inputs, (".csv",))
    hist = out / "histories"
    if keep_histories and os.path.lexists(hist) and (os.path.islink(hist)
                                                      or not os.path.isdir(hist)):
        raise ScenarioError("--out", f"{hist} exists and is not a folder")
    inside = [p for p in inputs if os.path.realpath(p).startswith(os.path.realpath(out) + os.sep)]
    if inside:                        # an input inside the folder: none of its names may hit it
        many = len(sweep.cases) > 10_000
        check_outputs(sweep_outputs(sweep, out, keep_histories and not many, plots), inputs)


def recorded_files(out: Path) -> set[str]:
    """The files (names relative to ``out``) that earlier sweeps in ``out`` wrote: its
    manifest, or for a folder of an older flexsim without one (a ``summary.h5`` with a sweep
    identity), the names that flexsim wrote then (tables, ``histories/case_*.h5``, its
    plots)."""
    files = read_manifest(out / MANIFEST)
    if files:
        return set(files)
    import h5py

    try:
        with h5py.File(out / "summary.h5", "r") as fh:
            if attr_text(fh.attrs.get("sweep_id")) is None:
                return set()
            keys = [str(k) for k in json.loads(attr_text(fh.attrs.get("varied")) or "[]")]
    except (OSError, ValueError, TypeError):
        return set()
    found = {"summary.h5", "summary.csv"}
    hist = out / "histories"
    if os.path.isdir(hist) and not os.path.islink(hist):
        found |= {f"histories/{p.name}" for p in hist.glob("case_*.h5")
                  if re.fullmatch(r"case_\d+\.h5", p.name)}
    for p in out.glob("heatmap_*.png"):
        if is_metric(p.name[len("heatmap_"):-len(".png")]):
            found.add(p.name)
    for k in keys:
        tail = f"_vs_{k}.png".replace("/", "_")
        for p in out.glob("*.png"):
            if p.name.endswith(tail) and is_metric(p.name[:-len(tail)]):
                found.add(p.name)
    return found


def _refuse_foreign(out: Path, targets: list[Path], recorded: set[str]) -> None:
    """No target may replace a file that no sweep in ``out`` recorded as its own."""
    for p in targets:
        rel = p.relative_to(out).as_posix()
        if os.path.lexists(p) and rel not in recorded:
            raise ScenarioError("--out", f"{p} exists and was not written by a sweep in {out} "
                                         "(no record in its manifest); move it away or choose "
                                         "another --out")


def _record(out: Path, recorded: set[str], paths: list[Path]) -> None:
    """Add ``paths`` to the folder's manifest (written atomically when it grows)."""
    new = {p.relative_to(out).as_posix() for p in paths} - recorded
    if new:
        recorded |= new
        write_manifest(out / MANIFEST, {k: None for k in sorted(recorded)})


def _make_folder(out: Path) -> Path | None:
    """Create ``out`` (and missing parents); the top-most folder created, or None."""
    top = None
    p = out
    while not os.path.lexists(p):
        top = p
        if p.parent == p:
            break
        p = p.parent
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError("--out", f"cannot create folder {out}: {exc.strerror}") from None
    return top


def _remove_empty(out: Path, top: Path) -> None:
    """Remove ``out`` and its parents up to ``top`` (the folders a failed call created) where
    they are empty."""
    p = out
    while True:
        try:
            os.rmdir(p)
        except OSError:
            return
        if p == top or p.parent == p:
            return
        p = p.parent


def _rows_on_disk(out: Path, sweep: SweepDef) -> int:
    """Rows of this sweep in ``out/summary.h5`` (0: none, another sweep, unreadable)."""
    import h5py

    try:
        with h5py.File(out / "summary.h5", "r") as fh:
            if attr_text(fh.attrs.get("sweep_id")) != sweep.sweep_id:
                return 0
            return int(fh["cases/case"].shape[0])
    except (OSError, KeyError, ValueError, TypeError, AttributeError):
        return 0


def _describe_summary(path: Path) -> str:
    import h5py

    try:
        with h5py.File(path, "r") as fh:
            n_done, n = int(fh.attrs["n_done"]), int(fh.attrs["n_cases"])
    except (OSError, KeyError, ValueError, TypeError):
        return "sweep (summary.h5, unreadable)"
    state = "finished" if n_done >= n else "partial"
    return f"{state} sweep ({n_done} of {n} cases in summary.h5)"


def _clear_sweep_files(out: Path, recorded: set[str]) -> None:
    """--overwrite: remove what earlier sweeps recorded as written in ``out`` (``recorded``:
    ``recorded_files``), nothing else, before the new sweep writes its own; the manifest is
    emptied (``recorded`` too)."""
    for rel in sorted(recorded):
        p = out / rel
        try:
            if os.path.islink(p) or os.path.isfile(p):
                os.unlink(p)
        except OSError:
            pass
    if any(r.startswith("histories/") for r in recorded):
        try:
            os.rmdir(out / "histories")
        except OSError:
            pass
    recorded.clear()
    try:
        os.unlink(out / MANIFEST)
    except OSError:
        pass


def _run_locked(sweep: SweepDef, out: Path, workers: int, dask: str | None, resume: bool,
                keep_histories: bool, batch_size: int | None, plots: bool,
                progress: Callable[[int, int], None] | None,
                on_start: Callable[[int, int], None] | None, overwrite: bool,
                verify: float | None = None) -> SweepReport:
    store = SummaryStore(sweep, out)
    if os.path.lexists(store.h5_path) and not (resume or overwrite):
        raise ScenarioError("--out", f"{out} holds a {_describe_summary(store.h5_path)}; use "
                                     "--resume to continue or --overwrite to replace it")
    if resume:
        store.load()
    t0 = time.perf_counter()
    todo = [i for i in range(len(sweep.cases)) if not store.done[i]]
    recorded = recorded_files(out)
    # every name this sweep writes, before any work: none may replace a foreign file (with
    # --overwrite the recorded ones go once the first case finished)
    _refuse_foreign(out, sweep_outputs(sweep, out, keep_histories, plots, todo), recorded)
    pool, warnings, batches = _plan(sweep, todo, workers, dask, keep_histories, batch_size)
    t_plan = time.perf_counter() - t0
    it = _results(batches, workers, pool, dask, _task_for(sweep, keep_histories))
    if on_start:
        try:
            on_start(len(sweep.cases), int(store.done.sum()))
        except BaseException:
            if pool is not None:             # (the iterator, not started, would not stop it)
                _stop_pool(pool, [])
            raise
    t1 = time.perf_counter()
    steps = 0
    integ = 0.0
    lost: dict[str, int] = {}        # per estimate: variants run that did not reach their end
    last_write = -math.inf
    cleared = not overwrite

    def final_write() -> int:
        if store.done.any():
            store.write()
        return int(store.done.sum())

    try:
        for res in it:
            if not cleared:                  # --overwrite: the old sweep goes now
                _clear_sweep_files(out, recorded)
                cleared = True
            _record(out, recorded, [store.h5_path, out / "summary.csv"])
            _take(store, sweep, res, verify, lost)
            steps += res.case_steps
            integ += res.seconds
            if res.logs and keep_histories:
                _write_histories(out, recorded, res)
            now = time.perf_counter()
            if now - last_write > 1.0:
                store.write()
                last_write = now
            if progress:
                progress(len(res.case_ids), res.case_steps)
    except KeyboardInterrupt:
        it.close()
        try:
            n_rows = final_write()
        except KeyboardInterrupt:            # a second Ctrl-C: the last periodic table stays
            n_rows = _rows_on_disk(out, sweep)
        raise SweepInterrupted(store.h5_path, n_rows, len(sweep.cases)) from None
    except BaseException:
        it.close()
        try:
            final_write()
        except Exception:                    # the first error is the one to report
            pass
        raise
    final_write()
    t_run = time.perf_counter() - t1
    if plots:                                # recorded first: a kill leaves no orphan
        _record(out, recorded, sweep_outputs(sweep, out, False, True)[2:])
    plot_paths = plot_sweep(out, sweep, store) if plots else []
    done, loop = store.done, sweep.base.get("controller") is not None   # (loops: one mode more)
    return SweepReport(len(sweep.cases), len(todo), len(batches), t_plan, t_run, steps, integ,
                       int(store.metrics["diverged"][done].sum()),
                       int(store.metrics["small_motion_violated"][done].sum()), warnings
                       + estimate_warnings(store.metrics, done, lost, loop), plot_paths, out)


def _plan(sweep: SweepDef, todo: list[int], workers: int, dask: str | None,
          keep_histories: bool, batch_size: int | None):
    """(local pool or None, the planning warnings, the batches) of the cases ``todo``.  With
    more cases than one batch holds (at least two batches) a local pool starts first and its
    workers load the kernel while this process plans the cases (never more workers than
    cases: each case is at most one batch); it is stopped if planning fails."""
    bs = batch_size or sweep.batch_size or (HISTORY_BATCH if keep_histories else DEFAULT_BATCH)
    if keep_histories:
        bs = min(bs, HISTORY_BATCH)
    keep = keep_histories or sweep.estimates is not False   # the estimates compare the logs
    if keep and not keep_histories:
        bs = min(bs, ESTIMATE_BATCH)
    if not dask and workers > 1 and len(todo) > bs:   # whole rounds: every worker as busy
        rounds = math.ceil(math.ceil(len(todo) / bs) / workers)
        bs = lane_aligned(math.ceil(len(todo) / (rounds * workers)), bs)
    pool = (_start_pool(min(workers, len(todo))) if not dask and workers > 1 and len(todo) > bs
            else None)
    try:
        warnings, batches = plan_batches(sweep, todo, bs, keep, keep_text=keep_histories)
        return pool, warnings, batches
    except BaseException:
        if pool is not None:
            _stop_pool(pool, [])
        raise


def _take(store: SummaryStore, sweep: SweepDef, res: BatchResult, verify: float | None,
          lost: dict[str, int]) -> None:
    """A finished batch's rows into the table, with its ``--verify`` and estimate columns;
    its estimates' variants that did not run to their end counted into ``lost``."""
    store.add(res)
    if verify is not None:
        for k, col in _verify_rows(sweep, res.case_ids, verify).items():
            store.column(k)[res.case_ids] = col
    if sweep.estimates is not False:
        for k, col in res.extra["estimates"].items():   # (``_batch_task``'s)
            store.column(k)[res.case_ids] = col
        for name, n in res.extra["estimates_lost"].items():
            lost[name] = lost.get(name, 0) + n


def _write_histories(out: Path, recorded, res: BatchResult) -> None:
    """A batch's case logs (``--keep-histories``) as ``histories/case_NNNNNN.h5``, their names
    recorded first (a kill leaves no orphan)."""
    from flexsim.results.log import write_log

    names = [out / "histories" / f"case_{int(cid):06d}.h5" for cid in res.case_ids]
    _record(out, recorded, names)
    for path, log in zip(names, res.logs):
        write_log(log, path)


def _verify_rows(sweep: SweepDef, ids: np.ndarray, tolerance: float) -> dict[str, np.ndarray]:
    """``flexsim.analysis.verify`` of the cases ``ids`` (modal against exact): the ``verify_*``
    columns."""
    from flexsim.analysis.verify import VERIFY_COLUMNS, verify_columns, verify_scenarios

    cols = {k: np.full(len(ids), np.nan) for k in VERIFY_COLUMNS}
    for r, i in enumerate(ids):
        data = copy.deepcopy(sweep.base)
        for k, v in zip(sweep.keys, sweep.cases[int(i)]):
            apply_override(data, k, copy.deepcopy(v))
        scs = []
        for engine in ("modal", "exact"):
            d = copy.deepcopy(data)
            apply_override(d, "model.engine", engine)
            scs.append(validate(d, sweep.base_dir, sweep.name, keep_text=False,
                                allow_outside=sweep.allow_outside))
        for k, v in verify_columns(verify_scenarios(*scs, tolerance)).items():
            cols[k][r] = v
    return cols


def _estimate_rows(sweep: SweepDef, ids: np.ndarray
                   ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The cases ``ids`` run as ``flexsim run`` runs them, with their own error estimates
    (``flexsim.system.own_errors``): the ``error_estimate_*`` columns (NaN where a case
    diverged, its kind has none or, unless ``sweep.estimates`` is True, it is a closed
    loop) and, per estimate, where its variant ran (in the run's summary)."""
    from flexsim.results.estimates import LABELS
    from flexsim.system import build_system, estimated_kind, run_system

    keys = estimate_keys()
    cols = {k: np.full(len(ids), np.nan) for k in keys}
    ran = {name: np.zeros(len(ids), bool) for name in LABELS}
    for r, i in enumerate(ids):
        data = copy.deepcopy(sweep.base)
        for k, v in zip(sweep.keys, sweep.cases[int(i)]):
            apply_override(data, k, copy.deepcopy(v))
        sc = validate(data, sweep.base_dir, sweep.name, allow_outside=sweep.allow_outside)
        if not estimated_kind(sc) or (sc.spec.controller is not None
                                      and sweep.estimates is not True):
            continue                     # exact engine (a closed loop unless asked): no rerun
        res = run_system(build_system(sc))
        for k in keys:
            if k in res.summary:
                cols[k][r] = res.summary[k]
        for name in ran:
            ran[name][r] = f"error_estimate_{name}_scaled" in res.summary
    return cols, ran
