"""Where flexsim writes, and what it promises about the files it writes (issue #13).

What flexsim promises
---------------------
Outputs
    Every file flexsim writes (run logs, plots, sweep tables, linear models, animations) is
    written to a temporary file in the target's folder, named ``.<name>.flexsim-tmp-<host>-
    <pid>-<random><suffix>`` (shortened so that it fits the 255-byte name limit), and then
    renamed over the target: a target is either left as it was or replaced by a complete file.
    Before any work, an output target is refused (exit 2, one line ``error: --out: ...``) when
    it exists and is not a regular file (a symbolic link, a folder, a device such as
    ``/dev/null``, a FIFO, a socket), when it is read-only, when it is one of the run's inputs
    (the scenario file or a table it reads, also under another spelling or hard link), when
    its name does not end in the expected suffix (``.h5`` for ``flexsim run``; the PNG plots
    are named after it), when it lies under ``/proc``, ``/sys`` or ``/dev`` (``/dev/shm``
    excepted), or when a name is longer than the file system allows.  ``--out`` names a file:
    an existing folder, or a name without the suffix such as ``newdir/``, is refused with a
    hint (``--out newdir/NAME.h5``); missing folders on the way are created only when the file
    is written.  Ctrl-C during a write abandons it: the temporary file is removed, the target
    is left as it was and the command exits 130 (a second Ctrl-C during the same write
    interrupts at once).  A temporary file left by a writer that was killed (``kill -9``, a
    power cut) is removed by the next write into the same folder on the same host, once its
    process is gone.

Derived names and sets (issue #25)
    Every writer knows every name it derives before any work (``run_outputs``: the log and
    ``<stem>_<name>.png`` for each of ``RUN_PLOTS``; ``CAMPBELL_PLOTS``; the verify folder's
    two logs and overlay; the ``.h5``/``.mat`` pair of ``linearize``; export's CSV files; a
    sweep's tables, plots and case logs) and checks them all with ``check_outputs``: none
    may be an input of the run, a folder, a link, read-only or not a regular file.  The
    files of one command are written as one set (``output_set``): an error or Ctrl-C leaves
    every target as it was.  Writers that derive names in a folder they share with other
    files (``export``, ``sweep``) record what they wrote in a manifest
    (``.flexsim-export-<stem>.json``, ``.flexsim-sweep.json``) and replace or remove only
    what it lists (export: only while unchanged since; ``--overwrite`` to replace anyway).

Sweeps
    ``flexsim sweep`` locks its folder (``OUT/.lock``, ``flock``; removed when the sweep ends):
    a second sweep into the same folder at the same time exits 2 naming ``--out``.  A folder
    that already holds a ``summary.h5`` is refused unless ``--resume`` (continue it) or
    ``--overwrite`` (replace it: what earlier sweeps recorded in the folder's manifest is
    removed when the first new case finishes, so an overwrite interrupted before that keeps
    the old sweep; a file no sweep recorded is never removed, and one in the way of this
    sweep's names is refused before any work).  The
    table is rewritten atomically at least every second while cases finish and once at the
    end; Ctrl-C keeps every finished case, and the message says how many are in
    ``summary.h5`` (or that none finished and nothing was written).  A sweep that fails
    before its first case finishes (an invalid case, a bad ``--dask`` address) leaves no
    folder it created.  The workers of the local process pool (``--workers N``) stop with the
    sweep: on Ctrl-C or an error they are terminated, and when the sweep is killed
    (``kill -9``) they exit too (Linux: ``PR_SET_PDEATHSIG``; everywhere a watchdog thread);
    Dask workers are Dask's.

Resume
    ``--resume`` continues only the sweep that wrote ``summary.h5``: the identity is a hash of
    the base scenario after overrides, the varied keys, the case table, the bytes of the
    scenario file and of every file the cases read (torque, reference and angle tables), and
    ``--verify`` with its tolerance.  After an edit of any of them it
    exits 2 (``--resume: ... changed``) instead of mixing results; a malformed or unreadable
    ``summary.h5`` exits 2 with one line.  Resumed tables equal uninterrupted ones.

Limits
    A sweep's case count is checked before any case is built: at most ``MAX_CASES`` (10⁷) and
    at most what the available memory holds at ``BYTES_PER_CASE`` per case (planning keeps
    every case's built system); more exits 2 (``too many cases (1e+08 > cap 1e+07)``).  A
    varied value may hold at most ``MAX_VALUE_ITEMS`` items counted as if its YAML aliases were
    expanded (an alias bomb exits 2 without being expanded).
"""

from __future__ import annotations

import hashlib
import os
import re
import secrets
import signal
import socket
import stat
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from flexsim.errors import ScenarioError

#: suffixes of the files flexsim writes (``flexsim run`` takes only ``.h5``)
OUTPUT_SUFFIXES = (".h5", ".mat", ".png", ".gif", ".mp4")


def safe_name(name: str) -> str:
    """A scenario's ``name`` as a file-name stem: runs of characters other than letters and
    digits (any script: ``日本`` stays ``日本``), ``.``, ``_`` and ``-`` become ``_``;
    leading/trailing dots and underscores go.  When nothing is left, ``run-<8 hex digits of
    the name's sha256>`` (two different names never share the default ``run``)."""
    stem = re.sub(r"[^\w.-]+", "_", name).strip("._")
    if stem and len(os.fsencode(stem)) <= 200:
        return stem
    if stem:   # very long names: a prefix and the hash keep it unique and within NAME_MAX
        return os.fsencode(stem)[:180].decode("utf-8", "ignore") + "-" + _name_hash(name)
    return "run-" + _name_hash(name) if name else "run"


def _name_hash(name: str) -> str:
    return hashlib.sha256(name.encode("utf-8", "surrogatepass")).hexdigest()[:8]


#: names of the figures a run log may have (``<stem>_<name>.png``; ``flexsim.plots``): every
#: ``*_figures`` function draws a subset of these (a test checks it), so that the output
#: policy knows each derived name before the run
RUN_PLOTS = ("theta", "theta_dot", "torque", "energy", "tip", "speed", "joints", "snapshots",
             "error", "modal")
CAMPBELL_PLOTS = ("campbell", "campbell_nondim")
RUN_SUFFIXES = (".h5",)
#: pseudo file systems no result belongs in (``/dev/shm`` is an ordinary tmpfs)
FORBIDDEN_ROOTS = ("/proc", "/sys", "/dev")
ALLOWED_UNDER_FORBIDDEN = ("/dev/shm",)
TMP_TAG = ".flexsim-tmp-"
_TMP_RE = re.compile(re.escape(TMP_TAG) + r"([0-9a-f]{4})-(\d+)-[0-9a-f]{6}")

MAX_CASES = 10_000_000          # hard cap on a sweep's case count
BYTES_PER_CASE = 6_000          # planning memory of one case (built system; ~5.6 kB measured)
MAX_VALUE_ITEMS = 100_000       # items in one varied value, YAML aliases expanded
MAX_VALUE_CHARS = 1_000_000     # characters of the strings in one varied value


# --------------------------------------------------------------------------- path policy ---

def _name_max(folder: str) -> int:
    """The longest file name [bytes] in ``folder`` (or its nearest existing ancestor)."""
    p = folder
    while p and not os.path.isdir(p):
        parent = os.path.dirname(p)
        if parent == p:
            break
        p = parent
    try:
        return int(os.pathconf(p or ".", "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a folder"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _real(path: Path) -> Path:
    """The target as the kernel will see it: parents resolved, the last name kept."""
    return Path(os.path.realpath(path.parent)) / path.name


def _forbidden_root(real: str) -> str | None:
    for ok in ALLOWED_UNDER_FORBIDDEN:
        if real == ok or real.startswith(ok + "/"):
            return None
    for root in FORBIDDEN_ROOTS:
        if real == root or real.startswith(root + "/"):
            return root
    return None


def check_target(path: str | Path, key: str = "--out") -> None:
    """The checks every write makes (``atomic_target``): not under /proc, /sys, /dev; names
    within the file system's limit; an existing target a writable regular file; the folder
    creatable and writable.  Raises ``ScenarioError(key, one line)``."""
    path = Path(path)
    if not path.name or path.name in (".", ".."):
        raise ScenarioError(key, f"{str(path)!r} names no file")
    real = _real(path)
    root = _forbidden_root(os.path.realpath(path))
    if root is None:
        root = _forbidden_root(str(real))
    if root is not None:
        raise ScenarioError(key, f"{path} is under {root}, not a place for results; write to "
                                 "an ordinary folder")
    if len(os.fsencode(str(real))) > 4000:
        raise ScenarioError(key, f"path too long ({len(os.fsencode(str(real)))} bytes)")
    limit = _name_max(str(real.parent))
    for part in real.parts:
        n = len(os.fsencode(part))
        if n > limit:
            shown = part if len(part) <= 40 else part[:37] + "..."
            raise ScenarioError(key, f"file name too long ({n} bytes; at most {limit}): "
                                     f"{shown}")
    try:
        st = os.lstat(real)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise ScenarioError(key, f"cannot use {path}: {exc.strerror}") from None
    if st is not None:
        if stat.S_ISLNK(st.st_mode):
            raise ScenarioError(key, f"{path} is a symbolic link; flexsim replaces files and "
                                     "does not write through links: give the real path")
        if stat.S_ISDIR(st.st_mode):
            raise ScenarioError(key, f"{path} is a folder; give a file name in it, e.g. "
                                     f"{path}/NAME{path.suffix or '.h5'}")
        if not stat.S_ISREG(st.st_mode):
            raise ScenarioError(key, f"{path} exists and is {_kind(st.st_mode)}, not a regular "
                                     "file; choose another name")
        if not st.st_mode & 0o222 or not os.access(real, os.W_OK):
            raise ScenarioError(key, f"{path} is read-only; make it writable or choose another "
                                     "name")
    folder = real.parent
    while not os.path.lexists(folder):
        folder = folder.parent
    if not os.path.isdir(folder):
        raise ScenarioError(key, f"cannot create folder {path.parent}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ScenarioError(key, f"folder {folder} is not writable")


def check_output(path: str | Path, inputs: Sequence[str | Path] = (),
                 suffixes: Sequence[str] | None = RUN_SUFFIXES, overwrite_ok: bool = True,
                 key: str = "--out") -> Path:
    """Refuse an output target that flexsim must not write; returns it as a ``Path``.

    Beyond ``check_target``: the name must end in one of ``suffixes`` (case-insensitive;
    ``None``: any), the target must not be one of ``inputs`` (compared after resolving links
    and, for existing files, by inode), and with ``overwrite_ok=False`` it must not exist.
    Creates nothing.  Raises ``ScenarioError(key, one line)``.
    """
    text = os.fspath(path)
    p = Path(text)
    if text.endswith(("/", os.sep)) and not os.path.isdir(text):
        want = suffixes[0] if suffixes else ".h5"
        raise ScenarioError(key, f"{text} names a folder; give a file name, e.g. "
                                 f"{text}NAME{want}")
    check_target(p, key)
    if suffixes and p.suffix.lower() not in tuple(s.lower() for s in suffixes):
        want = (", ".join(suffixes[:-1]) + " or " + suffixes[-1]) if len(suffixes) > 1 \
            else suffixes[0]
        raise ScenarioError(key, f"{p}: expected a file name ending in {want} (to write into "
                                 f"a folder, give FOLDER/NAME{suffixes[0]})")
    real = _real(p)
    for item in inputs:
        q = Path(item)
        same = os.path.realpath(q) == os.path.realpath(real)
        if not same and real.exists() and q.exists():
            try:
                same = os.path.samefile(real, q)
            except OSError:
                same = False
        if same:
            raise ScenarioError(key, f"{p} is an input of this run ({q}); choose another name")
    if not overwrite_ok and os.path.lexists(real):
        raise ScenarioError(key, f"{p} exists; remove it or choose another name")
    return p


def run_outputs(path: str | Path, plots: bool = True) -> list[Path]:
    """Every file ``flexsim run`` (``flexsim.write_run``) may write for the log ``path``: the log
    and, with ``plots``, ``<stem>_<name>.png`` for each name of ``RUN_PLOTS``."""
    path = Path(path)
    return [path] + (plot_paths(path.with_suffix(""), RUN_PLOTS) if plots else [])


def plot_paths(stem: str | Path, names: Sequence[str]) -> list[Path]:
    """``<stem>_<name>.png`` for each of ``names`` (``flexsim.plots.base.save_figures``)."""
    stem = Path(stem)
    return [stem.with_name(f"{stem.name}_{n}.png") for n in names]


def check_outputs(paths: Sequence[str | Path], inputs: Sequence[str | Path] = (),
                  key: str = "--out") -> list[Path]:
    """The output policy for a set of files one command writes, applied before any work:
    ``check_output`` of each (the first against ``OUTPUT_SUFFIXES``-free rules: any suffix),
    none of them one of ``inputs``, no two the same file.  Returns them as ``Path``s.  Every
    writer (the CLI commands, ``flexsim.write_run``, ``write_linear``, ``write_verify``,
    ``export_csv``, the sweep) calls it with every name it derives."""
    out: list[Path] = []
    seen: set[str] = set()
    for item in paths:
        p = check_output(item, inputs, None, key=key)
        real = str(_real(p))
        if real in seen:
            raise ScenarioError(key, f"{p} would be written twice by this command")
        seen.add(real)
        out.append(p)
    return out


def scenario_inputs(sc: Any, scenario_path: str | Path | None = None) -> list[Path]:
    """The files a validated ``flexsim.scenario.Scenario`` reads: its YAML file (when given)
    and every table (``input.file``, ``input[i].file``, ``reference.file``,
    ``reference[i].file``), resolved against ``sc.base_dir`` as the builders resolve them."""
    out: list[Path] = [Path(scenario_path)] if scenario_path is not None else []
    spec = sc.spec
    for field in ("input", "reference"):
        items = getattr(spec, field, None)
        for item in items if isinstance(items, list) else [items]:
            f = getattr(item, "file", None)
            if isinstance(f, str) and f:
                out.append(Path(sc.base_dir) / f)
    return out


def table_files(data: Any, base_dir: str | Path) -> list[Path]:
    """Files named by ``file:`` keys under ``input`` and ``reference`` of a scenario mapping
    (before validation), resolved against ``base_dir``."""
    found: list[str] = []
    if isinstance(data, dict):
        for field in ("input", "reference"):
            found += _file_keys(data.get(field))
    return [Path(base_dir) / f for f in found]


def _file_keys(node: Any, limit: int = MAX_VALUE_ITEMS) -> list[str]:
    out: list[str] = []
    stack, seen = [node], 0
    while stack and seen < limit:
        v = stack.pop()
        seen += 1
        if isinstance(v, dict):
            f = v.get("file")
            if isinstance(f, str) and f:
                out.append(f)
            stack.extend(x for x in v.values() if isinstance(x, (dict, list)))
        elif isinstance(v, list):
            stack.extend(x for x in v if isinstance(x, (dict, list)))
    return out


#: first characters that make a spreadsheet read a cell as a formula (OWASP, "CSV injection")
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def csv_text(text: str) -> str:
    """A text cell as flexsim writes it into a CSV file: a cell that a spreadsheet would run as
    a formula (it begins with ``=``, ``+``, ``-``, ``@``, a tab or a carriage return) is
    prefixed with a single quote, as OWASP advises; a cell that is a number (``-5``, ``+1e3``)
    is left as it is; the csv module quotes the rest."""
    if not text.startswith(FORMULA_START):
        return text
    try:
        float(text)
        return text
    except ValueError:
        return "'" + text


def check_regular_input(path: str | Path, key: str) -> os.stat_result:
    """The reader's side of the policy: ``path`` must exist and be a regular file (links
    followed); a FIFO, a device, a socket or a folder is refused before it is opened (an
    ``open`` of a FIFO blocks).  Returns its ``stat``; raises ``ScenarioError(key, ...)``."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ScenarioError(key, f"file not found: {path}") from None
    except OSError as exc:
        raise ScenarioError(key, f"cannot read {path}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ScenarioError(key, f"{path} is {_kind(st.st_mode)}, not a regular file")
    return st


def file_digest(path: str | Path, max_bytes: int | None = None) -> str:
    """sha256 of a regular file's bytes; ``missing`` / ``not a regular file`` / ``too large``
    (more than ``max_bytes``: the reader refuses it anyway) otherwise (a FIFO or a device is
    never opened, a file beyond the cap never read)."""
    try:
        st = os.stat(path)
    except OSError:
        return "missing"
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file"
    if max_bytes is not None and st.st_size > max_bytes:
        return f"too large ({st.st_size} bytes)"
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    except OSError:
        return "unreadable"
    return h.hexdigest()


# ------------------------------------------------------------------------- manifests ---
# A writer that derives many names in a folder (``flexsim export``, ``flexsim sweep``) records
# what it wrote in a manifest there, a JSON file ``.flexsim-<writer>.json``: {"files": {name:
# [size, mtime_ns] or null}}.  It later replaces or removes only what the manifest lists (with
# a stamp: only while the file still has that size and time, i.e. was not edited since), never
# a file it did not write.

def read_manifest(path: str | Path) -> dict[str, Any]:
    """The ``files`` of a manifest (``{}`` when missing, not a regular file, or malformed)."""
    import json

    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > 64 << 20:
            return {}
        with open(path, encoding="utf-8") as fh:
            files = json.load(fh).get("files", {})
    except (OSError, ValueError, AttributeError):
        return {}
    return files if isinstance(files, dict) else {}


def write_manifest(path: str | Path, files: dict[str, Any]) -> None:
    """Write a manifest atomically (``atomic_write``)."""
    import json

    text = json.dumps({"writer": "flexsim", "files": files}, sort_keys=True)
    atomic_write(Path(path), lambda tmp: Path(tmp).write_text(text, encoding="utf-8"), ".json")


def file_stamp(path: str | Path) -> list[int] | None:
    """``[size, mtime_ns]`` of a regular file (not following links), None otherwise."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns] if stat.S_ISREG(st.st_mode) else None


def owned(files: dict[str, Any], folder: str | Path, name: str) -> bool:
    """Whether ``folder/name`` is a file the manifest ``files`` lists (and, where it recorded a
    stamp, unchanged since)."""
    if name not in files:
        return False
    want = files[name]
    return want is None or file_stamp(Path(folder) / name) == list(want)


# ----------------------------------------------------------------------- atomic writing ---

_HOST = hashlib.sha1(socket.gethostname().encode()).hexdigest()[:4]
_swept: set[str] = set()


def _temp_name(name: str, suffix: str, limit: int) -> str:
    tail = f"{TMP_TAG}{_HOST}-{os.getpid()}-{secrets.token_hex(3)}{suffix}"
    room = max(1, limit - 1 - len(tail.encode()))
    stem = os.fsencode(name)[:room].decode("utf-8", "ignore") or "f"
    return f".{stem}{tail}"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def remove_stale_temps(folder: str | Path) -> list[Path]:
    """Remove temporary files in ``folder`` left by flexsim writers of this host whose process
    is gone (once per folder and process); returns what was removed."""
    folder = Path(folder)
    real = os.path.realpath(folder)
    if real in _swept:
        return []
    _swept.add(real)
    removed = []
    try:
        names = [e for e in os.scandir(folder) if e.name.startswith(".") and TMP_TAG in e.name]
    except OSError:
        return []
    for e in names:
        m = _TMP_RE.search(e.name)
        if m is None or m.group(1) != _HOST:
            continue
        pid = int(m.group(2))
        if pid == os.getpid() or _pid_alive(pid):
            continue
        try:
            if e.is_file(follow_symlinks=False):
                os.unlink(e.path)
                removed.append(Path(e.path))
        except OSError:
            pass
    return removed


def atomic_target(path: str | Path, suffix: str = ".tmp", key: str = "--out") -> Path:
    """A new, empty temporary file beside ``path`` (after ``check_target``); the caller writes
    it and renames it over ``path`` with ``os.replace`` (or uses ``atomic_write``).  Creates
    the missing folders and removes stale temporary files of dead writers there."""
    path = Path(path)
    check_target(path, key)
    folder = path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError(key, f"cannot create folder {folder}: {exc.strerror}") from None
    remove_stale_temps(folder)
    limit = _name_max(str(folder))
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    for _ in range(100):
        tmp = folder / _temp_name(path.name, suffix, limit)
        try:
            fd = os.open(tmp, flags, 0o666)       # the umask applies, as for any new file
        except FileExistsError:
            continue
        except OSError as exc:
            raise ScenarioError(key, f"cannot write in {folder}: {exc.strerror}") from None
        os.close(fd)
        return tmp
    raise ScenarioError(key, f"cannot create a temporary file in {folder}")


@contextmanager
def interrupts_deferred() -> Iterator[dict]:
    """Hold SIGINT while inside: the first one is only counted (``state["hit"]``), so that no
    KeyboardInterrupt can be raised (and lost) inside library code such as a finaliser; a
    second one raises at once.  Only in the main thread with Python's default handler;
    elsewhere a no-op."""
    state = {"hit": 0}
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield state
        return

    def held(signum, frame):
        state["hit"] += 1
        if state["hit"] > 1:
            raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, held)
    try:
        yield state
    finally:
        signal.signal(signal.SIGINT, previous)


_SET = threading.local()     # the output set being written in this thread (``output_set``)


@contextmanager
def output_set() -> Iterator[list[tuple[Path, Path]]]:
    """Write a set of files atomically as one: inside, ``atomic_write`` writes each file to its
    temporary name only; on a normal exit every temporary file is renamed over its target
    (Ctrl-C held meanwhile), on an exception or Ctrl-C all of them are removed and no target is
    touched.  A log and its plots (``flexsim run``), both verification logs and the overlay,
    the ``.h5``/``.mat`` pair of ``linearize`` and the CSV files of ``export`` are each one set.
    Nested sets join the outer one."""
    if getattr(_SET, "items", None) is not None:
        yield _SET.items
        return
    items: list[tuple[Path, Path]] = []
    _SET.items = items
    try:
        try:
            yield items
        finally:
            _SET.items = None
        with interrupts_deferred() as state:
            if state["hit"]:           # pragma: no cover - Ctrl-C between write and commit
                raise KeyboardInterrupt
            for tmp, path in items:
                os.replace(tmp, path)
            items.clear()
        if state["hit"]:
            raise KeyboardInterrupt
    finally:
        for tmp, _ in items:
            tmp.unlink(missing_ok=True)


def atomic_write(path: str | Path, write: Callable[[Path], None], suffix: str = ".tmp",
                 key: str = "--out") -> Path:
    """``write(tmp)`` a temporary file, then rename it over ``path``; returns ``path``.

    Any exception, and Ctrl-C at any moment of it, removes the temporary file and leaves
    ``path`` as it was; the KeyboardInterrupt is re-raised after the cleanup (an interrupt that
    arrives during the rename itself is raised just after it: the file is then complete).
    Inside ``output_set`` the rename waits for the end of the set."""
    path = Path(path)
    tmp = atomic_target(path, suffix, key)
    pending = getattr(_SET, "items", None)
    if pending is not None:
        try:
            write(tmp)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        pending.append((tmp, path))
        return path
    try:
        with interrupts_deferred() as state:
            write(tmp)
            if state["hit"]:
                raise KeyboardInterrupt
            os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if state["hit"]:
        raise KeyboardInterrupt
    return path


# -------------------------------------------------------------------------- folder lock ---

@contextmanager
def folder_lock(folder: str | Path, key: str = "--out") -> Iterator[None]:
    """Hold ``folder/.lock`` (``flock``, non-blocking) while inside; another holder gives
    ``ScenarioError(key, ...)``.  The lock file is removed on leaving.  Where the file system
    has no locks, it runs unlocked."""
    try:
        import fcntl
    except ImportError:           # pragma: no cover - not POSIX
        yield
        return
    folder = Path(folder)
    lock = folder / ".lock"
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
    fd = -1
    for _ in range(20):
        try:
            fd = os.open(lock, flags, 0o666)
        except OSError as exc:
            raise ScenarioError(key, f"cannot lock {folder} ({lock}): {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ScenarioError(key, f"{folder} is in use by another sweep (it holds {lock}); "
                                     "wait for it to finish or choose another --out") from None
        except OSError:               # no locks on this file system
            os.close(fd)
            fd = -1
            break
        try:                          # the previous holder may have removed the file since
            a, b = os.fstat(fd), os.stat(lock)
            if (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino):
                break
        except FileNotFoundError:
            pass
        os.close(fd)
        fd = -1
    else:
        raise ScenarioError(key, f"cannot lock {folder}: {lock} keeps changing")
    try:
        yield
    finally:
        if fd >= 0:
            try:
                os.unlink(lock)
            except OSError:
                pass
            os.close(fd)


# ------------------------------------------------------------------------------- limits ---

def available_memory() -> int | None:
    """Bytes of memory available to this process (MemAvailable, within a cgroup limit), or
    ``None`` where unknown."""
    avail = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, AttributeError):
            avail = None
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
        if limit.isdigit():
            room = max(0, int(limit) - used)
            avail = room if avail is None else min(avail, room)
    except (OSError, ValueError):
        pass
    return avail


def case_cap(n_columns: int) -> tuple[int, str]:
    """The most cases a sweep may have, and why: ``MAX_CASES``, or what the available memory
    holds at ``BYTES_PER_CASE`` plus 8 bytes per table column per case."""
    avail = available_memory()
    if avail is not None:
        per = BYTES_PER_CASE + 8 * max(1, n_columns)
        fit = max(1, avail // per)
        if fit < MAX_CASES:
            return int(fit), (f"about {per / 1e3:.0f} kB per case in the {avail / 1e9:.3g} GB "
                              "of memory available")
    return MAX_CASES, "the limit per sweep"


def check_case_count(n: int, n_columns: int, key: str) -> None:
    """``ScenarioError(key, 'too many cases ...')`` when ``n`` exceeds ``case_cap``."""
    cap, why = case_cap(n_columns)
    if n > cap:
        raise ScenarioError(key, f"too many cases ({n:.3g} > cap {cap:.3g}: {why}); split the "
                                 "study or use --random")


def check_value_size(key: str, value: Any, max_items: int = MAX_VALUE_ITEMS,
                     max_chars: int = MAX_VALUE_CHARS) -> None:
    """Refuse a varied value with more than ``max_items`` items (counted as if YAML aliases
    were expanded, without expanding them) or ``max_chars`` characters of text."""
    stack, items, chars = [value], 0, 0
    while stack:
        v = stack.pop()
        items += 1
        if items > max_items:
            raise ScenarioError(key, f"sweep value too large: more than {max_items} items once "
                                     "its YAML aliases are expanded")
        if isinstance(v, dict):
            stack.extend(v.keys())
            stack.extend(v.values())
        elif isinstance(v, (list, tuple)):
            if len(v) > max_items:
                raise ScenarioError(key, f"sweep value too large: more than {max_items} items")
            stack.extend(v)
        elif isinstance(v, (str, bytes)):
            chars += len(v)
            if chars > max_chars:
                raise ScenarioError(key, f"sweep value too large: more than {max_chars} "
                                         "characters")
