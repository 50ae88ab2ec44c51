"""Validation of HDF5 files read from disk (run logs, sweep summaries) before any data is read.

A file given to ``flexsim export``, ``plot``, ``animate``, ``flexsim.read_log`` or
``--resume`` may be crafted.  Before a byte of data is read:

* the path must be a regular file (a FIFO would block ``open``, a device never ends);
* no dataset may use HDF5 *external storage* (its bytes live in another file, any file on the
  machine: reading it would copy that file into flexsim's outputs) or be a *virtual dataset*
  (its data are mapped from other files);
* every dataset must hold plain numbers (integer, float or boolean; no compound, variable-length,
  string, reference or empty-shaped dataset), and strings are allowed only as small attributes;
* the datasets together must fit in memory: at most ``LOG_MEMORY_FRACTION`` of the available
  memory and ``MAX_LOG_ELEMENTS`` values (an unallocated 4e9-element dataset takes 24 kB on
  disk and 30 GiB once read);
* ``time`` must be a one-dimensional, non-empty, finite, non-decreasing float series, and (for
  a run log to draw) every other dataset must have one row per record, finite values, and the
  attribute ``n_links`` (chains) a whole number >= 1.

Each problem raises ``ScenarioError(key, one line)`` (exit status 2).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from flexsim.errors import ScenarioError, one_line
from flexsim.results.outputs import check_regular_input

LOG_MEMORY_FRACTION = 0.5
MAX_LOG_ELEMENTS = 500_000_000       # 4 GB of float64
MAX_ATTR_CHARS = 4 << 20             # a text attribute (the scenario's YAML): 4 MiB


def numeric_dataset(ds: Any) -> bool:
    """Whether an h5py dataset holds plain numbers (b, i, u, f; not compound, variable-length,
    string or reference; not ``Empty``) in ordinary (contiguous or chunked) storage."""
    dt = ds.dtype
    if dt.kind not in "biuf" or dt.fields is not None or dt.metadata:
        return False
    if ds.shape is None:            # h5py.Empty
        return False
    return not storage_problem(ds)


def storage_problem(ds: Any) -> str | None:
    """Why an h5py dataset's data do not live in its own file, or None."""
    try:
        if ds.is_virtual:
            return "a virtual dataset (its data are mapped from other files)"
    except (AttributeError, RuntimeError):      # pragma: no cover - old HDF5
        pass
    if ds.external:
        return "stored in external files (HDF5 external storage)"
    return None


def _datasets(fh: Any, key: str, path: Path) -> dict[str, Any]:
    import h5py

    found: dict[str, Any] = {}
    bad: list[str] = []

    def visit(name: str, obj: Any) -> None:
        if isinstance(obj, h5py.Dataset):
            found[name] = obj
        elif not isinstance(obj, h5py.Group):
            bad.append(name)

    fh.visititems(visit)
    if bad:
        raise ScenarioError(key, f"{path}: {one_line(bad[0])} is neither a group nor a dataset")
    return found


def check_datasets(fh: Any, path: Path, key: str = "LOG") -> dict[str, Any]:
    """Refuse external, virtual, non-numeric or oversized datasets of an open h5py file; returns
    its datasets by path (not read)."""
    from flexsim.results.outputs import available_memory

    found = _datasets(fh, key, path)
    total_elems, total_bytes = 0, 0
    for name, ds in found.items():
        why = storage_problem(ds)
        if why:
            raise ScenarioError(key, f"{path}: dataset {one_line(name)} is {why}; flexsim "
                                     "reads only data stored in the file itself")
        if not numeric_dataset(ds):
            raise ScenarioError(key, f"{path}: dataset {one_line(name)} does not hold plain "
                                     f"numbers (dtype {one_line(ds.dtype)}); not a flexsim file")
        total_elems += int(ds.size)
        total_bytes += int(ds.size) * 8          # read as float64
    avail = available_memory()
    room = LOG_MEMORY_FRACTION * avail if avail is not None else float("inf")
    if total_elems > MAX_LOG_ELEMENTS or total_bytes > room:
        raise ScenarioError(key, f"{path}: its datasets hold {total_elems:.3g} values "
                                 f"({total_bytes / 2**20:.3g} MiB as numbers), more than "
                                 f"flexsim reads (at most {MAX_LOG_ELEMENTS:.3g} values and "
                                 f"{LOG_MEMORY_FRACTION:.0%} of the available memory)")
    for k, v in fh.attrs.items():
        if isinstance(v, (str, bytes)) and len(v) > MAX_ATTR_CHARS:
            raise ScenarioError(key, f"{path}: attribute {one_line(k)} is too long")
    return found


def read_checked(path: str | Path, key: str = "LOG") -> tuple[dict[str, np.ndarray],
                                                              dict[str, str], dict[str, Any]]:
    """Data (float64 arrays), units and root attributes of a run log, after ``check_datasets``
    and the checks of ``time`` (module docstring)."""
    import h5py

    path = Path(path)
    check_regular_input(path, key)
    data: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    try:
        with h5py.File(path, "r") as fh:
            found = check_datasets(fh, path, key)
            for name, ds in found.items():
                data[name] = np.asarray(ds[()], dtype=np.float64)
                u = ds.attrs.get("units", "")
                units[name] = u.decode("utf-8", "replace") if isinstance(u, bytes) else str(u)
            attrs = {k: (v.decode("utf-8", "replace") if isinstance(v, bytes) else v)
                     for k, v in fh.attrs.items()}
    except ScenarioError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise ScenarioError(key, f"{path} is not a readable HDF5 file "
                                 f"({one_line(str(exc).splitlines()[0] if str(exc) else exc)})"
                            ) from None
    check_time(data, path, key)
    return data, units, attrs


def check_time(data: dict[str, np.ndarray], path: Path, key: str = "LOG") -> None:
    t = data.get("time")
    if t is None:
        raise ScenarioError(key, f"{path} has no dataset 'time'; not a flexsim run log")
    if t.ndim != 1 or t.size == 0:
        raise ScenarioError(key, f"{path}: 'time' must be a non-empty series (1-D), got shape "
                                 f"{t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ScenarioError(key, f"{path}: 'time' must be finite and non-decreasing")


def log_layout(attrs: dict) -> str:
    """The layout of a run log (``flexsim.model.plant.LAYOUTS``): its ``layout`` attribute,
    which every log flexsim writes carries.  A file written before that attribute existed (or
    a crafted one) is read by the rule such files were written by: a chain log named its
    ``coordinates`` and ``n_links``, a single-link log neither.  The one reader of the layout:
    the summary, the export, the plots and the animation ask here."""
    layout = attrs.get("layout")
    if layout is not None:
        return str(layout)
    return "chain" if ("coordinates" in attrs or "n_links" in attrs) else "single-link"


def check_drawable(data: dict[str, np.ndarray], attrs: dict[str, Any], path: Path,
                   required: tuple[str, ...] = ("theta", "tip_deflection"),
                   key: str = "LOG") -> None:
    """For ``plot`` and ``animate``: one row per record and finite values in every dataset,
    ``required`` datasets present, ``n_links`` a whole number >= 1 where given."""
    n = data["time"].size
    for name in required:
        if name not in data:
            raise ScenarioError(key, f"{path} lacks dataset {name!r}; not a complete flexsim "
                                     "run log")
    for name, arr in data.items():
        if arr.ndim == 0 or arr.ndim > 2 or arr.shape[0] != n:
            raise ScenarioError(key, f"{path}: dataset {one_line(name)} has shape {arr.shape}, "
                                     f"not one row per record ({n})")
        if not np.all(np.isfinite(arr)):
            raise ScenarioError(key, f"{path}: dataset {one_line(name)} holds non-finite "
                                     "values (a diverged run's partial log?); nothing to draw")
    if n < 2:
        raise ScenarioError(key, f"{path} holds {n} record; at least two are needed to draw")
    if "n_links" in attrs:
        v = attrs["n_links"]
        ok = isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1
        if not ok:
            raise ScenarioError(key, f"{path}: attribute n_links must be a whole number >= 1, "
                                     f"got {one_line(repr(v))}")
        if "theta" in data and (data["theta"].ndim != 2 or data["theta"].shape[1] < int(v)):
            raise ScenarioError(key, f"{path}: theta has fewer columns than n_links = {v}")
    for k in ("scenario", "name", "coordinates"):
        if k in attrs and not isinstance(attrs[k], str):
            raise ScenarioError(key, f"{path}: attribute {k} must be text")
    _check_layout(attrs, path, key)


def _check_layout(attrs: dict, path: Path, key: str) -> None:
    """``layout`` one of ``flexsim.model.plant.LAYOUTS`` where given; a chain's log (by
    ``flexsim.results.logcheck.log_layout``) names its ``n_links``, which its figures read."""
    from flexsim.model.plant import LAYOUTS

    if "layout" in attrs and attrs["layout"] not in LAYOUTS:
        raise ScenarioError(key, f"{path}: attribute layout must be one of "
                                 f"{', '.join(LAYOUTS)}, got {one_line(repr(attrs['layout']))}")
    if log_layout(attrs) == "chain" and "n_links" not in attrs:
        raise ScenarioError(key, f"{path}: a chain log (attribute layout or coordinates) "
                                 "needs the attribute n_links")
