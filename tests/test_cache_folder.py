"""numba's cache folder per kernel source (``flexsim._cache``): numba checks only a cached
function's own file, so a change in a callee's file would leave its callers' stale machine
code in use; flexsim keys the folder on the hash of every ``flexsim/model`` source."""

from __future__ import annotations

import os
import subprocess
import sys

from flexsim import _cache


def test_the_folder_changes_with_any_kernel_source(tmp_path):
    """A kernel file (it uses numba), a model module it imports (its constants are compiled
    in): a change in either gives a new folder; a model module no kernel imports does not."""
    (tmp_path / "kern.py").write_text("from numba import njit\nfrom flexsim.model.tab import C\n")
    (tmp_path / "tab.py").write_text("C = 1.0\n")
    (tmp_path / "other.py").write_text("x = 1\n")
    h0 = _cache.kernel_source_hash(tmp_path)
    assert h0 == _cache.kernel_source_hash(tmp_path) and len(h0) == 12
    (tmp_path / "tab.py").write_text("C = 2.0\n")          # a callee's file only
    h1 = _cache.kernel_source_hash(tmp_path)
    assert h1 != h0
    (tmp_path / "tab.py").write_text("C = 1.0\n")
    assert _cache.kernel_source_hash(tmp_path) == h0
    (tmp_path / "other.py").write_text("x = 2\n")         # no kernel's business
    assert _cache.kernel_source_hash(tmp_path) == h0
    (tmp_path / "kern.py").write_text("from numba import njit\n# edited\n")
    assert _cache.kernel_source_hash(tmp_path) != h0


def test_configure_sets_the_folder_unless_the_user_did(tmp_path):
    """In a fresh interpreter: ``import flexsim`` points NUMBA_CACHE_DIR into the cache home
    (under the hash of flexsim/model), keeps a user's own NUMBA_CACHE_DIR, and prunes old
    folders to ``KEEP`` but those in use (touched within ``IN_USE_S``)."""
    home = tmp_path / "cache"
    old = home / "flexsim" / "numba"
    for i in range(_cache.KEEP + 2):
        (old / f"{i:012x}").mkdir(parents=True)
        os.utime(old / f"{i:012x}", (1e9 + i, 1e9 + i))
    (old / "not-ours").mkdir()
    recent = [old / f"e{i:011x}" for i in range(_cache.KEEP + 1)]
    for i, p in enumerate(recent):      # more than KEEP started on a minute ago by other
        p.mkdir()                       # processes (other checkouts): in use, all kept
        os.utime(p, (os.path.getmtime(old) - 60 + i,) * 2)
    code = "import flexsim, os; print(os.environ['NUMBA_CACHE_DIR'])"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(home)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.strip()
    from pathlib import Path

    import flexsim

    want = old / _cache.kernel_source_hash(Path(flexsim.__file__).parent / "model")
    assert Path(out) == want and want.is_dir()
    kept = sorted(p.name for p in old.iterdir())
    assert kept == sorted([want.name, "not-ours"] + [p.name for p in recent])
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == str(tmp_path / "mine")
