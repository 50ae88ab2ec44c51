"""Where numba keeps flexsim's compiled kernels: a folder per version of the kernels' source.

numba's disk cache (``cache=True``) checks only the source file of each cached function, not
the files of the functions it calls and compiles in: after an upgrade that changes a callee
(``chain_numba._joint_torques``, say) but not its caller (``chain_nl._run``), the caller's
stale machine code would load and run.  So ``configure`` points ``NUMBA_CACHE_DIR`` at
``<cache home>/flexsim/numba/<hash of the kernel sources in flexsim/model>``: any change of a
kernel's source starts a fresh folder (the first run compiles, and says so), and the newest
few folders are kept.  A ``NUMBA_CACHE_DIR`` the user sets wins; where numba is already
imported, or the folder cannot be made, numba's default (``__pycache__`` beside the sources)
stays.

A leaf: imports nothing of flexsim.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import sys
import time
from pathlib import Path

#: cache folders of older kernel sources kept besides the current one
KEEP = 3
#: [s] a folder used this recently is kept whatever their number: another process may be
#: running on it (another checkout or version of flexsim; every process touches its folder
#: as it starts); a few MB each
IN_USE_S = 86400.0


def kernel_source_hash(model_dir: Path) -> str:
    """The first 12 hex digits of the SHA-1 of the kernel sources in ``model_dir``: the
    ``*.py`` files that use numba and the model modules they import (their constants are
    compiled in), names and contents in name order."""
    texts = {p.name: p.read_bytes() for p in model_dir.glob("*.py")}
    kernels = {n for n, t in texts.items() if b"numba" in t}
    used = set(kernels)
    for n in kernels:
        for m in re.findall(rb"from flexsim\.model\.(\w+) import|from flexsim\.model import (\w+)",
                            texts[n]):
            used.add((m[0] or m[1]).decode() + ".py")
    h = hashlib.sha1()
    for n in sorted(used & texts.keys()):
        h.update(n.encode())
        h.update(texts[n])
    return h.hexdigest()[:12]


def cache_home() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")


def configure() -> str | None:
    """Set ``NUMBA_CACHE_DIR`` for this process and its children (module docstring); the
    folder, or None where numba's default stays."""
    if os.environ.get("NUMBA_CACHE_DIR") or "numba" in sys.modules:
        return None
    try:
        root = cache_home() / "flexsim" / "numba"
        package = Path(__file__).resolve().parent
        folder = root / kernel_source_hash(package / "model")
        fresh = not folder.is_dir()
        folder.mkdir(parents=True, exist_ok=True)
        if fresh:
            _byte_compile(package)
        os.utime(folder)                       # the newest: kept by ``_prune``
        _prune(root, folder)
    except OSError:
        return None
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    return str(folder)


def _byte_compile(package: Path) -> None:
    """Byte-compile flexsim's own modules into their ``__pycache__`` where they have no
    current bytecode, once per version of the kernels (``configure``: with a fresh cache
    folder), whatever ``PYTHONDONTWRITEBYTECODE`` says.  ``pip install`` does this for a
    regular install; an editable one (``pip install -e .``) leaves it to the first imports,
    which that variable forbids, and then every run and every sweep worker compiles ~100
    modules from source again (~0.15 s of CPU per process, measured on the seed run).  A
    read-only install is left as it is."""
    import compileall

    try:
        compileall.compile_dir(str(package), quiet=2)
    except Exception:  # noqa: BLE001 - a speed-up only
        pass


def _prune(root: Path, current: Path) -> None:
    """Remove the other folders of flexsim's cache (only folders named as ``configure``
    names them) beyond the ``KEEP`` newest that no process has started on for ``IN_USE_S``.
    (Counting alone removed the folder of a second checkout that was running: its kernels
    then compiled again mid-run.)"""
    old = [p for p in root.iterdir() if p != current and p.is_dir()
           and re.fullmatch(r"[0-9a-f]{12}", p.name)]
    old.sort(key=lambda p: p.stat().st_mtime, reverse=True)
    now = time.time()
    for p in old[KEEP:]:
        if now - p.stat().st_mtime > IN_USE_S:
            shutil.rmtree(p, ignore_errors=True)
