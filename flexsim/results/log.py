"""The run log: named arrays (time first, SI units) and their HDF5 file (DESIGN.md, "Log").

Files are written atomically: to a temporary file in the target folder, then renamed over the
target, so a failed or interrupted run never leaves a half-written log (the policy and its
guarantees: ``flexsim.results.outputs``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import h5py
import numpy as np

from flexsim._version import __version__
from flexsim.results.outputs import atomic_target as _atomic_target
from flexsim.results.outputs import atomic_write


@dataclass(frozen=True)
class Log:
    """Datasets by HDF5 path (``energy/work``) with their units, and root attributes."""

    data: dict[str, np.ndarray]
    units: dict[str, str]
    attrs: dict[str, object] = field(default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key]

    def __repr__(self) -> str:
        """A short summary (``print(log)``): name, records, time span, datasets with their
        shapes and units, not the arrays themselves."""
        t = self.data.get("time")
        n = int(np.size(t)) if t is not None else 0
        span = (f", t = {float(t[0]):g} … {float(t[-1]):g} s" if n else "")
        state = "" if self.attrs.get("complete", True) in (True, 1) else ", incomplete"
        shown = []
        for key, arr in self.data.items():
            unit = self.units.get(key, "")
            shape = "×".join(str(d) for d in np.shape(arr)) or "scalar"
            shown.append(f"{key} ({shape}{', ' + unit if unit else ''})")
        name = self.attrs.get("name", "")
        return (f"Log({str(name)!r}, {n} records{span}{state}; {len(shown)} datasets: "
                + ", ".join(shown) + ")")


def atomic_target(path: Path, suffix: str):
    """A new temporary file beside ``path`` (``flexsim.results.outputs.atomic_target``: the target
    is
    checked first, stale temporary files of dead writers are removed); the caller renames it
    with ``os.replace``, or uses ``flexsim.results.outputs.atomic_write``."""
    return _atomic_target(path, suffix)


def write_log(log: Log, path: str | Path) -> Path:
    """Write ``log`` to an HDF5 file atomically; returns the path.

    An exception or Ctrl-C during the write leaves ``path`` as it was and no temporary file
    (``flexsim.results.outputs.atomic_write``); the KeyboardInterrupt is re-raised."""

    def write(tmp: Path) -> None:
        with h5py.File(tmp, "w") as fh:
            for key, arr in log.data.items():
                ds = fh.create_dataset(key, data=np.asarray(arr, dtype=np.float64))
                ds.attrs["units"] = log.units[key]
            for key, val in log.attrs.items():
                fh.attrs[key] = val
            fh.attrs["flexsim_version"] = __version__
            fh.attrs["created"] = datetime.now(timezone.utc).isoformat(timespec="seconds")

    return atomic_write(Path(path), write, ".tmp")


def read_log(path: str | Path) -> Log:
    """Read a log written by ``write_log``, validated first (``flexsim.results.logcheck``: a
    regular file, no external or virtual storage, numbers only, a size that fits in memory, a
    proper ``time`` series); raises ``ScenarioError("LOG", ...)``."""
    from flexsim.results.logcheck import read_checked

    data, units, attrs = read_checked(path, "LOG")
    return Log(data, units, attrs)
