"""Parameter studies: ``flexsim sweep`` (grid, zip or random sample over scenario keys).

Definition
----------
A sweep varies scenario keys (the ``--set`` dotted paths) over value specs:

``start:stop:count``      ``count`` values from ``start`` to ``stop`` (linspace; integers when
                          start and stop are written as integers and every value is whole)
``log:start:stop:count``  ``count`` values spaced evenly in log (start, stop > 0)
``a,b,c``                 a list (each item read as a YAML scalar: ``sine,versine``, ``1,2,3``)

In a ``sweep:`` section a SPEC may also be a YAML list (``[1, 2, 3]``) and, for keys whose
values are themselves lists or mappings (``sensors``, ``initial.theta``), a list of those values
or a mapping ``label: value`` (the label names the case in the table and the plots)::

    sweep:
      mode: zip
      vary:
        sensors:
          "1 (pin)":  [{kind: encoder}, {kind: slope, at: 0.0}]
          "2 (pin, tip)": [{kind: encoder}, {kind: slope, at: 0.0}, {kind: slope, at: 3.657}]
        controller.modes: [1, 2]

Cases are the full grid (default), the ``zip`` of equal-length lists, or ``random`` N samples
(seeded; a range spec is sampled uniformly in [start, stop], log-uniformly for ``log:``, integer
ranges as integers; a list is sampled uniformly).  A scenario file may carry the study in a
``sweep:`` section (``vary: {KEY: SPEC}``, ``mode: grid|zip|random``, ``samples``, ``seed``,
``metrics`` to plot, ``batch_size``); command-line options add to and override it.

Metrics per case (one row in ``summary.h5`` / ``summary.csv``; sampled at the recorded steps, as
``flexsim run``'s summary is)
-----------------------------------------------------------------------------------------------
=============================  ======  ==================================================
theta_final_rad                rad     target θ_f (NaN when the input gives an amplitude)
maneuver_time_s                s       recorded time nearest T (NaN without a maneuver)
theta_at_T_rad                 rad     θ at that time
theta_error_at_T_rad           rad     θ(T) − θ_f
theta_end_rad                  rad     θ at the end of the run
theta_error_end_rad            rad     θ(end) − θ_f: the final angle error
max_abs_tip_deflection_m       m       max over time of |φ_a(L) u_a|
tip_deflection_ratio           -       max |tip deflection| / L
max_abs_torque_Nm              N m     peak |joint torque|
max_abs_tracking_error_rad     rad     closed loop: max |θ_a − θ| over the run (NaN otherwise)
                                       (called max_tracking_error_rad before; old
                                       summaries and sweep files are read with the new name)
rms_tracking_error_rad         rad     closed loop: RMS of θ_a − θ over the recorded steps
work_at_T_J, work_end_J        J       work of the torque W (Eq. 57) at T and at the end
residual_elastic_energy_J      J       elastic kinetic + potential energy at the end
diverged                       -       the state became non-finite (other metrics NaN)
diverged_at_s                  s       time by which it was non-finite (NaN otherwise)
small_motion_violated          -       tip_deflection_ratio > SMALL_MOTION_LIMIT (0.5, monitors)
=============================  ======  ==================================================

Chains (several links, base rotation, gravity, payload, out-of-plane modes): the single-angle
columns ``theta_*`` are NaN and each actuated coordinate C (``psi``, ``theta1``, ``theta2``, ...)
and link J (1, 2, ...) has its own columns: ``C_final_rad`` (target θ_f of that joint's input),
``C_at_T_rad``, ``C_error_at_T_rad``, ``C_end_rad``, ``C_error_end_rad`` (the final angle error of
that joint) [rad], ``max_abs_torque_C_Nm`` [N m], ``max_abs_tip_deflection_linkJ_m`` and, with
out-of-plane modes, ``max_abs_tip_deflection_out_linkJ_m`` [m].  There ``maneuver_time_s`` is
the longest maneuver of the joints (NaN when the run ends before it), ``max_abs_tip_deflection_m``
the largest in-plane tip deflection of any link, ``tip_deflection_ratio`` the largest of
max |tip deflection| / L_J over links and directions, ``max_abs_torque_Nm`` over all joints,
``residual_elastic_energy_J`` the chain's kinetic minus rigid-frame kinetic plus elastic
potential energy (``flexsim.model.chain.energy``; the split can be negative), as
``chain_summary`` reports them.  Closed loops: ``theta_final_rad`` is the reference's end value,
``theta_error_*`` are θ − θ_a; prescribed motion: ``theta_final_rad`` is NaN.

Execution
---------
Cases are validated and built first (any invalid value: ``ScenarioError`` before a case runs).
Cases of one *structure* are integrated together along the batch axis.

* Single link (structure: mode count, model flags, input kind, dt, steps): the state is held as
  (2N+3, B), each case a column, and Eqs. 54-55 are evaluated with elementwise numpy operations
  only, so a case's arithmetic does not depend on which other cases share its batch (results
  are identical for any batch size, worker count or Dask).
* Chains (structure: link count, in- and out-of-plane mode counts per link, base rotation,
  gravity on/off, payload inertia on/off, input kind per joint, dt, steps): every case's link
  integrals are stacked by ``flexsim.model.chain.chain_model`` (one shared model when all cases
  have the same arm) and ``flexsim.model.chain.rhs`` runs on the (2n+1, B) state; results equal
  ``simulate_chain`` to round-off (1e-12 relative, tested).
* Closed loops: the driver (``flexsim.closed_loop.run_closed_loop``) holds one controller, so
  the cases that differ in the initial state only form one batch, any other case its own (the
  batches run in parallel); a noisy loop runs alone (its seeded noise stream is drawn for the
  whole batch).  The metrics come from each case's log (``to_closed_loop_log``,
  ``closed_loop_summary``), as ``flexsim run`` computes them.
* Prescribed motion: each case runs alone (``simulate_prescribed``).

A case whose state stops being finite is flagged and does not disturb the others (single link
and chains: zeroed and carried on; closed loops, whose driver stops a batch at a divergence: the
batch is rerun case by case).  A link property that varies gets its own modes and modal
integrals (``flexsim.build`` / ``build_chain`` run for every distinct link).  Planning skips the
YAML text of each case (``validate(..., keep_text=False)``) unless ``--keep-histories`` writes
the case logs.
"""

from __future__ import annotations

import copy
import csv
import gc
import hashlib
import io
import itertools
import json
import math
import os
import re
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flexsim.build import System, build, build_input
from flexsim.controllers.profiles import NoInput, Profile, TableProfile
from flexsim.errors import ScenarioError
from flexsim.log import Log
from flexsim.metrics import (  # noqa: F401  (METRICS and friends: part of this module's API)
    CHAIN_METRICS,
    FLAGS,
    METRICS,
    canonical_metric,
    is_metric,
    metric_unit,
)
from flexsim.model.single_link import SingleLinkModel, energy, rhs
from flexsim.monitors import SMALL_MOTION_LIMIT  # max |tip deflection| / L (0.5)
from flexsim.outputs import (
    atomic_write,
    check_case_count,
    check_output,
    check_target,
    check_value_size,
    file_digest,
    folder_lock,
    table_files,
)
from flexsim.rk4 import RK4, rk_step
from flexsim.scenario import (
    Scenario,
    _read_yaml,
    apply_override,
    parse_override,
    parse_scalar,
    validate,
)

DEFAULT_BATCH = 2500      # cases per batch (peak memory ~ 30 state-sized arrays of this width)
HISTORY_BATCH = 64        # cases per batch with --keep-histories (full records are kept)

DEFAULT_PLOTS = ("theta_error_at_T_rad", "max_abs_tip_deflection_m", "max_abs_torque_Nm",
                 "residual_elastic_energy_J")


# ------------------------------------------------------------------------------------ specs ---

@dataclass(frozen=True)
class VarySpec:
    """One varied key: its values (grid/zip) and, for random sampling, how to draw it."""

    key: str
    values: tuple[Any, ...]
    kind: str                      # "range", "log" or "list"
    lo: float | None = None
    hi: float | None = None
    integer: bool = False
    labels: tuple[str, ...] | None = None   # names of list values (tables, plots)

    def label(self, value: Any) -> str | Any:
        """How a value appears in the table and the plots."""
        if self.labels is not None:
            for v, lab in zip(self.values, self.labels):
                if v == value:
                    return lab
        if isinstance(value, (list, dict)):
            return json.dumps(value, separators=(",", ":"))
        return value


def _num(key: str, text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ScenarioError(key, f"sweep spec: {what} must be a number, got {text!r}") from None
    if not math.isfinite(v):
        raise ScenarioError(key, f"sweep spec: {what} must be finite, got {text!r}")
    return v


def _count(key: str, text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise ScenarioError(key, f"sweep spec: count must be an integer >= 1, got {text!r}") \
            from None
    if n < 1:
        raise ScenarioError(key, f"sweep spec: count must be an integer >= 1, got {n}")
    check_case_count(n, len(METRICS) + 1, key)   # before any value is made (issue #13)
    return n


def _is_int_text(text: str) -> bool:
    return text.strip().lstrip("+-").isdigit()


def parse_spec(key: str, spec: Any) -> VarySpec:
    """Parse one ``KEY=SPEC`` value (a string, a YAML list or a scalar) into a ``VarySpec``."""
    if not key or any(not p for p in key.split(".")):
        raise ScenarioError("--vary", f"bad key {key!r}: expected a dotted scenario path")
    if isinstance(spec, (list, tuple, dict)):
        check_value_size(key, spec)     # labels and the identity never expand an alias bomb
    if isinstance(spec, (list, tuple)):
        if not spec:
            raise ScenarioError(key, "sweep spec: empty list")
        return VarySpec(key, tuple(spec), "list")
    if isinstance(spec, dict):
        if not spec:
            raise ScenarioError(key, "sweep spec: empty mapping")
        return VarySpec(key, tuple(spec.values()), "list",
                        labels=tuple(str(k) for k in spec))
    if isinstance(spec, bool) or spec is None or isinstance(spec, (int, float)):
        return VarySpec(key, (spec,), "list")
    if not isinstance(spec, str):
        raise ScenarioError(key, f"sweep spec must be start:stop:count, log:start:stop:count or "
                                 f"a,b,c; got a {type(spec).__name__}")
    text = spec.strip()
    if not text:
        raise ScenarioError(key, "sweep spec is empty")
    if ":" in text:
        parts = [p.strip() for p in text.split(":")]
        log = parts[0].lower() == "log"
        if log:
            parts = parts[1:]
        if len(parts) != 3:
            raise ScenarioError(key, f"sweep spec {text!r}: expected start:stop:count or "
                                     "log:start:stop:count")
        lo, hi = _num(key, parts[0], "start"), _num(key, parts[1], "stop")
        n = _count(key, parts[2])
        if log:
            if lo <= 0 or hi <= 0:
                raise ScenarioError(key, f"sweep spec {text!r}: log spacing needs start and "
                                         "stop > 0")
            vals = np.geomspace(lo, hi, n)
            return VarySpec(key, tuple(float(v) for v in vals), "log", lo, hi)
        vals = np.linspace(lo, hi, n)
        integer = (_is_int_text(parts[0]) and _is_int_text(parts[1])
                   and bool(np.all(vals == np.round(vals))))
        out = tuple(int(round(v)) for v in vals) if integer else tuple(float(v) for v in vals)
        return VarySpec(key, out, "range", lo, hi, integer)
    items = [p.strip() for p in text.split(",")]
    if any(not p for p in items):
        raise ScenarioError(key, f"sweep spec {text!r}: empty item in list")
    vals = []
    for p in items:
        vals.append(parse_scalar(p, key))
        check_value_size(key, vals[-1])
    return VarySpec(key, tuple(vals), "list")


def parse_vary(item: str) -> VarySpec:
    """``'input.maneuver_time=0.2:3:15'`` -> ``VarySpec``."""
    if "=" not in item:
        raise ScenarioError("--vary", f"expected KEY=SPEC, got {item!r}")
    key, _, spec = item.partition("=")
    return parse_spec(key.strip(), spec)


@dataclass(frozen=True)
class SweepDef:
    """A whole study: base scenario mapping (without ``sweep:``), varied keys, case table."""

    base: dict
    base_dir: Path
    name: str
    vary: tuple[VarySpec, ...]
    mode: str
    cases: tuple[tuple[Any, ...], ...]   # one tuple of values (in ``vary`` order) per case
    metrics: tuple[str, ...]
    batch_size: int | None
    seed: int | None
    allow_outside: bool = False   # tables may lie outside the scenario's folder

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(v.key for v in self.vary)

    def labels(self, i: int) -> tuple[Any, ...]:
        """Case i's varied values as the table shows them (labels of list-valued cases)."""
        return tuple(v.label(x) for v, x in zip(self.vary, self.cases[i]))

    @property
    def base_text(self) -> str:
        return yaml.safe_dump(self.base, sort_keys=False, allow_unicode=True)

    @cached_property
    def input_files(self) -> dict[str, str]:
        """Every table file the cases read (``file:`` under ``input`` / ``reference``, in the
        base scenario or in a varied value), as written -> sha256 of its bytes (taken once)."""
        names = [str(f) for f in table_files(self.base, Path(""))]
        for v in self.vary:
            if v.kind != "list":
                continue
            last = v.key.split(".")[-1]
            for x in v.values:
                if last == "file" and isinstance(x, str) and x:
                    names.append(x)
                elif isinstance(x, (dict, list)):
                    names += [str(f) for f in table_files({"input": x}, Path(""))]
        return {n: file_digest(self.base_dir / n) for n in sorted(set(names))}

    @cached_property
    def sweep_id(self) -> str:
        """Hash of the base scenario, the case table and the bytes of every file the cases read
        (``input_files``): what ``--resume`` must match."""
        return _sweep_hash(self, self.input_files)


def _sweep_hash(sweep: SweepDef, files: dict[str, str]) -> str:
    """The identity of ``sweep`` had its input files the digests ``files`` (none: the hash of
    the scenario and cases alone, as summaries without table files have always carried)."""
    parts: list[Any] = [sweep.base_text, sweep.keys, sweep.cases]
    if files:
        parts.append(sorted(files.items()))
    blob = json.dumps(parts, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _random_cases(vary: tuple[VarySpec, ...], n: int, seed: int) -> list[tuple[Any, ...]]:
    rng = np.random.default_rng(seed)
    cols = []
    for v in vary:
        if v.kind == "list" or v.lo is None or v.hi is None:
            idx = rng.integers(0, len(v.values), n)
            cols.append([v.values[i] for i in idx])
        elif v.kind == "log":
            cols.append([float(x) for x in np.exp(rng.uniform(np.log(v.lo), np.log(v.hi), n))])
        elif v.integer:
            lo, hi = sorted((int(v.lo), int(v.hi)))
            cols.append([int(x) for x in rng.integers(lo, hi + 1, n)])
        else:
            cols.append([float(x) for x in rng.uniform(v.lo, v.hi, n)])
    return list(zip(*cols))


def load_sweep(path: str | Path, vary: list[str] | tuple[str, ...] = (),
               overrides: list[str] | tuple[str, ...] = (), zip_: bool = False,
               random: int | None = None, seed: int | None = None,
               allow_outside: bool = False, resume_from: str | Path | None = None) -> SweepDef:
    """Read a scenario (with an optional ``sweep:`` section) and the command-line options.

    ``resume_from`` (a sweep folder; ``--resume``): when neither ``vary`` nor the file's
    ``sweep.vary`` defines what to vary, the sweep is read back from ``resume_from/summary.h5``
    (``SummaryStore.write`` stores its definition: the base scenario as it was, with its
    ``--set`` overrides, the varied keys and their values, mode, samples and seed); the
    scenario file then only gives the folder its tables are read from, and ``overrides`` are
    applied on top of the stored base (the same ``--set`` again changes nothing).
    """
    path = Path(path)
    data = _read_yaml(path)
    section = data.pop("sweep", None) or {}
    if not isinstance(section, dict):
        raise ScenarioError("sweep", "must be a mapping (vary, mode, samples, seed, metrics)")
    known = {"vary", "mode", "samples", "seed", "metrics", "batch_size"}
    for k in section:
        if k not in known:
            raise ScenarioError(f"sweep.{k}", f"unknown key (known: {', '.join(sorted(known))})")
    file_vary = section.get("vary") or {}
    if not vary and not file_vary and resume_from is not None:
        return _resumed_sweep(path, Path(resume_from), overrides, zip_, random, seed,
                              allow_outside)
    for item in overrides:
        apply_override(data, *parse_override(item))
    specs: dict[str, VarySpec] = {}
    if not isinstance(file_vary, dict):
        raise ScenarioError("sweep.vary", "must be a mapping KEY: SPEC")
    for k, s in file_vary.items():
        specs[str(k)] = parse_spec(str(k), s)
    for item in vary:
        v = parse_vary(item)
        specs[v.key] = v
    if not specs:
        raise ScenarioError("--vary", "nothing to vary: give --vary KEY=SPEC or a sweep.vary "
                                      "section")
    mode = str(section.get("mode", "grid"))
    samples = section.get("samples")
    if zip_ and random is not None:
        raise ScenarioError("--zip", "give either --zip or --random, not both")
    if zip_:
        mode = "zip"
    if random is not None:
        mode, samples = "random", random
    if seed is None:
        seed = section.get("seed", 0)
    return _make_sweep(data, path.resolve().parent, str(data.get("name") or path.stem),
                       tuple(specs.values()), mode, samples, seed,
                       section.get("metrics", list(DEFAULT_PLOTS)), section.get("batch_size"),
                       allow_outside)


def _make_sweep(data: dict, base_dir: Path, name: str, vs: tuple[VarySpec, ...], mode: str,
                samples: Any, seed: Any, metrics: Any, bs: Any,
                allow_outside: bool) -> SweepDef:
    """The ``SweepDef`` of a base mapping and its varied keys (``load_sweep``, and the
    definition read back from a summary for ``--resume``)."""
    if mode not in ("grid", "zip", "random"):
        raise ScenarioError("sweep.mode", f"must be grid, zip or random, got {mode!r}")
    n_cols = len(METRICS) + len(vs)
    if mode == "grid":
        check_case_count(math.prod(len(v.values) for v in vs), n_cols, "--vary")
        cases = list(itertools.product(*(v.values for v in vs)))
    elif mode == "zip":
        lengths = {v.key: len(v.values) for v in vs}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"{k} ({n})" for k, n in lengths.items())
            raise ScenarioError("--zip", f"the varied keys need the same number of values, "
                                         f"got {shown}")
        cases = list(zip(*(v.values for v in vs)))
    else:
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ScenarioError("--random", f"needs a number of samples >= 1, got {samples!r}")
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ScenarioError("--seed", f"must be an integer, got {seed!r}")
        check_case_count(samples, n_cols, "--random")
        cases = _random_cases(vs, samples, seed)
    if isinstance(metrics, list):
        metrics = [canonical_metric(m) for m in metrics]
    if not isinstance(metrics, list) or any(not is_metric(m) for m in metrics):
        bad = [m for m in (metrics if isinstance(metrics, list) else [metrics])
               if not is_metric(m)]
        raise ScenarioError("sweep.metrics", f"unknown metric {bad[0]!r} (known: "
                                             f"{', '.join(METRICS)})")
    if bs is not None and (isinstance(bs, bool) or not isinstance(bs, int) or bs < 1):
        raise ScenarioError("sweep.batch_size", f"must be an integer >= 1, got {bs!r}")
    return SweepDef(data, base_dir, name, vs, mode,
                    tuple(tuple(c) for c in cases), tuple(metrics), bs,
                    seed if mode == "random" else None, allow_outside)


#: format of the sweep definition stored in summary.h5 (dataset ``definition``, JSON)
DEFINITION_FORMAT = 1


def _definition(sweep: SweepDef) -> str:
    """The JSON a summary stores so that ``--resume`` can rebuild ``sweep`` without its
    ``--vary`` (``_resumed_sweep``): base mapping, varied specs, mode, samples, seed."""
    vary = [{"key": v.key, "values": list(v.values), "kind": v.kind, "lo": v.lo, "hi": v.hi,
             "integer": v.integer, "labels": None if v.labels is None else list(v.labels)}
            for v in sweep.vary]
    return json.dumps({"format": DEFINITION_FORMAT, "name": sweep.name, "base": sweep.base,
                       "vary": vary, "mode": sweep.mode,
                       "samples": len(sweep.cases) if sweep.mode == "random" else None,
                       "seed": sweep.seed, "metrics": list(sweep.metrics),
                       "batch_size": sweep.batch_size}, default=str)


def _resumed_sweep(path: Path, folder: Path, overrides, zip_: bool, random: int | None,
                   seed: int | None, allow_outside: bool) -> SweepDef:
    """The sweep stored in ``folder/summary.h5`` (``load_sweep`` with ``resume_from``)."""
    import h5py

    h5 = folder / "summary.h5"
    if not os.path.lexists(h5):
        raise ScenarioError("--vary", "nothing to vary: give --vary KEY=SPEC or a sweep.vary "
                                      f"section (no {h5} to resume from)")
    if zip_ or random is not None or seed is not None:
        opt = "--zip" if zip_ else "--random" if random is not None else "--seed"
        raise ScenarioError(opt, f"with --resume and no --vary the sweep is read back from "
                                 f"{h5}; leave out --zip, --random and --seed")
    try:
        with h5py.File(h5, "r") as fh:
            ds = fh.get("definition")
            text = _attr_text(ds[()]) if isinstance(ds, h5py.Dataset) else None
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise ScenarioError("--resume", f"cannot read {h5}: {_one_line(exc)}") from None
    if text is None:
        raise ScenarioError("--resume", f"{h5} holds no sweep definition (written by an older "
                                        "flexsim): give the sweep's --vary options again")
    try:
        d = json.loads(text)
        if d.get("format") != DEFINITION_FORMAT:
            raise ValueError(f"definition format {d.get('format')!r}")
        data = d["base"]
        vs = tuple(VarySpec(str(v["key"]), tuple(v["values"]), str(v["kind"]), v.get("lo"),
                            v.get("hi"), bool(v.get("integer")),
                            None if v.get("labels") is None else tuple(v["labels"]))
                   for v in d["vary"])
        if not isinstance(data, dict) or not vs:
            raise ValueError("no base scenario or no varied key")
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ScenarioError("--resume", f"{h5} is malformed (sweep definition: "
                                        f"{_one_line(exc)}); give the sweep's --vary options "
                                        "again, or --overwrite") from None
    for item in overrides:
        apply_override(data, *parse_override(item))
    return _make_sweep(data, path.resolve().parent, str(d.get("name") or path.stem), vs,
                       str(d.get("mode", "grid")), d.get("samples"), d.get("seed", 0),
                       d.get("metrics", list(DEFAULT_PLOTS)), d.get("batch_size"),
                       allow_outside)


def default_out_dir(name: str) -> Path:
    """The default folder of a sweep: ``results/sweep-<name>`` (``results/<name>`` when the
    name already starts with "sweep": no ``sweep-sweep-...``); the name made file-safe."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "run"
    return Path("results") / (safe if safe.lower().startswith("sweep") else f"sweep-{safe}")


# ----------------------------------------------------------------------------- planning ---

#: what a case runs: the single link (Eqs. 54-55), a chain, a closed loop, prescribed motion
KINDS = ("single-link", "chain", "closed-loop", "prescribed")


@dataclass(frozen=True)
class Case:
    """One validated, built case: ``system`` is a ``System`` (single link), a
    ``flexsim.build_chain.ChainSystem``, a ``flexsim.closed_loop.ClosedLoopSystem`` or a
    ``flexsim.prescribed.PrescribedSystem`` (``kind`` says which)."""

    index: int
    system: Any
    kind: str = "single-link"


def _build_key(spec) -> str:
    return spec.model_dump_json(exclude={"input", "name", "description", "source"})


def _case_kind(sc: Scenario) -> str:
    """The case's kind of run (``flexsim.system.kind_name``, the one dispatch)."""
    from flexsim.system import kind_name

    return kind_name(sc.spec)


def plan_cases(sweep: SweepDef, indices: list[int] | None = None,
               keep_text: bool = False) -> list[Case]:
    """Validate and build every case (or those in ``indices``); raises ``ScenarioError``.

    Single link: ``build`` runs once per distinct scenario-without-input (so each distinct link
    gets its own modes and integrals); the input of every case is built from its own values.
    Chains, closed loops and prescribed motion: every case is built from its own scenario
    (``build_chain``, ``build_closed_loop``, ``build_prescribed``), identical scenarios once.
    ``keep_text``: keep each case's YAML text (only needed where its log is written).
    """
    with _gc_paused():
        return _plan_cases(sweep, indices, keep_text)


@contextmanager
def _gc_paused() -> Iterator[None]:
    """The cyclic garbage collector off while inside (and on again after, if it was on).

    Planning builds ~30 objects per case and keeps them all: the collector's full passes over
    that growing heap cost ~40 % of the planning time of a 10,000-case sweep, and find nothing
    to free (reference counting frees the temporaries)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _case_data(base: dict, keys: tuple[str, ...], values: tuple[Any, ...]) -> dict:
    """The scenario mapping of one case: ``base`` with ``keys`` set to ``values``, as
    ``apply_override`` on a ``copy.deepcopy(base)`` gives it (errors included), but copying
    only the mappings and lists on the keys' paths: the rest is shared with ``base``, which
    validation only reads."""
    data = dict(base)
    for k, v in zip(keys, values):
        node: Any = data
        for part in k.split(".")[:-1]:      # replace each container on the path by a copy
            if isinstance(node, dict):
                child = node.get(part)
                key: Any = part
            elif isinstance(node, list) and part.lstrip("-").isdigit() \
                    and 0 <= int(part) < len(node):
                key = int(part)
                child = node[key]
            else:
                break
            if isinstance(child, dict):
                child = dict(child)
            elif isinstance(child, list):
                child = list(child)
            else:
                break                       # missing or a scalar: apply_override's business
            node[key] = child
            node = child
        apply_override(data, k, copy.deepcopy(v))
    return data


def _plan_cases(sweep: SweepDef, indices: list[int] | None, keep_text: bool) -> list[Case]:
    cache: dict[str, System] = {}
    built: dict[str, Any] = {}
    out = []
    keys = sweep.keys
    for i in (range(len(sweep.cases)) if indices is None else indices):
        values = sweep.cases[i]
        try:
            data = _case_data(sweep.base, keys, values)
            sc = validate(data, sweep.base_dir, sweep.name, keep_text=keep_text,
                          allow_outside=sweep.allow_outside)
            kind = _case_kind(sc)
            if kind == "single-link":
                key = _build_key(sc.spec)
                base = cache.get(key)
                if base is None:
                    base = cache[key] = build(sc)
                    system = base
                else:
                    torque, theta_f, T = build_input(sc, base.integrals.I_origin)
                    system = replace(base, scenario=sc, torque=torque, theta_final=theta_f,
                                     maneuver_time=T)
            else:
                key = sc.spec.model_dump_json()
                system = built.get(key)
                if system is None:
                    system = built[key] = _build_other(kind, sc)
                elif keep_text:
                    system = _with_scenario(kind, system, sc)
        except ScenarioError as exc:
            where = ", ".join(f"{k}={lab}" for k, lab in zip(keys, sweep.labels(i)))
            raise ScenarioError(exc.key, f"{exc.message} (sweep case {i}: {where})") from None
        out.append(Case(i, system, kind))
    return out


def _build_other(kind: str, sc: Scenario) -> Any:
    from flexsim.system import run_kind

    return run_kind(sc).build(sc)


#: where each kind of run keeps its integrated plant system (the one with ``scenario``)
_PLANT_FIELD = {"closed-loop": "system", "prescribed": "system"}


def _with_scenario(kind: str, system: Any, sc: Scenario) -> Any:
    """The same built system under another (equal) scenario object (its own name/text)."""
    name = _PLANT_FIELD.get(kind)
    if name is None:
        return replace(system, scenario=sc)
    return replace(system, **{name: replace(getattr(system, name), scenario=sc)})


def _plant(case: Case) -> Any:
    """The integrated system of a case (the plant of a closed loop or a prescribed run)."""
    if hasattr(case.system, "plant_system"):   # a closed loop: its plant (exact or modal)
        return case.system.plant_system
    name = _PLANT_FIELD.get(case.kind)
    return case.system if name is None else getattr(case.system, name)


def _input_key(tq: Any) -> tuple:
    if isinstance(tq, Profile):
        return ("profile", tq.kind)
    if isinstance(tq, TableProfile):
        return ("table", tq.time.tobytes(), tq.torque.tobytes())
    return ("none",)


def _group_key(case: Case) -> tuple:
    """Closed loops and prescribed runs: cases that differ in the initial state only share one
    controller (or law) and so one batch of closed loops; a noisy closed loop runs alone (its
    seeded noise stream is drawn for the whole batch), and a reference that holds a coordinate
    at its initial angle (``null``) belongs to the controller."""
    from flexsim.closed_loop_chain import HoldReference

    spec = _plant(case).scenario.spec
    cl = case.system
    alone = case.kind != "closed-loop" or cl.noisy
    holds = () if alone else tuple(float(r.start[0]) for r in cl.references
                                   if isinstance(r, HoldReference))
    return (case.kind, case.index if alone else
            (spec.model_dump_json(exclude={"initial", "name", "description", "source"}), holds))


def structure_key(case: Case | System) -> tuple:
    """Cases with equal keys are integrated together in one batch."""
    if not isinstance(case, Case):
        case = Case(-1, case)
    system = case.system
    if case.kind not in ("chain", "single-link"):
        return _group_key(case)
    if case.kind == "chain" and getattr(system, "nl", None) is not None:
        return ("chain-nl", case.index)   # the nonlinear chain runs case by case
    if case.kind == "chain":
        m = system.model
        return ("chain", tuple((L.N_y, L.N_z) for L in m.links), m.base_rotation,
                bool(np.any(m.gravity)), bool(np.any(m.links[-1].J_payload)),
                tuple(_input_key(p) for p in system.torque.profiles), system.dt,
                system.n_steps, system.record_every)
    m = system.model
    return ("single-link", m.n_modes, m.stiffening, m.softening, _input_key(system.torque),
            system.dt, system.n_steps, system.record_every)


@dataclass(frozen=True)
class Batch:
    """A picklable unit of work: cases of one structure, as arrays along the batch axis."""

    case_ids: np.ndarray          # (B,) sweep case indices
    model: SingleLinkModel        # leading size 1 (shared link) or B
    torque: Profile | TableProfile | NoInput
    x0: np.ndarray                # (B, 2N+3)
    dt: float
    n_steps: int
    record_every: int
    theta_final: np.ndarray       # (B,) NaN where none
    maneuver_time: np.ndarray     # (B,) NaN where none
    length: np.ndarray            # (B,)
    systems: tuple[System, ...] | None = None   # only with --keep-histories

    @property
    def size(self) -> int:
        return len(self.case_ids)


@dataclass(frozen=True)
class ChainBatch:
    """Chain cases of one structure stacked along the batch axis (per-case link integrals)."""

    case_ids: np.ndarray          # (B,)
    model: Any                    # flexsim.model.chain.ChainModel, leading size B
    rigid_model: Any              # the same arms without modes (for histories)
    torque: Any                   # JointInputs, each profile (B,)
    x0: np.ndarray                # (B, 2n+1)
    dt: float
    n_steps: int
    record_every: int
    theta_final: np.ndarray       # (B, p) target per actuated coordinate [rad], NaN: none
    maneuver_time: np.ndarray     # (B,) longest maneuver [s], NaN: none
    length: np.ndarray            # (B, l) link lengths [m]
    names: tuple[str, ...]        # coordinate names: psi?, theta1, theta2, ...
    systems: tuple[Any, ...] | None = None

    @property
    def size(self) -> int:
        return len(self.case_ids)


@dataclass(frozen=True)
class GroupBatch:
    """Closed-loop or prescribed cases run with their own driver (see ``_group_key``)."""

    case_ids: np.ndarray
    kind: str
    systems: tuple[Any, ...]
    keep: bool = False

    @property
    def size(self) -> int:
        return len(self.case_ids)


AnyBatch = Batch | ChainBatch | GroupBatch


def _stack_models(models: list[SingleLinkModel]) -> SingleLinkModel:
    first = models[0]
    if all(m is first for m in models):
        return first
    kw = {}
    for name in ("length", "I1", "m", "k", "h", "f", "dphi0", "phi_tip", "G_tip", "S", "m_inv",
                 "g", "c"):
        kw[name] = np.concatenate([getattr(m, name) for m in models])
    return replace(first, **kw)


def _stack_profile(profiles: list[Any], B: int) -> Any:
    p0 = profiles[0]
    if isinstance(p0, Profile):
        return Profile(p0.kind, np.concatenate([p.A for p in profiles]),
                       np.concatenate([p.T for p in profiles]))
    if isinstance(p0, TableProfile):
        return TableProfile(p0.time, p0.torque, B)
    return NoInput(B)


def make_chain_batch(cases: list[Case], keep_histories: bool = False) -> ChainBatch:
    """Stack chain cases of one structure: ``chain_model`` over every case's link integrals."""
    from flexsim.build_chain import JointInputs
    from flexsim.model.chain import chain_model

    systems = [c.system for c in cases]
    s0 = systems[0]
    B = len(cases)
    m0 = s0.model
    grav = np.array([float(s.model.gravity[0]) for s in systems])
    if all(_same_arm(s, s0) for s in systems[1:]):      # one arm: leading size 1 (shared)
        model, rigid = m0, s0.rigid_model
    else:
        model = chain_model([list(s.integrals) for s in systems], m0.base_rotation, grav)
        rigid = chain_model([[_rigid_link(I) for I in s.integrals] for s in systems],
                            m0.base_rotation, grav) if keep_histories else None
    torque = JointInputs(tuple(_stack_profile([s.torque.profiles[i] for s in systems], B)
                               for i in range(len(s0.torque.profiles))))
    nan = float("nan")
    return ChainBatch(
        case_ids=np.array([c.index for c in cases]), model=model, rigid_model=rigid,
        torque=torque, x0=np.concatenate([s.x0 for s in systems]), dt=s0.dt,
        n_steps=s0.n_steps, record_every=s0.record_every,
        theta_final=np.array([[nan if v is None else v for v in s.theta_final]
                              for s in systems]).reshape(B, len(s0.joint_names)),
        maneuver_time=np.array([nan if s.maneuver_time is None else s.maneuver_time
                                for s in systems]),
        length=np.array([[float(L.L[0]) for L in s.model.links] for s in systems]),
        names=tuple(s0.joint_names), systems=tuple(systems) if keep_histories else None)


def _same_arm(a: Any, b: Any) -> bool:
    """Two chain systems with equal link integrals and gravity (one model serves both)."""
    import dataclasses

    if a.integrals is b.integrals:
        return True
    if float(a.model.gravity[0]) != float(b.model.gravity[0]):
        return False
    for Ia, Ib in zip(a.integrals, b.integrals):
        for f in dataclasses.fields(Ia):
            if not np.array_equal(getattr(Ia, f.name), getattr(Ib, f.name)):
                return False
    return True


def _rigid_link(I: Any) -> Any:
    """A link's integrals without its modes (the rigid arm of the histories)."""
    z = np.zeros(0)
    zz = np.zeros((0, 0))
    return replace(I, N_y=0, N_z=0, t=z, f=z, m=zz, e=zz, h=zz, k=zz, c=zz,
                   dirs=np.zeros((0, 3)), phi_B=z, phi_E=z, slope_B=z, slope_E=z, G_B=zz, G_E=zz)


def make_batch(cases: list[Case], keep_histories: bool = False) -> AnyBatch:
    """Stack cases of one structure into a batch."""
    kind = cases[0].kind
    if kind == "chain" and getattr(cases[0].system, "nl", None) is None:
        return make_chain_batch(cases, keep_histories)
    if kind != "single-link":   # closed loops, prescribed runs, the nonlinear chain
        return GroupBatch(np.array([c.index for c in cases]), kind,
                          tuple(c.system for c in cases), keep_histories)
    systems = [c.system for c in cases]
    s0 = systems[0]
    B = len(cases)
    nan = float("nan")
    return Batch(
        case_ids=np.array([c.index for c in cases]),
        model=_stack_models([s.model for s in systems]),
        torque=_stack_profile([s.torque for s in systems], B),
        x0=np.concatenate([s.x0 for s in systems]), dt=s0.dt, n_steps=s0.n_steps,
        record_every=s0.record_every,
        theta_final=np.array([nan if s.theta_final is None else s.theta_final for s in systems]),
        maneuver_time=np.array([nan if s.maneuver_time is None else s.maneuver_time
                                for s in systems]),
        length=np.array([float(s.model.length[0]) for s in systems]),
        systems=tuple(systems) if keep_histories else None)


def make_batches(cases: list[Case], batch_size: int, keep_histories: bool = False
                 ) -> list[AnyBatch]:
    """Group cases by structure, then split each group into batches of at most batch_size."""
    groups: dict[tuple, list[Case]] = {}
    for c in cases:
        groups.setdefault(structure_key(c), []).append(c)
    out = []
    for group in groups.values():
        n_chunks = math.ceil(len(group) / batch_size)
        size = math.ceil(len(group) / n_chunks)
        for j in range(0, len(group), size):
            out.append(make_batch(group[j:j + size], keep_histories))
    return out


# ----------------------------------------------------------------------------- kernel ---

@dataclass
class BatchResult:
    """Metrics (each (B,)) of one batch, optional per-case logs, and timing."""

    case_ids: np.ndarray
    metrics: dict[str, np.ndarray]
    logs: list[Log] | None
    seconds: float
    case_steps: int
    extra: dict[str, Any] = field(default_factory=dict)


def _nearest_index(t_rec: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Per case, the first index of ``t_rec`` nearest to T (np.argmin semantics); -1 for NaN."""
    out = np.full(T.shape, -1)
    ok = np.isfinite(T)
    if ok.any():
        d = np.abs(t_rec[:, None] - T[None, ok])
        out[ok] = np.argmin(d, axis=0)
    return out


def _integrate_isolating(f, x: np.ndarray, dt: float, n_steps: int, record_every: int,
                         record, bad: np.ndarray, done: np.ndarray) -> np.ndarray:
    """RK4 over a batch-last state x (n_state, B), isolating cases that diverge.

    Every ``max(record_every, 50)`` steps (as ``flexsim.rk4.integrate`` checks) and at the last
    step, a case whose state is not finite is flagged in ``bad``, its step count stored in
    ``done``, and its column zeroed so it cannot disturb the batch; ``record(r, x)`` is called
    for every recorded state.  Returns the final state.
    """
    check_every = max(record_every, 50)
    record(0, x)
    for s in range(1, n_steps + 1):
        x = rk_step(RK4, f, (s - 1) * dt, x, dt)
        if s % check_every == 0 or s == n_steps:
            fin = np.isfinite(x).all(axis=0)
            if not fin.all():
                new = ~fin & ~bad
                done[new] = s
                bad |= ~fin
                x[:, ~fin] = 0.0
        if s % record_every == 0:
            record(s // record_every, x)
    return x


def run_batch_task(batch: AnyBatch) -> BatchResult:
    """Integrate one batch (RK4, the batch's dt) and reduce every case to its metrics."""
    if isinstance(batch, ChainBatch):
        return run_chain_task(batch)
    if isinstance(batch, GroupBatch):
        return run_group_task(batch)
    return run_single_task(batch)


def run_single_task(batch: Batch, compiled: bool | None = None) -> BatchResult:
    """Integrate a single-link batch (RK4, Eqs. 54-55) and reduce every case to its metrics.

    ``compiled`` as in ``flexsim.simulate.run_batch``: by default the compiled kernel
    (``flexsim.model.single_link_numba``, threads over cases for large batches in the main
    process, serial in pool workers), else the numpy loop; the same metrics either way (~1e-15
    relative), and per case the same bits whatever the batch a case is integrated in.
    """
    t_start = time.perf_counter()
    model, B, dt = batch.model, batch.size, batch.dt
    N = model.n_modes
    n = N + 1
    re, n_steps = batch.record_every, batch.n_steps
    n_rec = n_steps // re + 1
    t_rec = dt * re * np.arange(n_rec)
    iT = _nearest_index(t_rec, batch.maneuver_time)
    keep = batch.systems is not None
    if compiled:
        from flexsim.model import single_link_numba as kernel
    elif compiled is None:
        from flexsim.model.single_link import compiled_kernel

        kernel = compiled_kernel()
    else:
        kernel = None
    if kernel is not None and not kernel.supports(batch.torque):
        kernel = None
    if kernel is not None:
        res = kernel.integrate(model, batch.torque, batch.x0, dt, n_steps, re, isolate=True,
                               keep=keep, t_rec=t_rec, i_T=iT)
        x = np.ascontiguousarray(res.x_final.T)
        max_w, max_tau, theta_T, work_T = res.max_w, res.max_tau, res.theta_T, res.work_T
        done, bad = res.done, res.bad
        hist = res.X.transpose(0, 2, 1) if keep else None       # (n_rec, 2N+3, B) views
        hist_tau = res.tau if keep else None
        with np.errstate(all="ignore"):
            E = energy(model, x[1:n].T, x[n], x[n + 1:2 * n].T)
    else:
        f = rhs(model, batch.torque)
        at_T = {int(r): np.flatnonzero(iT == r) for r in np.unique(iT[iT >= 0])}
        phiL = np.ascontiguousarray(model.phi_tip.T)           # (N, B')
        hist = np.empty((n_rec, 2 * N + 3, B)) if keep else None
        hist_tau = np.empty((n_rec, B)) if keep else None
        x = np.ascontiguousarray(batch.x0.T)
        max_w = np.zeros(B)
        max_tau = np.zeros(B)
        theta_T = np.full(B, np.nan)
        work_T = np.full(B, np.nan)
        done = np.full(B, n_steps)          # steps completed while finite
        bad = np.zeros(B, bool)

        def record(r: int, x: np.ndarray) -> None:
            w = np.zeros(B)
            for i in range(N):
                w += phiL[i] * x[1 + i]
            np.maximum(max_w, np.abs(w), out=max_w)
            tr = t_rec[r]
            tau = batch.torque(tr, tr + 0.5 * dt)
            np.maximum(max_tau, np.abs(tau), out=max_tau)
            rows = at_T.get(r)
            if rows is not None:
                theta_T[rows] = x[0, rows]
                work_T[rows] = x[2 * n, rows]
            if hist is not None:
                hist[r] = x
                hist_tau[r] = tau

        with np.errstate(all="ignore"):
            x = _integrate_isolating(f, x, dt, n_steps, re, record, bad, done)
            u, th_d, u_d = x[1:n].T, x[n], x[n + 1:2 * n].T
            E = energy(model, u, th_d, u_d)
    L = batch.length
    th_f = batch.theta_final
    has_T = iT >= 0
    ratio = max_w / L
    m = {
        "theta_final_rad": th_f,
        "maneuver_time_s": np.where(has_T, t_rec[np.maximum(iT, 0)], np.nan),
        "theta_at_T_rad": theta_T,
        "theta_error_at_T_rad": theta_T - th_f,
        "theta_end_rad": x[0].copy(),
        "theta_error_end_rad": x[0] - th_f,
        "max_abs_tip_deflection_m": max_w,
        "tip_deflection_ratio": ratio,
        "max_abs_torque_Nm": max_tau,
        "max_abs_tracking_error_rad": np.full(B, np.nan),
        "rms_tracking_error_rad": np.full(B, np.nan),
        "work_at_T_J": work_T,
        "work_end_J": x[2 * n].copy(),
        "residual_elastic_energy_J": E.kinetic_elastic + E.kinetic_coupling + E.potential,
    }
    _nan_where(bad, m, ("theta_final_rad",))
    _flag_divergence(m, bad, done * dt, ratio)
    logs = _case_logs(batch, t_rec, hist, hist_tau, done) if keep else None
    return BatchResult(batch.case_ids, m, logs, time.perf_counter() - t_start, B * n_steps)


def _case_logs(batch: Batch, t_rec, hist, hist_tau, done) -> list[Log]:
    """Per-case run logs (as ``flexsim run`` writes them) from the batch's records."""
    from flexsim.simulate import Trajectory, _rigid_model, run_batch, to_log

    systems = batch.systems
    assert systems is not None
    rigid_models = [_rigid_model(s.integrals, float(s.model.length[0])) for s in systems]
    rm = rigid_models[0]
    if len({id(s.integrals) for s in systems}) > 1:
        rm = replace(rm, I1=np.concatenate([r.I1 for r in rigid_models]),
                     length=np.concatenate([r.length for r in rigid_models]))
    N = batch.model.n_modes
    x0r = np.stack([batch.x0[:, 0], batch.x0[:, N + 1], np.zeros(batch.size)], axis=1)
    rigid = run_batch(rm, batch.torque, x0r, batch.dt, batch.n_steps, batch.record_every)
    logs = []
    for j, s in enumerate(systems):
        r = int(done[j]) // batch.record_every + 1 if done[j] < batch.n_steps else len(t_rec)
        traj = Trajectory(t_rec[:r], np.ascontiguousarray(hist[:r, :, j])[:, None, :],
                          hist_tau[:r, j:j + 1], int(done[j]))
        rig = Trajectory(rigid.t[:r], rigid.X[:r, j:j + 1], rigid.torque[:r, j:j + 1],
                         int(done[j]))
        logs.append(to_log(s, traj, rig))
    return logs


def _nan_where(bad: np.ndarray, m: dict[str, np.ndarray], keep: tuple[str, ...]) -> None:
    """Metrics of diverged cases become NaN, except the ``keep`` keys and the columns that
    are the case's inputs, known before it runs: the targets ``theta_final_rad`` and
    ``C_final_rad`` and ``maneuver_time_s`` (the recorded time nearest T of the planned run)."""
    inputs = re.compile(r"theta_final_rad|maneuver_time_s|(psi|theta\d+)_final_rad")
    for key in m:
        if key not in keep and not inputs.fullmatch(key):
            m[key] = np.where(bad, np.nan, m[key])


def _flag_divergence(m: dict[str, np.ndarray], bad: np.ndarray, t_bad: np.ndarray,
                     tip_ratio: np.ndarray) -> None:
    """The flags every batch reports: ``diverged``, ``diverged_at_s``, ``small_motion_violated``
    (max |tip deflection| / L above ``flexsim.monitors.SMALL_MOTION_LIMIT``)."""
    m["diverged"] = bad.copy()
    m["diverged_at_s"] = np.where(bad, t_bad, np.nan)
    m["small_motion_violated"] = ~bad & (tip_ratio > SMALL_MOTION_LIMIT)


def run_chain_task(batch: ChainBatch) -> BatchResult:
    """Integrate a chain batch (RK4; ``flexsim.model.chain.rhs`` on the (2n+1, B) state) and
    reduce each case to the common metrics plus per-coordinate and per-link columns."""
    from flexsim.model.chain import energy as chain_energy
    from flexsim.model.chain import rhs as chain_rhs

    t_start = time.perf_counter()
    model, B, dt = batch.model, batch.size, batch.dt
    n, re, n_steps = model.n, batch.record_every, batch.n_steps
    links = model.links
    coords = np.concatenate([[0], model.theta_index]) if model.base_rotation \
        else np.asarray(model.theta_index)
    p = len(coords)
    f = chain_rhs(model, batch.torque)
    n_rec = n_steps // re + 1
    t_rec = dt * re * np.arange(n_rec)
    T = np.where(batch.maneuver_time <= t_rec[-1] + 1e-12, batch.maneuver_time, np.nan)
    iT = _nearest_index(t_rec, T)
    at_T = {int(r): np.flatnonzero(iT == r) for r in np.unique(iT[iT >= 0])}
    keep = batch.systems is not None
    hist = np.empty((n_rec, 2 * n + 1, B)) if keep else None
    hist_tau = np.empty((n_rec, B, p)) if keep else None
    x = np.ascontiguousarray(batch.x0.T)
    max_w = np.zeros((len(links), B))
    max_wz = np.zeros((len(links), B))
    max_tau = np.zeros((p, B))
    th_T = np.full((p, B), np.nan)
    work_T = np.full(B, np.nan)
    done = np.full(B, n_steps)
    bad = np.zeros(B, bool)

    def record(r: int, x: np.ndarray) -> None:
        for j, L in enumerate(links):
            qi = L.q_index
            if L.N_y:
                w = np.einsum("bc,cb->b", L.phi_E[:, :L.N_y], x[qi[:L.N_y]])
                np.maximum(max_w[j], np.abs(w), out=max_w[j])
            if L.N_z:
                w = np.einsum("bc,cb->b", L.phi_E[:, L.N_y:], x[qi[L.N_y:]])
                np.maximum(max_wz[j], np.abs(w), out=max_wz[j])
        tr = t_rec[r]
        tau = np.broadcast_to(batch.torque(tr, tr + 0.5 * dt), (B, p))
        np.maximum(max_tau, np.abs(tau.T), out=max_tau)
        rows = at_T.get(r)
        if rows is not None:
            th_T[:, rows] = x[coords][:, rows]
            work_T[rows] = x[2 * n, rows]
        if hist is not None:
            hist[r] = x
            hist_tau[r] = tau

    with np.errstate(all="ignore"):
        x = _integrate_isolating(f, x, dt, n_steps, re, record, bad, done)
        E = chain_energy(model, np.ascontiguousarray(x[:n].T), np.ascontiguousarray(x[n:2 * n].T))
    th_end = x[coords]
    th_f = batch.theta_final.T                                   # (p, B)
    ratio = np.max(np.maximum(max_w, max_wz) / batch.length.T, axis=0)
    nanB = np.full(B, np.nan)
    m: dict[str, np.ndarray] = {
        "theta_final_rad": nanB, "maneuver_time_s": np.where(iT >= 0, t_rec[np.maximum(iT, 0)],
                                                             np.nan),
        "theta_at_T_rad": nanB, "theta_error_at_T_rad": nanB, "theta_end_rad": nanB,
        "theta_error_end_rad": nanB,
        "max_abs_tip_deflection_m": np.max(max_w, axis=0),
        "tip_deflection_ratio": ratio,
        "max_abs_torque_Nm": np.max(max_tau, axis=0),
        "max_abs_tracking_error_rad": nanB, "rms_tracking_error_rad": nanB,
        "work_at_T_J": work_T, "work_end_J": x[2 * n].copy(),
        "residual_elastic_energy_J": E["kinetic"] - E["kinetic_rigid"] + E["potential"],
    }
    for c, name in enumerate(batch.names):
        m[f"{name}_final_rad"] = th_f[c]
        m[f"{name}_at_T_rad"] = th_T[c]
        m[f"{name}_error_at_T_rad"] = th_T[c] - th_f[c]
        m[f"{name}_end_rad"] = th_end[c].copy()
        m[f"{name}_error_end_rad"] = th_end[c] - th_f[c]
        m[f"max_abs_torque_{name}_Nm"] = max_tau[c]
    for j, L in enumerate(links):
        m[f"max_abs_tip_deflection_link{j + 1}_m"] = max_w[j]
        if L.N_z:
            m[f"max_abs_tip_deflection_out_link{j + 1}_m"] = max_wz[j]
    _nan_where(bad, m, ("theta_final_rad",) + tuple(f"{c}_final_rad" for c in batch.names))
    _flag_divergence(m, bad, done * dt, ratio)
    logs = _chain_logs(batch, t_rec, hist, hist_tau, done) if keep else None
    return BatchResult(batch.case_ids, m, logs, time.perf_counter() - t_start, B * n_steps)


def _chain_logs(batch: ChainBatch, t_rec, hist, hist_tau, done) -> list[Log]:
    """Per-case chain logs (as ``flexsim run`` writes them) from the batch's records."""
    from flexsim.simulate import Trajectory
    from flexsim.simulate_chain import chain_log, run_chain_batch

    n, nr = batch.model.n, batch.rigid_model.n
    x0r = np.zeros((batch.size, 2 * nr + 1))
    x0r[:, :nr] = batch.x0[:, :nr]
    x0r[:, nr:2 * nr] = batch.x0[:, n:n + nr]
    with np.errstate(all="ignore"):
        rigid = run_chain_batch(batch.rigid_model, batch.torque, x0r, batch.dt, batch.n_steps,
                                batch.record_every)
    logs = []
    for j, s in enumerate(batch.systems or ()):
        r = int(done[j]) // batch.record_every + 1 if done[j] < batch.n_steps else len(t_rec)
        traj = Trajectory(t_rec[:r], np.ascontiguousarray(hist[:r, :, j])[:, None, :],
                          hist_tau[:r, j:j + 1], int(done[j]))
        rig = Trajectory(rigid.t[:r], rigid.X[:r, j:j + 1], rigid.torque[:r, j:j + 1],
                         int(done[j]))
        with np.errstate(all="ignore"):
            logs.append(chain_log(s, traj, rig))
    return logs


# ----------------------------------------------------------- closed loops, prescribed ---

def _slice_records(obj: Any, j: int) -> Any:
    """Case j (kept as a batch of one) of a record dataclass whose arrays are (R, B, ...)."""
    import dataclasses

    if isinstance(obj, np.ndarray):
        return obj[:, j:j + 1] if obj.ndim >= 2 else obj
    if dataclasses.is_dataclass(obj):
        return replace(obj, **{f.name: _slice_records(getattr(obj, f.name), j)
                               for f in dataclasses.fields(obj)
                               if f.name not in ("t", "n_done")})
    return obj


def _log_metrics(log: Log, kind: str, lengths: np.ndarray) -> dict[str, float]:
    """The sweep columns of one run reduced from its log (closed loops, prescribed motion, the
    exact engine), from the same summary ``flexsim run`` prints (``flexsim.system``).

    One-coordinate runs fill the single-link columns; runs with several coordinates (chains)
    leave those NaN, as chain batches do, and fill the per-coordinate and per-link columns.
    """
    from flexsim.simulate import residual_elastic_energy
    from flexsim.system import kind_by_name

    t = log["time"]
    s = kind_by_name(kind).summary(log)
    T = log.attrs.get("maneuver_time")
    i = int(np.argmin(np.abs(t - T))) if T is not None and t[-1] >= T else None
    out = {k: float("nan") for k in METRICS if k not in FLAGS}
    tip = np.abs(log["tip_deflection"])
    tip_out = np.abs(log.data.get("tip_deflection_out", np.zeros_like(tip)))
    out["tip_deflection_ratio"] = float(np.max(np.maximum(tip, tip_out).max(axis=0) / lengths))
    out["max_abs_tip_deflection_m"] = float(np.max(tip))
    out["max_abs_torque_Nm"] = s["max_abs_torque_Nm"]
    out["work_end_J"] = float(log["energy/work"][-1])
    out["residual_elastic_energy_J"] = residual_elastic_energy(log)
    if i is not None:
        out["maneuver_time_s"] = float(t[i])
        out["work_at_T_J"] = float(log["energy/work"][i])
    if "tracking_error" in log.data:
        out["max_abs_tracking_error_rad"] = s["max_abs_tracking_error_rad"]
        out["rms_tracking_error_rad"] = s["rms_tracking_error_rad"]
    th = log["theta"]
    ref = log.data.get("reference/theta")
    target = (ref[-1] if ref is not None
              else np.asarray(log.attrs.get("theta_final", np.nan), float).reshape(-1))
    if th.shape[1] == 1:
        out["theta_final_rad"] = float(target[0]) if target.size else float("nan")
        if i is not None:
            out["theta_at_T_rad"] = float(th[i, 0])
            if ref is not None:
                out["theta_error_at_T_rad"] = float(th[i, 0] - ref[i, 0])
        out["theta_end_rad"] = float(th[-1, 0])
        out["theta_error_end_rad"] = float(th[-1, 0]) - out["theta_final_rad"]
        return out
    names = str(log.attrs.get("coordinates", "")).split(",")
    target = np.broadcast_to(target, (th.shape[1],)) if target.size in (1, th.shape[1]) \
        else np.full(th.shape[1], np.nan)
    for c, name in enumerate(names[:th.shape[1]]):
        out[f"{name}_final_rad"] = float(target[c])
        if i is not None:
            out[f"{name}_at_T_rad"] = float(th[i, c])
            out[f"{name}_error_at_T_rad"] = float(th[i, c] - target[c])
        out[f"{name}_end_rad"] = float(th[-1, c])
        out[f"{name}_error_end_rad"] = float(th[-1, c] - target[c])
        if c < log["torque"].shape[1]:
            out[f"max_abs_torque_{name}_Nm"] = float(np.max(np.abs(log["torque"][:, c])))
    for j in range(tip.shape[1]):
        out[f"max_abs_tip_deflection_link{j + 1}_m"] = float(np.max(tip[:, j]))
        if np.any(tip_out[:, j]):
            out[f"max_abs_tip_deflection_out_link{j + 1}_m"] = float(np.max(tip_out[:, j]))
    return out


def _run_group(batch: GroupBatch) -> list[tuple[Log, int, bool]]:
    """(log, steps done, finished) per case of a batch run with its own driver: closed loops
    of one controller batched along the case axis (the one closed-loop driver,
    ``flexsim.closed_loop_chain.run_chain_closed_loop``), every other kind case by case; every
    case's log goes through ``flexsim.system.run_system`` (what ``flexsim run`` does: monitors,
    divergence policy)."""
    from flexsim.system import Built, kind_by_name, run_system

    kind = kind_by_name(batch.kind)
    out: list[tuple[Log, int, bool]] = []
    if batch.kind != "closed-loop":
        for system in batch.systems:
            res = run_system(Built(kind, system))
            dt = float(res.log.attrs["dt"])
            n = int(round(res.log["time"][-1] / dt))
            out.append((res.log, n, res.diverged is None))
        return out
    from flexsim.closed_loop_chain import finish_log, run_chain_closed_loop

    cl0 = batch.systems[0]
    x0 = np.concatenate([cl.plant_system.x0 for cl in batch.systems])
    res = run_chain_closed_loop(cl0, x0, cl0.n_steps, cl0.record_every)
    stopped = res.traj.n_done < cl0.n_steps
    if stopped and batch.size > 1:  # the driver stops the whole batch
        for j in range(batch.size):
            out += _run_group(GroupBatch(batch.case_ids[j:j + 1], batch.kind,
                                         batch.systems[j:j + 1], batch.keep))
        return out
    for j, cl in enumerate(batch.systems):
        one = _slice_records(res, j)
        ran = run_system(Built(replace(kind, simulate=lambda c, one=one: finish_log(c, one)), cl))
        ok = ran.diverged is None
        n = res.traj.n_done if ok or stopped else int(round(ran.log["time"][-1] / cl.dt))
        out.append((ran.log, n, ok))
    return out


def run_group_task(batch: GroupBatch) -> BatchResult:
    """Closed loops (``flexsim.closed_loop_chain.run_chain_closed_loop`` on the cases of one
    controller), prescribed motion and the exact engine (one case at a time); metrics from the
    per-case logs, so they are the single-case run's by construction."""
    t_start = time.perf_counter()
    runs = _run_group(batch)
    B = batch.size
    m = {k: np.full(B, np.nan) for k in METRICS if k not in FLAGS}
    bad = np.zeros(B, bool)
    logs = []
    steps = 0
    for j, ((log, n_done, ok), sys_) in enumerate(zip(runs, batch.systems)):
        plant = _plant(Case(-1, sys_, batch.kind))
        steps += n_done
        lengths = np.array([L.length for L in plant.scenario.spec.links])
        if not ok:
            bad[j] = True
            m["diverged_at_s"][j] = n_done * plant.dt
            try:  # a diverged case keeps its inputs (targets, maneuver time), as batches do
                with np.errstate(all="ignore"):
                    known = _log_metrics(log, batch.kind, lengths)
            except Exception:  # a partial log too short or broken to reduce
                known = {}
            inputs = ("maneuver_time_s",) if "reference/theta" in log.data else None
            for k, v in known.items():  # (a closed loop's reference is cut with its log)
                if (k in inputs) if inputs else (k.endswith("_final_rad")
                                                 or k == "maneuver_time_s"):
                    m.setdefault(k, np.full(B, np.nan))[j] = v
        else:
            for k, v in _log_metrics(log, batch.kind, lengths).items():
                m.setdefault(k, np.full(B, np.nan))[j] = v
        logs.append(log)
    m["diverged"] = bad
    m["small_motion_violated"] = ~bad & (m["tip_deflection_ratio"] > SMALL_MOTION_LIMIT)
    return BatchResult(batch.case_ids, m, logs if batch.keep else None,
                       time.perf_counter() - t_start, steps)


# ------------------------------------------------------------------------------ output ---

class SummaryStore:
    """All rows of a sweep (NaN until done) and their atomic writing to summary.h5/.csv."""

    def __init__(self, sweep: SweepDef, out_dir: Path) -> None:
        self.sweep = sweep
        self.dir = out_dir
        n = len(sweep.cases)
        self.done = np.zeros(n, bool)
        self.metrics = {k: np.full(n, np.nan) for k in METRICS}
        for k in FLAGS:
            self.metrics[k] = np.zeros(n, bool)
        self._labels: dict[int, tuple[Any, ...]] = {}     # case -> its varied values' labels
        self._csv_keys: tuple[str, ...] | None = None     # the metric columns of _csv_rows
        self._csv_rows: dict[int, tuple[bytes, str]] = {}  # case -> (its values, CSV line)

    @property
    def h5_path(self) -> Path:
        return self.dir / "summary.h5"

    def _column(self, k: str) -> np.ndarray:
        """The column of metric k, created (NaN) on first sight (chain columns)."""
        if k not in self.metrics:
            self.metrics[k] = np.full(len(self.sweep.cases), np.nan)
        return self.metrics[k]

    def add(self, res: BatchResult) -> None:
        for k, v in res.metrics.items():
            self._column(k)[res.case_ids] = v
        self.done[res.case_ids] = True

    def load(self) -> None:
        """Take the finished rows of an existing summary.h5 (for --resume).

        A summary of another sweep, of the same sweep with edited input files, or a malformed
        or unreadable one raises ``ScenarioError("--resume", one line)``."""
        import h5py

        path = self.h5_path
        if not os.path.lexists(path):
            return
        n = len(self.sweep.cases)

        def malformed(why: str) -> ScenarioError:
            return ScenarioError("--resume", f"{path} is malformed ({why}); remove it or run "
                                             "with --overwrite instead of --resume")

        try:
            with h5py.File(path, "r") as fh:
                sid = _attr_text(fh.attrs.get("sweep_id"))
                if sid != self.sweep.sweep_id:
                    raise ScenarioError("--resume", self._mismatch(path, sid, fh))
                g = fh.get("cases")
                ds = g.get("case") if isinstance(g, h5py.Group) else None
                if not isinstance(ds, h5py.Dataset):
                    raise malformed("no cases/case table")
                ids = np.asarray(ds[()])
                if (ids.ndim != 1 or ids.dtype.kind not in "iu"
                        or (ids.size and (ids.min() < 0 or ids.max() >= n))
                        or np.unique(ids).size != ids.size):
                    raise malformed(f"cases/case is not a list of distinct case indices < {n}")
                cols: dict[str, np.ndarray] = {}
                for k, d in g.items():
                    if is_metric(k) and isinstance(d, h5py.Dataset):
                        v = np.asarray(d[()])
                        if v.shape != ids.shape or v.dtype.kind not in "biuf":
                            raise malformed(f"column cases/{k} does not match cases/case")
                        cols[canonical_metric(k)] = v
        except ScenarioError:
            raise
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
            raise ScenarioError("--resume", f"cannot read {path}: {_one_line(exc)}") from None
        for k, v in cols.items():
            self._column(k)[ids] = v
        self.done[ids] = True

    def _mismatch(self, path: Path, sid: str | None, fh: Any) -> str:
        """Why a summary's identity differs: edited input files, or another sweep."""
        try:
            old = json.loads(_attr_text(fh.attrs.get("input_files")) or "{}")
        except ValueError:
            old = {}
        new = self.sweep.input_files
        if isinstance(old, dict) and (old or new) and _sweep_hash(self.sweep, old) == sid:
            changed = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            return (f"inputs changed since {path} was written: {', '.join(changed)}; restore "
                    "them, or run without --resume (--overwrite) to start the sweep again")
        return (f"{path} holds a different sweep (other base scenario or cases); use another "
                "--out, or --overwrite to replace it")

    def _columns(self) -> tuple[np.ndarray, list[tuple[str, list]], dict[str, np.ndarray]]:
        ids = np.flatnonzero(self.done)
        cache = self._labels
        labels = []
        for i in ids.tolist():
            lab = cache.get(i)
            if lab is None:
                lab = cache[i] = self.sweep.labels(i)
            labels.append(lab)
        varied = [(k, [lab[j] for lab in labels]) for j, k in enumerate(self.sweep.keys)]
        return ids, varied, {k: v[ids] for k, v in self.metrics.items()}

    def _csv_lines(self, ids: np.ndarray, varied: list[tuple[str, list]],
                   metrics: dict[str, np.ndarray]) -> list[str]:
        """The CSV line of every row ``ids`` (``write``'s format), each formatted once: a row
        keeps its text while its values (compared bit for bit) and the set of columns stay the
        same, so the periodic rewrites of a long sweep format only the rows new since the last
        one (the final table is written in bulk, not re-formatted whole)."""
        keys = tuple(metrics)
        if keys != self._csv_keys:
            self._csv_keys, self._csv_rows = keys, {}
        n = len(ids)
        vals = (np.column_stack([np.asarray(metrics[k], float) for k in keys]) if keys
                else np.zeros((n, 0)))
        raw = [bytes(b) for b in np.ascontiguousarray(vals)] if n else []
        cache = self._csv_rows
        id_list = ids.tolist()
        new = [r for r, i in enumerate(id_list)
               if (c := cache.get(i)) is None or c[0] != raw[r]]
        if new:
            sel = np.array(new, dtype=np.intp)
            cols: list[list] = [[_csv_value(vals_k[r]) for r in new] for _, vals_k in varied]
            for k in keys:
                col = metrics[k][sel]
                if k in FLAGS:
                    cols.append([bool(v) for v in col.tolist()])
                else:
                    cols.append([repr(float(f"{v:.12g}"))
                                 for v in np.asarray(col, float).tolist()])
            buf = io.StringIO()
            w = csv.writer(buf)
            for j, row in enumerate(zip(*cols)) if cols else enumerate([()] * len(new)):
                buf.seek(0)
                buf.truncate()
                w.writerow([id_list[new[j]], *row])
                cache[id_list[new[j]]] = (raw[new[j]], buf.getvalue())
        return [cache[i][1] for i in id_list]

    @cached_property
    def _definition_text(self) -> str:
        return _definition(self.sweep)

    def write(self) -> None:
        """Rewrite summary.h5 and summary.csv atomically with every finished case
        (``flexsim.outputs.atomic_write``: Ctrl-C during a write keeps the previous table).

        summary.h5 keeps full precision and the sweep's definition (dataset ``definition``,
        for ``--resume`` without ``--vary``); summary.csv writes numbers to 12 significant
        digits (0.45, not 0.44999999999999996: ``_csv_value``) and the varied columns with
        their units (``input.maneuver_time [s]``, ``flexsim.plots.key_unit``)."""
        import h5py

        ids, varied, metrics = self._columns()

        def write_h5(tmp: Path) -> None:
            with h5py.File(tmp, "w") as fh:
                fh.attrs["scenario"] = self.sweep.base_text
                fh.attrs["sweep_id"] = self.sweep.sweep_id
                if self.sweep.input_files:
                    fh.attrs["input_files"] = json.dumps(self.sweep.input_files,
                                                         sort_keys=True)
                fh.attrs["varied"] = json.dumps(list(self.sweep.keys))
                fh.attrs["mode"] = self.sweep.mode
                fh.create_dataset("definition", data=self._definition_text,
                                  dtype=h5py.string_dtype())
                fh.attrs["n_cases"] = len(self.sweep.cases)
                fh.attrs["n_done"] = len(ids)
                fh.attrs["complete"] = bool(self.done.all())
                g = fh.create_group("cases")
                g.create_dataset("case", data=ids)
                for k, vals in varied:
                    if all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           for v in vals):
                        ds = g.create_dataset(f"varied/{k}", data=np.array(vals, float))
                    else:
                        ds = g.create_dataset(f"varied/{k}", data=[str(v) for v in vals],
                                              dtype=h5py.string_dtype())
                    ds.attrs["key"] = k
                for k, v in metrics.items():
                    ds = g.create_dataset(k, data=v)
                    ds.attrs["units"] = metric_unit(k) or ""

        atomic_write(self.h5_path, write_h5)
        from flexsim.metrics import axis_label, key_unit

        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["case", *[axis_label(k, key_unit(k)) for k in self.sweep.keys], *metrics])
        text = buf.getvalue() + "".join(self._csv_lines(ids, varied, metrics))
        atomic_write(self.dir / "summary.csv",
                     lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _csv_value(v: Any) -> Any:
    """A table value as summary.csv writes it: floats rounded to 12 significant digits and
    written as the shortest text that reads back as that (repr), other values unchanged."""
    if isinstance(v, (float, np.floating)) and not isinstance(v, bool):
        return repr(float(f"{float(v):.12g}"))
    return v


def _attr_text(v: Any) -> str | None:
    return v.decode() if isinstance(v, bytes) else (None if v is None else str(v))


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else exc.__class__.__name__


def read_summary(path: str | Path) -> dict[str, np.ndarray]:
    """summary.h5 -> columns: ``case``, every varied key, every metric.

    A missing, unreadable or malformed file raises ``ScenarioError("SUMMARY", one line)``."""
    import h5py

    out: dict[str, np.ndarray] = {}
    try:
        with h5py.File(path, "r") as fh:
            g = fh["cases"]
            out["case"] = g["case"][()]
            for k in json.loads(_attr_text(fh.attrs["varied"]) or "[]"):
                v = g[f"varied/{k}"][()]
                out[k] = v.astype(str) if v.dtype.kind in "OS" else v
            for k, ds in g.items():
                if is_metric(k) and not isinstance(ds, h5py.Group):
                    out[canonical_metric(k)] = ds[()]
    except (OSError, KeyError, ValueError, TypeError, AttributeError) as exc:
        raise ScenarioError("SUMMARY", f"{path} is not a readable flexsim sweep summary: "
                                       f"{_one_line(exc)}") from None
    return out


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
        from flexsim.model.single_link import compiled_kernel

        kernel = compiled_kernel()
        if kernel is not None:
            kernel.warm_up()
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
    try:
        ex = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                 initializer=_worker_init, initargs=(os.getpid(),))
        try:
            for _ in range(workers):         # each submit spawns a worker while none is idle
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


def _stop_pool(ex: Any, futs: list) -> None:
    """Stop a pool at once (error, Ctrl-C, closed early): cancel, terminate, join."""
    for fu in futs:
        fu.cancel()
    procs = list((getattr(ex, "_processes", None) or {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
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


@contextmanager
def _numba_threads(workers: int) -> Iterator[None]:
    """In-process batches use at most ``workers`` of numba's threads (``--workers 1``: one
    core), restored after; nothing without the compiled kernel."""
    from flexsim.model.single_link import compiled_kernel

    if compiled_kernel() is None:
        yield
        return
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(workers, numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _batches_local(batches: list[Batch], workers: int, pool: Any = None
                   ) -> Iterator[BatchResult]:
    """The batches' results as they finish: in this process (one worker or one batch) or in
    a pool of ``workers`` processes (``pool``: one started already, ``_start_pool``; this
    generator shuts it down)."""
    if pool is None and (workers <= 1 or len(batches) <= 1):
        with _numba_threads(workers):
            for b in batches:
                yield run_batch_task(b)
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
            ex = _start_pool(workers)
        futs = [ex.submit(run_batch_task, b) for b in batches]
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


def _batches_dask(batches: list[Batch], address: str, workers: int) -> Iterator[BatchResult]:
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
                                              f"{_one_line(exc)}") from None
    except BaseException:
        if cluster is not None:
            cluster.close()
        raise
    return _dask_results(client, cluster, batches)


def _dask_results(client: Any, cluster: Any, batches: list[Batch]) -> Iterator[BatchResult]:
    from dask.distributed import as_completed

    try:
        try:
            futs = [client.submit(run_batch_task, b, pure=False) for b in batches]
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
              overwrite: bool = False, verify: float | None = None) -> SweepReport:
    """Plan, run (locally, in processes or on Dask) and write a sweep; see the module doc.

    ``progress(n_new, case_steps)`` is called after each batch; ``on_start(n_total, n_done)``
    once before the first batch runs.  The folder is locked while the sweep runs; one that
    holds a summary.h5 is refused unless ``resume`` (continue it) or ``overwrite`` (replace
    it, once the first new case finished); a folder this call created is removed again if it
    fails before writing anything.  Ctrl-C raises ``SweepInterrupted`` (a KeyboardInterrupt)
    saying how many cases summary.h5 holds.  Guarantees: ``flexsim.outputs``.
    ``verify``: a tolerance; every case is also run on the exact engine and compared
    (``flexsim.verify``), adding the columns ``verify_*`` (one case at a time, in this process).
    """
    out = Path(out_dir)
    workers = workers if workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise ScenarioError("--workers", f"must be >= 1, got {workers}")
    if resume and overwrite:
        raise ScenarioError("--overwrite", "give either --resume or --overwrite, not both")
    _check_sweep_folder(sweep, out, keep_histories)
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


def _check_sweep_folder(sweep: SweepDef, out: Path, keep_histories: bool) -> None:
    """Refuse a sweep folder before anything is made: not a folder, under /proc, /sys, /dev,
    unwritable, or tables that cannot be written (a link, a folder, an input of the sweep)."""
    if os.path.lexists(out) and not os.path.isdir(out):
        raise ScenarioError("--out", f"{out} exists and is not a folder")
    check_target(out / "summary.h5")
    inputs = [sweep.base_dir / f for f in sweep.input_files]
    check_output(out / "summary.h5", inputs, (".h5",))
    check_output(out / "summary.csv", inputs, (".csv",))
    hist = out / "histories"
    if keep_histories and os.path.lexists(hist) and (os.path.islink(hist)
                                                      or not os.path.isdir(hist)):
        raise ScenarioError("--out", f"{hist} exists and is not a folder")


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
            if _attr_text(fh.attrs.get("sweep_id")) != sweep.sweep_id:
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


def _clear_sweep_files(out: Path) -> None:
    """--overwrite: remove what an earlier sweep wrote in ``out`` (its tables, histories and
    plots, recognised by name) before the new sweep writes its own."""
    import h5py

    keys: list[str] = []
    try:
        with h5py.File(out / "summary.h5", "r") as fh:
            keys = [str(k) for k in json.loads(_attr_text(fh.attrs.get("varied")) or "[]")]
    except (OSError, ValueError, TypeError):
        pass
    doomed = [out / "summary.h5", out / "summary.csv"]
    hist = out / "histories"
    if os.path.isdir(hist) and not os.path.islink(hist):
        doomed += [p for p in hist.glob("case_*.h5") if re.fullmatch(r"case_\d+\.h5", p.name)]
    for p in out.glob("heatmap_*.png"):
        if is_metric(p.name[len("heatmap_"):-len(".png")]):
            doomed.append(p)
    for k in keys:
        tail = f"_vs_{k}.png".replace("/", "_")
        for p in out.glob("*.png"):
            if p.name.endswith(tail) and is_metric(p.name[:-len(tail)]):
                doomed.append(p)
    for p in doomed:
        try:
            if os.path.islink(p) or os.path.isfile(p):
                os.unlink(p)
        except OSError:
            pass
    try:
        os.rmdir(hist)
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
    bs = batch_size or sweep.batch_size or (HISTORY_BATCH if keep_histories else DEFAULT_BATCH)
    if keep_histories:
        bs = min(bs, HISTORY_BATCH)
    # more cases than one batch holds: at least two batches, so a local pool will run them;
    # it starts now and its workers load the kernel while this process plans the cases
    pool = _start_pool(workers) if not dask and workers > 1 and len(todo) > bs else None
    try:
        cases = plan_cases(sweep, todo, keep_text=keep_histories)
        warnings = _warnings(cases)
        batches = make_batches(cases, bs, keep_histories)
    except BaseException:
        if pool is not None:
            _stop_pool(pool, [])
        raise
    t_plan = time.perf_counter() - t0
    it = (_batches_dask(batches, dask, workers) if dask
          else _batches_local(batches, workers, pool))
    if on_start:
        try:
            on_start(len(sweep.cases), int(store.done.sum()))
        except BaseException:
            if pool is not None:             # (the iterator, not started, would not stop it)
                _stop_pool(pool, [])
            raise
    hist_dir = out / "histories"
    t1 = time.perf_counter()
    steps = 0
    integ = 0.0
    last_write = -math.inf
    cleared = not overwrite

    def final_write() -> int:
        if store.done.any():
            store.write()
        return int(store.done.sum())

    try:
        for res in it:
            if not cleared:                  # --overwrite: the old sweep goes now
                _clear_sweep_files(out)
                cleared = True
            store.add(res)
            if verify is not None:
                for k, col in _verify_rows(sweep, res.case_ids, verify).items():
                    store._column(k)[res.case_ids] = col
            steps += res.case_steps
            integ += res.seconds
            if res.logs:
                from flexsim.log import write_log

                for cid, log in zip(res.case_ids, res.logs):
                    write_log(log, hist_dir / f"case_{int(cid):06d}.h5")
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
    plot_paths = plot_sweep(out, sweep, store) if plots else []
    done = store.done
    return SweepReport(
        len(sweep.cases), len(todo), len(batches), t_plan, t_run, steps, integ,
        int(store.metrics["diverged"][done].sum()),
        int(store.metrics["small_motion_violated"][done].sum()), warnings, plot_paths, out)


def _verify_rows(sweep: SweepDef, ids: np.ndarray, tolerance: float) -> dict[str, np.ndarray]:
    """``flexsim.verify`` of the cases ``ids`` (modal against exact): the ``verify_*`` columns."""
    from flexsim.verify import VERIFY_COLUMNS, verify_columns, verify_scenarios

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


def _warnings(cases: list[Case]) -> list[str]:
    if not cases:
        return []
    out: dict[str, int] = {}
    for c in cases:
        for w in c.system.warnings:
            w = w.split(":")[0] + ": " + ("switching time not a multiple of dt; RK4 loses "
                                          "accuracy in that step" if "switching" in w
                                          else w.split(":", 1)[-1].strip())
            out[w] = out.get(w, 0) + 1
    return [f"{w} ({n} of {len(cases)} cases)" for w, n in out.items()]


# ------------------------------------------------------------------------------- plots ---

def _first_period(sweep: SweepDef) -> float | None:
    """T₁ = 2π/ω₁ of the base link, when the link itself is not varied."""
    if any(k.startswith("links") for k in sweep.keys):
        return None
    try:
        sc: Scenario = validate(copy.deepcopy(sweep.base), sweep.base_dir, sweep.name,
                                allow_outside=sweep.allow_outside)
        system = build(sc)
    except ScenarioError:
        return None
    if not isinstance(system, System) or not system.modes.n:
        return None
    return float(2 * np.pi / system.modes.omega[0])


def plot_sweep(out_dir: Path, sweep: SweepDef, store: SummaryStore) -> list[Path]:
    """Metric against one varied key (lines, or bars for a categorical key), or a heatmap for a
    two-key grid (``flexsim.plots.sweep_figures``: units on the axes, diverged and small-motion
    cases marked, T₁ on a maneuver-time axis); PNG paths."""
    from flexsim.plots import save_figure, sweep_figures

    T1 = _first_period(sweep) if "input.maneuver_time" in sweep.keys else None
    return [save_figure(fig, out_dir / name) for name, fig in sweep_figures(sweep, store, T1)]
