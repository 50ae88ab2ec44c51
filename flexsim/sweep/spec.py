"""The definition of a sweep: value specs, the study (``SweepDef``), its identity and the copy of
it stored in summary.h5 (``--resume`` without ``--vary``).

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
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flexsim.errors import ScenarioError
from flexsim.errors import one_line as one_line_text
from flexsim.results.metrics import METRICS, REPLACED_METRICS, canonical_metric, is_metric
from flexsim.results.outputs import (
    check_case_count,
    check_regular_input,
    check_value_size,
    file_digest,
    table_files,
)
from flexsim.scenario import (
    MAX_SCENARIO_BYTES,
    _read_yaml,
    apply_override,
    normalize_key,
    parse_override,
    parse_scalar,
)
from flexsim.scenario.bounds import check_seed
from flexsim.scenario.tables import MAX_TABLE_BYTES

DEFAULT_PLOTS = ("theta_error_at_T_rad", "max_abs_tip_deflection_m", "max_abs_torque_Nm",
                 "residual_vibration_energy_J")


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
    if not isinstance(item, str):
        raise ScenarioError("--vary", f"expected a KEY=SPEC string, got {type(item).__name__}")
    if "=" not in item:
        raise ScenarioError("--vary", f"expected KEY=SPEC, got {item!r}")
    key, _, spec = item.partition("=")
    return parse_spec(normalize_key(key, "--vary"), spec)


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
    #: the scenario file (an input no output may replace) and the sha256 of its bytes: part of
    #: the identity, so that ``--resume`` refuses an edited scenario file
    source: Path | None = None
    source_digest: str | None = None
    #: ``--verify``'s tolerance (None: no verification); part of the identity
    verify: float | None = None
    #: every case's own error estimates (issue 23): True (the default) every case, closed
    #: loops included, None the open-loop cases, False (``--no-estimates``) none (what they
    #: cost: ``run_sweep``'s docstring); part of the identity
    estimates: bool | None = True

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
        names = sorted(set(names))
        if not self.allow_outside:      # refused before the file is opened (issue #25)
            from flexsim.scenario.tables import inside_folder

            for n in names:
                if not inside_folder(n, self.base_dir):
                    raise ScenarioError("input.file", f"{one_line_text(n)} lies outside the "
                                        f"scenario's folder ({self.base_dir}); tables are read "
                                        "only from under it unless you pass --allow-outside")
        return {n: file_digest(self.base_dir / n, MAX_TABLE_BYTES) for n in names}

    @cached_property
    def sweep_id(self) -> str:
        """Hash of the base scenario, the case table and the bytes of every file the cases read
        (``input_files``): what ``--resume`` must match."""
        return sweep_hash(self, self.input_files)


def sweep_hash(sweep: SweepDef, files: dict[str, str]) -> str:
    """The identity of ``sweep`` had its input files the digests ``files`` (none: the hash of
    the scenario and cases alone, as summaries without table files have always carried)."""
    parts: list[Any] = [sweep.base_text, sweep.keys, sweep.cases]
    if files:
        parts.append(sorted(files.items()))
    if sweep.source_digest is not None:
        parts.append(["scenario file", sweep.source_digest])
    if sweep.verify is not None:
        parts.append(["verify", repr(float(sweep.verify))])
    if sweep.estimates is not False:       # False: as the summaries before issue 23 held
        parts.append(["estimates"] if sweep.estimates else ["estimates", "open loops"])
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
    cli_keys: set[str] = set()
    for item in vary:
        v = parse_vary(item)
        if v.key in cli_keys:
            raise ScenarioError("--vary", f"{v.key} is varied twice; give each key once")
        cli_keys.add(v.key)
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
    sw = _make_sweep(data, path.resolve().parent, str(data.get("name") or path.stem),
                     tuple(specs.values()), mode, samples, seed,
                     section.get("metrics", list(DEFAULT_PLOTS)), section.get("batch_size"),
                     allow_outside)
    return _with_source(sw, path)


def _with_source(sw: SweepDef, path: Path) -> SweepDef:
    """``sw`` knowing its scenario file and that file's digest (part of the identity)."""
    from dataclasses import replace

    return replace(sw, source=path, source_digest=file_digest(path, MAX_SCENARIO_BYTES))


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
        seed = check_seed(seed, "--seed")       # numpy's generator: 0 .. 2**64 - 1
        check_case_count(samples, n_cols, "--random")
        cases = _random_cases(vs, samples, seed)
    if isinstance(metrics, list):
        metrics = [canonical_metric(m) for m in metrics]
    if not isinstance(metrics, list) or any(not is_metric(m) for m in metrics):
        bad = [m for m in (metrics if isinstance(metrics, list) else [metrics])
               if not is_metric(m)]
        if isinstance(bad[0], str) and bad[0] in REPLACED_METRICS:
            raise ScenarioError("sweep.metrics", f"{bad[0]!r} is replaced by "
                                                 f"{REPLACED_METRICS[bad[0]]}")
        raise ScenarioError("sweep.metrics", f"unknown metric {bad[0]!r} (known: "
                                             f"{', '.join(METRICS)})")
    if bs is not None and (isinstance(bs, bool) or not isinstance(bs, int) or bs < 1):
        raise ScenarioError("sweep.batch_size", f"must be an integer >= 1, got {bs!r}")
    return SweepDef(data, base_dir, name, vs, mode,
                    tuple(tuple(c) for c in cases), tuple(metrics), bs,
                    seed if mode == "random" else None, allow_outside)


#: format of the sweep definition stored in summary.h5 (dataset ``definition``, JSON)
DEFINITION_FORMAT = 1


def sweep_definition(sweep: SweepDef) -> str:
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
    check_regular_input(h5, "--resume")           # a FIFO or a device is never opened
    try:
        with h5py.File(h5, "r") as fh:
            ds = fh.get("definition")
            text = attr_text(ds[()]) if isinstance(ds, h5py.Dataset) else None
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise ScenarioError("--resume", f"cannot read {h5}: {one_line(exc)}") from None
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
                                        f"{one_line(exc)}); give the sweep's --vary options "
                                        "again, or --overwrite") from None
    for item in overrides:
        apply_override(data, *parse_override(item))
    return _with_source(_make_sweep(data, path.resolve().parent,
                                    str(d.get("name") or path.stem), vs,
                                    str(d.get("mode", "grid")), d.get("samples"),
                                    d.get("seed", 0), d.get("metrics", list(DEFAULT_PLOTS)),
                                    d.get("batch_size"), allow_outside), path)


def default_out_dir(name: str) -> Path:
    """The default folder of a sweep: ``results/sweep-<name>`` (``results/<name>`` when the
    name already starts with "sweep": no ``sweep-sweep-...``); the name made file-safe."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "run"
    return Path("results") / (safe if safe.lower().startswith("sweep") else f"sweep-{safe}")


# ------------------------------------- summary.h5 text (also flexsim.sweep.store, .execute) ---

def attr_text(v: Any) -> str | None:
    """An HDF5 attribute or string value as text (bytes decoded; None stays None)."""
    return v.decode() if isinstance(v, bytes) else (None if v is None else str(v))


def one_line(exc: BaseException) -> str:
    """The first line of an exception's message (its class name when it has none)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else exc.__class__.__name__
