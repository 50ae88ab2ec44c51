"""Time tables from CSV files (torque, reference, prescribed angle): one reader for all.

What a file the scenario names may be (issue 13): a *regular* file -- FIFOs, devices
(``/dev/zero``, ``/dev/urandom``), folders and sockets are refused before anything is read, and
the file is opened non-blocking so a FIFO swapped in meanwhile cannot hang the run -- of at most
``MAX_TABLE_BYTES`` and ``MAX_TABLE_ROWS`` rows.  Errors name the scenario key and the line, never
the file's contents.  Where a table may lie (under the scenario's folder unless
``--allow-outside``) is checked by ``flexsim.scenario.validate``, with ``inside_folder`` below.
"""

from __future__ import annotations

import csv
import io
import os
import re
import stat
from pathlib import Path

import numpy as np

from flexsim.errors import ScenarioError, one_line
from flexsim.scenario.schema import MAX_ANGLE, MAX_RATE, MAX_TIME, MAX_TORQUE

MAX_TABLE_BYTES = 64 << 20  # 64 MiB
MAX_TABLE_ROWS = 2_000_000  # e.g. 2000 s at 1 kHz


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a plain file"


def read_regular_file(path: Path | str, key: str, max_bytes: int, what: str = "file") -> bytes:
    """The bytes of ``path``, which must be a regular file of at most ``max_bytes``.

    ``os.stat`` (symbolic links followed) refuses FIFOs, devices, folders and sockets before the
    file is opened; it is opened with ``O_NONBLOCK`` and checked again on the open descriptor, so a
    FIFO swapped in between never blocks.  Reads at most ``max_bytes + 1`` bytes.  Every problem
    raises ``ScenarioError(key, ...)`` naming the path, never its contents.
    """
    path = Path(path)
    shown = one_line(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ScenarioError(key, f"file not found: {shown}") from None
    except OSError as exc:
        raise ScenarioError(key, f"cannot read {shown}: {exc.strerror or exc}") from None
    except ValueError:  # a NUL character in the name
        raise ScenarioError(key, f"not a usable file name: {shown}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ScenarioError(key, f"{shown} is not a regular file ({_kind(st.st_mode)})")
    if st.st_size > max_bytes:
        raise ScenarioError(key, f"{shown} is larger than {max_bytes / 2**20:g} MiB")
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise ScenarioError(key, f"cannot read {shown}: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):  # replaced between the checks
            raise ScenarioError(key, f"{shown} is not a regular file ({_kind(st.st_mode)})")
        chunks, size = [], 0
        while size <= max_bytes:
            try:
                b = os.read(fd, min(1 << 20, max_bytes + 1 - size))
            except OSError as exc:
                raise ScenarioError(key, f"cannot read {shown}: {exc.strerror or exc}") from None
            if not b:
                break
            chunks.append(b)
            size += len(b)
    finally:
        os.close(fd)
    if size > max_bytes:  # grew while being read
        raise ScenarioError(key, f"{shown} is larger than {max_bytes / 2**20:g} MiB")
    return b"".join(chunks)


def inside_folder(file: str | Path, folder: Path) -> bool:
    """Whether ``folder / file`` resolves (``..`` and symbolic links followed) inside ``folder``."""
    root = Path(os.path.realpath(folder))
    target = Path(os.path.realpath(Path(folder) / file))
    return target == root or root in target.parents


#: a number in a table: ASCII digits, an optional sign, decimal point and exponent (``inf`` and
#: ``nan`` read, to be refused as non-finite); not ``1_000``, not Arabic-Indic or fullwidth
#: digits, which Python's ``float`` would take but the docs call strings
_NUMBER = re.compile(r"\s*[-+]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"
                     r"|inf|infinity|nan)\s*", re.ASCII | re.IGNORECASE)

#: the largest magnitude of each table column: the bounds of the scenario keys they stand for
_BOUNDS = {"time": MAX_TIME, "torque": MAX_TORQUE, "theta": MAX_ANGLE, "angle": MAX_ANGLE,
           "theta_dot": MAX_RATE}


def _number(text: str) -> float:
    if not _NUMBER.fullmatch(text):
        raise ValueError(text)
    return float(text)


def _is_number(text: str) -> bool:
    try:
        _number(text)
    except ValueError:
        return False
    return True


def read_time_table(path: Path, key: str, columns: tuple[str, ...],
                    start_at_zero: bool = False) -> tuple[np.ndarray, ...]:
    """Read a CSV whose first column is time [s], strictly increasing.

    Parameters
    ----------
    path : the file; key : the scenario key named in errors (``input.file``)
    columns : column names, time first, e.g. ``("time", "torque")``
    start_at_zero : require the first time to be 0

    The first non-blank row is a header only when none of its fields is a number (``time,torque``
    or ``t [s], tau [N m]``); a first row with a number in it is data and must be all numbers, so a
    bad first data row such as ``0,abc`` is an error, never silently dropped.  Blank lines are
    skipped; a UTF-8 byte-order mark is allowed.  Errors give the file name and line number
    (``tau.csv line 3: expected 2 numbers (time, torque), field 2 is not a number``) and never
    quote the file.  Only regular files of at most ``MAX_TABLE_BYTES`` with at most
    ``MAX_TABLE_ROWS`` rows are read (``read_regular_file``).

    Returns one (rows,) array per column.  Every problem raises ``ScenarioError(key, ...)``.
    """
    path = Path(path)
    n = len(columns)
    names = ", ".join(columns)
    raw = read_regular_file(path, key, MAX_TABLE_BYTES)
    name = one_line(path.name)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ScenarioError(key, f"{name}: not UTF-8 text (byte {exc.start + 1})") from None
    if "\x00" in text:
        raise ScenarioError(key, f"{name}: not a text file (contains NUL bytes)")
    values: list[tuple[float, ...]] = []
    first = True
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        for row in reader:
            if not row or not any(c.strip() for c in row):
                continue
            line = reader.line_num
            if first:
                first = False
                if not any(_is_number(c) for c in row):
                    continue  # a header
            if len(row) != n:
                raise ScenarioError(key, f"{name} line {line}: expected {n} numbers "
                                         f"({names}), got {len(row)} field(s)")
            try:
                values.append(tuple(_number(c) for c in row))
            except ValueError:
                bad = next(j for j, c in enumerate(row) if not _is_number(c))
                raise ScenarioError(key, f"{name} line {line}: expected {n} numbers "
                                         f"({names}), field {bad + 1} is not a number") from None
            if len(values) > MAX_TABLE_ROWS:
                raise ScenarioError(key, f"{name}: more than {MAX_TABLE_ROWS} rows")
    except csv.Error:
        raise ScenarioError(key, f"{name} line {reader.line_num}: not readable as "
                                 "CSV") from None
    if len(values) < 2:
        raise ScenarioError(key, f"{name}: needs at least two rows of {names}")
    arr = np.array(values)
    if not np.isfinite(arr).all():
        raise ScenarioError(key, f"{name}: contains non-finite numbers")
    for j, col in enumerate(columns):
        bound = _BOUNDS.get(col)
        if bound is not None and np.abs(arr[:, j]).max() > bound:
            raise ScenarioError(key, f"{name}: {col} values must lie within ±{bound:g} (the "
                                     f"bound of the scenario's {col}), got "
                                     f"{np.abs(arr[:, j]).max():g}")
    if np.any(np.diff(arr[:, 0]) <= 0):
        raise ScenarioError(key, f"{name}: times must increase strictly")
    if start_at_zero and arr[0, 0] != 0.0:
        raise ScenarioError(key, f"{name}: the first time must be 0, got {arr[0, 0]:g}")
    return tuple(arr[:, j] for j in range(n))
