"""Run logs to CSV for spreadsheets: ``flexsim export LOG.h5 --csv``.

One CSV per group of the log: the root datasets in ``<log stem>.csv``, each group in
``<log stem>_<group>.csv`` (``energy``, ``rigid``, ``reference``, ``estimate``, ...; nested groups
joined with ``_``).  Every file has time as its first column (``time [s]``), then one column
per dataset and component, the unit in the header: ``theta_1 [rad]``, ``tip_position_x [m]``,
``energy/work`` as ``work [J]`` in the ``energy`` file.  A one-dimensional dataset keeps its name
(``work [J]``); the columns of a two-dimensional one are named by what they are: per actuated
coordinate by the log's ``coordinates`` attribute (``theta_psi``, ``theta_theta1``,
``torque_theta2``, ``rigid/theta`` as ``theta_theta1`` in the ``rigid`` file), per link
(``tip_deflection_link1``), the modal coordinates by ``modal_coordinates``
(``modal_1_in_1``, ``modal_2_out_3``: link, direction, mode; ``flexsim.results.labels``),
``tip_position`` by x, y, z; a log without those attributes (the single link, whose one
coordinate is θ) numbers them from 1 (``theta_1``).
Values are written with ``repr`` precision (they read back exactly).  Datasets whose first
axis is not the time axis (none in a flexsim run log) go to ``<log stem>_other.csv``, one per
row, name and unit first.  Each file is written atomically (temporary file beside it, then
``os.replace``); the log itself is never written to.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.results.logcheck import log_layout
from flexsim.results.outputs import (
    atomic_write,
    check_outputs,
    csv_text,
    file_stamp,
    output_set,
    owned,
    read_manifest,
    write_manifest,
)

XYZ = ("x", "y", "z")


def _read(log_path: Path) -> tuple[dict[str, np.ndarray], dict[str, str], dict[str, object]]:
    """The log's data, units and attributes, validated (``flexsim.results.logcheck``)."""
    from flexsim.results.logcheck import read_checked

    return read_checked(log_path, "LOG")


#: datasets with one column per link (the rest with p columns: one per coordinate)
PER_LINK = ("tip_deflection", "tip_deflection_out", "tip_deflection_out_mean",
            "tip_deflection_principal", "theta_principal")


def _names(attrs: dict, key: str) -> list[str]:
    return [c for c in str(attrs.get(key, "") or "").split(",") if c]


def _component_names(name: str, n: int, ndim: int, attrs: dict | None = None) -> list[str]:
    """``work`` (one-dimensional), ``tip_position_x/y/z``; ``modal_<link>_<in|out>_<k>`` by
    the log's ``modal_coordinates``; per link ``tip_deflection_link1``; per coordinate
    ``theta_psi``, ``torque_theta1`` by the log's ``coordinates`` (a chain's layout,
    ``flexsim.results.logcheck.log_layout``); else ``name_1 .. name_n``."""
    attrs = attrs or {}
    if ndim == 1:
        return [name]
    if name.endswith("position") and n == 3:
        return [f"{name}_{c}" for c in XYZ]
    modal = _names(attrs, "modal_coordinates")
    if name in ("modal", "modal_dot") and len(modal) == n:
        return [f"{name}_{c}" for c in modal]
    try:                 # a crafted log's attribute names nothing (issue 25's promises)
        n_links = int(attrs.get("n_links", 1) or 1)
    except (TypeError, ValueError, OverflowError):
        n_links = -1
    if name in PER_LINK and n == n_links:
        return [f"{name}_link{j + 1}" for j in range(n)]
    # the single link's layout keeps its columns ``theta_1``, ``torque_1`` (its logs name their
    # coordinate ``theta`` too, since this version; the columns did not change)
    coords = _names(attrs, "coordinates") if log_layout(attrs) == "chain" else []
    if coords and len(coords) == n:
        return [f"{name}_{c}" for c in coords]
    return [f"{name}_{j + 1}" for j in range(n)]


def _header(label: str, unit: str) -> str:
    return csv_text(f"{label} [{unit}]" if unit else label)


def _write_csv(path: Path, rows_header: list[str], columns: list[np.ndarray]) -> Path:
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(rows_header)
            for row in zip(*columns):
                w.writerow([repr(float(v)) for v in row])

    return atomic_write(path, write, ".csv")


def manifest_path(out: Path, stem: str) -> Path:
    """The manifest of the CSV files exported from logs named ``<stem>.h5`` into ``out``."""
    return out / f".flexsim-export-{stem}.json"


def export_csv(log_path: str | Path, out_dir: str | Path | None = None,
               overwrite: bool = False) -> list[Path]:
    """Write the CSV files of the run log ``log_path`` into ``out_dir`` (default: the log's
    folder); returns their paths, the root file first.  See the module doc for the layout.

    The output policy (``flexsim.results.outputs``): every name is checked before anything is
    written (``check_outputs``: not the log, regular writable files or new); an existing file
    is replaced only when an earlier export wrote it and it is unchanged since (the folder's
    manifest ``.flexsim-export-<stem>.json`` records size and time), or with ``overwrite``;
    the files are written as one set (``output_set``).

    Raises ``ScenarioError`` (key ``LOG``) for a missing, unreadable or malformed log
    (``flexsim.results.logcheck``) and (key ``--out``) for a folder that cannot be created or
    a target it must not replace.
    """
    log_path = Path(log_path)
    out = Path(out_dir) if out_dir is not None else log_path.parent
    data, units, attrs = _read(log_path)
    t = np.asarray(data["time"], float).reshape(-1)
    N = t.size
    groups: dict[str, list[str]] = {}
    other: list[str] = []
    for name in data:
        if name == "time":
            continue
        arr = data[name]
        if arr.ndim == 0 or arr.shape[0] != N or arr.ndim > 2:
            other.append(name)
            continue
        group = name.rsplit("/", 1)[0].replace("/", "_") if "/" in name else ""
        groups.setdefault(group, []).append(name)
    stem = log_path.stem
    plan: list[tuple[Path, list[str], list[np.ndarray]]] = []
    for group in sorted(groups, key=lambda g: (g != "", g)):
        header = [_header("time", units.get("time", "s") or "s")]
        cols = [t]
        for name in groups[group]:
            ndim = np.asarray(data[name]).ndim
            arr = np.asarray(data[name], float).reshape(N, -1)
            short = name.rsplit("/", 1)[-1]
            for label, j in zip(_component_names(short, arr.shape[1], ndim, attrs),
                                range(arr.shape[1])):
                header.append(_header(label, units.get(name, "")))
                cols.append(arr[:, j])
        fname = f"{stem}.csv" if group == "" else f"{stem}_{group}.csv"
        plan.append((out / fname, header, cols))
    if other:
        width = max(int(np.asarray(data[n]).size) for n in other)
        header = ["dataset", "unit"] + [f"value_{j + 1}" for j in range(width)]
        plan.append((out / f"{stem}_other.csv", header, []))
    for path, _, _ in plan:
        if os.path.realpath(path) == os.path.realpath(log_path):
            raise ScenarioError("--out", f"{path} would overwrite the log")
    mpath = manifest_path(out, stem)
    check_outputs([p for p, _, _ in plan] + [mpath], [log_path])
    files = read_manifest(mpath)
    for path, _, _ in plan:
        if os.path.lexists(path) and not overwrite and not owned(files, out, path.name):
            raise ScenarioError("--out", f"{path} exists and was not written by an earlier "
                                         "flexsim export of this log (or was edited since); "
                                         "remove it, choose another --out, or give "
                                         "--overwrite")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError("--out", f"cannot create folder {out}: {exc.strerror}") from None
    written = []
    with output_set():
        for path, header, cols in plan:
            if cols:
                written.append(_write_csv(path, header, cols))
            else:
                written.append(_write_other(path, header, other, data, units))
    files.update({p.name: file_stamp(p) for p in written})
    write_manifest(mpath, files)
    return written


def _write_other(path: Path, header: list[str], names: list[str], data, units) -> Path:
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            for name in names:
                flat = np.asarray(data[name], float).reshape(-1)
                w.writerow([csv_text(name), csv_text(units.get(name, ""))]
                           + [repr(float(v)) for v in flat])

    return atomic_write(path, write, ".csv")


def read_csv(path: str | Path) -> tuple[list[str], np.ndarray]:
    """Header and values (rows, columns) of a CSV written by ``export_csv``."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array([[float(v) for v in r] for r in rows[1:]], float).reshape(
        len(rows) - 1, len(rows[0]))
