"""Where numba keeps flexsim's compiled kernels: a folder per version of the kernels' source.

numba's disk cache (``cache=True``) checks only the source file of each cached function, not
the files of the functions it calls and compiles in: after an upgrade that changes a callee
(``chain_numba._joint_torques``, say) but not its caller (``chain_nl._run``), the caller's
stale machine code would load and run.  So ``configure`` points ``NUMBA_CACHE_DIR`` at
``<cache home>/flexsim/numba/<hash of flexsim/model/*.py>``: any change of a kernel's source
starts a fresh folder (the first run compiles, and says so), and the newest few folders are
kept.  A ``NUMBA_CACHE_DIR`` the user sets wins; where numba is already imported, or the
folder cannot be made, numba's default (``__pycache__`` beside the sources) stays.

A leaf: imports nothing of flexsim.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import sys
from pathlib import Path

#: cache folders of older kernel sources kept besides the current one
KEEP = 3


def kernel_source_hash(model_dir: Path) -> str:
    """The first 12 hex digits of the SHA-1 of ``model_dir``'s ``*.py`` files (names and
    contents, in name order)."""
    h = hashlib.sha1()
    for p in sorted(model_dir.glob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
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
        folder = root / kernel_source_hash(Path(__file__).resolve().parent / "model")
        folder.mkdir(parents=True, exist_ok=True)
        os.utime(folder)                       # the newest: kept by ``_prune``
        _prune(root, folder)
    except OSError:
        return None
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    return str(folder)


def _prune(root: Path, current: Path) -> None:
    """Remove all but the ``KEEP`` newest other folders of flexsim's cache (only folders
    named as ``configure`` names them)."""
    old = [p for p in root.iterdir() if p != current and p.is_dir()
           and re.fullmatch(r"[0-9a-f]{12}", p.name)]
    old.sort(key=lambda p: p.stat().st_mtime, reverse=True)
    for p in old[KEEP:]:
        shutil.rmtree(p, ignore_errors=True)
