"""The summary store of a sweep: every row (NaN until its case is done), written atomically to
summary.h5 (full precision, the sweep's definition for ``--resume``) and summary.csv, read back
for ``--resume`` (``SummaryStore.load``) and by ``read_summary``.  The columns: the metrics of
``flexsim.sweep.kernel``."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.results.logcheck import numeric_dataset
from flexsim.results.metrics import FLAGS, METRICS, canonical_metric, is_metric, metric_unit
from flexsim.results.outputs import atomic_write, check_regular_input, csv_text
from flexsim.sweep.spec import SweepDef, attr_text, one_line, sweep_definition, sweep_hash

if TYPE_CHECKING:
    from flexsim.sweep.kernel import BatchResult

# ------------------------------------------------------------------------------ output ---

#: how a sweep's ``estimates`` setting reads in a message
_ESTIMATES = {None: "with estimates of the open-loop cases",
              True: "with estimates of every case (the default)",
              False: "without estimates (--no-estimates)"}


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

    def column(self, k: str) -> np.ndarray:
        """The column of metric k, created (NaN) on first sight (chain columns)."""
        if k not in self.metrics:
            self.metrics[k] = np.full(len(self.sweep.cases), np.nan)
        return self.metrics[k]

    _column = column   # the old private name (tests/test_sweep.py uses it)

    def add(self, res: BatchResult) -> None:
        for k, v in res.metrics.items():
            self.column(k)[res.case_ids] = v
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

        check_regular_input(path, "--resume")      # a FIFO is never opened
        try:
            with h5py.File(path, "r") as fh:
                sid = attr_text(fh.attrs.get("sweep_id"))
                if sid != self.sweep.sweep_id:
                    raise ScenarioError("--resume", self._mismatch(path, sid, fh))
                g = fh.get("cases")
                ds = g.get("case") if isinstance(g, h5py.Group) else None
                if not isinstance(ds, h5py.Dataset):
                    raise malformed("no cases/case table")
                if ds.ndim != 1 or ds.shape[0] > n or not numeric_dataset(ds):
                    raise malformed(f"cases/case is not a list of at most {n} case indices")
                ids = np.asarray(ds[()])
                if (ids.ndim != 1 or ids.dtype.kind not in "iu"
                        or (ids.size and (ids.min() < 0 or ids.max() >= n))
                        or np.unique(ids).size != ids.size):
                    raise malformed(f"cases/case is not a list of distinct case indices < {n}")
                cols: dict[str, np.ndarray] = {}
                for k, d in g.items():
                    if is_metric(k) and isinstance(d, h5py.Dataset):
                        if d.shape != ids.shape or not numeric_dataset(d):  # before reading
                            raise malformed(f"column cases/{k} does not match cases/case")
                        v = np.asarray(d[()])
                        if v.shape != ids.shape or v.dtype.kind not in "biuf":
                            raise malformed(f"column cases/{k} does not match cases/case")
                        cols[canonical_metric(k)] = v
        except ScenarioError:
            raise
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
            raise ScenarioError("--resume", f"cannot read {path}: {one_line(exc)}") from None
        for k, v in cols.items():
            self.column(k)[ids] = v
        self.done[ids] = True

    def _mismatch(self, path: Path, sid: str | None, fh: Any) -> str:
        """Why a summary's identity differs: edited input files, or another sweep."""
        try:
            old = json.loads(attr_text(fh.attrs.get("input_files")) or "{}")
        except ValueError:
            old = {}
        new = self.sweep.input_files
        verify = fh.attrs.get("verify_tolerance")
        verify = None if verify is None or float(verify) < 0 else float(verify)
        if verify != self.sweep.verify:
            was = "without --verify" if verify is None else f"with --verify (tolerance {verify:g})"
            now = ("without --verify" if self.sweep.verify is None
                   else f"with --verify (tolerance {self.sweep.verify:g})")
            return (f"{path} was written {was}, this run is {now}; give the same --verify "
                    "options, or --overwrite to start again")
        digest = attr_text(fh.attrs.get("scenario_sha256"))
        if digest is not None and digest != self.sweep.source_digest:
            return (f"the scenario file changed since {path} was written; restore it, or run "
                    "with --overwrite to start the sweep again")
        files = new if isinstance(new, dict) else {}
        for alt in (None, True, False):      # written with other --estimates options (issue 23)
            if alt is not self.sweep.estimates and sweep_hash(
                    dataclasses.replace(self.sweep, estimates=alt), files) == sid:
                return (f"{path} was written {_ESTIMATES[alt]}, this run is "
                        f"{_ESTIMATES[self.sweep.estimates]}; give the same option, or "
                        "--overwrite to start again")
        if isinstance(old, dict) and (old or new) and sweep_hash(self.sweep, old) == sid:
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
        return sweep_definition(self.sweep)

    def write(self) -> None:
        """Rewrite summary.h5 and summary.csv atomically with every finished case
        (``flexsim.results.outputs.atomic_write``: Ctrl-C during a write keeps the previous table).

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
                if self.sweep.source_digest is not None:
                    fh.attrs["scenario_sha256"] = self.sweep.source_digest
                fh.attrs["verify_tolerance"] = (-1.0 if self.sweep.verify is None
                                                else float(self.sweep.verify))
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
        from flexsim.results.metrics import axis_label, key_unit

        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["case", *[csv_text(axis_label(k, key_unit(k))) for k in self.sweep.keys],
                    *metrics])
        text = buf.getvalue() + "".join(self._csv_lines(ids, varied, metrics))
        atomic_write(self.dir / "summary.csv",
                     lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _csv_value(v: Any) -> Any:
    """A table value as summary.csv writes it: floats rounded to 12 significant digits and
    written as the shortest text that reads back as that (repr), other values unchanged."""
    if isinstance(v, (float, np.floating)) and not isinstance(v, bool):
        return repr(float(f"{float(v):.12g}"))
    if isinstance(v, str):
        return csv_text(v)
    return v


def read_summary(path: str | Path) -> dict[str, np.ndarray]:
    """summary.h5 -> columns: ``case``, every varied key, every metric.

    A missing, unreadable or malformed file raises ``ScenarioError("SUMMARY", one line)``."""
    import h5py

    out: dict[str, np.ndarray] = {}
    try:
        with h5py.File(path, "r") as fh:
            g = fh["cases"]
            out["case"] = g["case"][()]
            for k in json.loads(attr_text(fh.attrs["varied"]) or "[]"):
                v = g[f"varied/{k}"][()]
                out[k] = v.astype(str) if v.dtype.kind in "OS" else v
            for k, ds in g.items():
                if is_metric(k) and not isinstance(ds, h5py.Group):
                    out[canonical_metric(k)] = ds[()]
    except (OSError, KeyError, ValueError, TypeError, AttributeError) as exc:
        raise ScenarioError("SUMMARY", f"{path} is not a readable flexsim sweep summary: "
                                       f"{one_line(exc)}") from None
    return out
