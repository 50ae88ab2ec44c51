"""Bounds of the command-line options and the Python API's arguments, one set for both
(issue #25): a value outside raises ``ScenarioError(key, one line)`` before any work, ``key``
being the CLI option (``--speed``, ``--tolerance``) that the API argument corresponds to.

=====================  =====================================================================
speed Ω                finite, \\|Ω\\| <= ``MAX_RATE`` (1e4 rad/s, the scenario rates' bound)
Campbell speeds        finite, 0 <= Ω <= ``MAX_RATE``, at most ``MAX_SPEEDS`` (10,000)
tolerances             finite and > 0 (``verify --tolerance``, ``sweep --verify-tolerance``)
mode counts            whole numbers 1 .. ``MAX_MODES`` (50); ``converge`` also 0
seeds                  whole numbers 0 .. 2⁶⁴ − 1 (numpy's generator takes no negative seed)
beam data (table1)     the scenario bounds of length, mass_per_length and EI
=====================  =====================================================================
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.scenario.schema import (
    MAX_EI,
    MAX_LENGTH,
    MAX_MASS_PER_LENGTH,
    MAX_MODES,
    MAX_RATE,
    MIN_EI,
    MIN_LENGTH,
    MIN_MASS_PER_LENGTH,
)

MAX_SPEEDS = 10_000
MAX_SEED = 2**64 - 1


def _real(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ScenarioError(key, f"must be a number, got {value!r}")
    try:
        return float(value)
    except OverflowError:
        raise ScenarioError(key, f"must be a finite number, got {value!r}") from None


def check_speed(value: Any, key: str = "--speed") -> float:
    """A rotation rate Ω [rad/s]: finite, within ±``MAX_RATE``."""
    v = _real(value, key)
    if not math.isfinite(v) or abs(v) > MAX_RATE:
        raise ScenarioError(key, f"must be a finite rate within ±{MAX_RATE:g} rad/s, got {v:g}")
    return v


def check_speeds(values: Any, key: str = "--speed") -> np.ndarray:
    """Campbell speeds [rad/s]: 1 .. ``MAX_SPEEDS`` finite values in [0, ``MAX_RATE``]."""
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise ScenarioError(key, "speeds must be numbers") from None
    if arr.size < 1:
        raise ScenarioError(key, "give at least one speed")
    if arr.size > MAX_SPEEDS:
        raise ScenarioError(key, f"at most {MAX_SPEEDS} speeds, got {arr.size}")
    if not np.isfinite(arr).all() or (arr < 0).any() or (arr > MAX_RATE).any():
        raise ScenarioError(key, f"speeds must be finite, >= 0 and <= {MAX_RATE:g} rad/s")
    return arr


def check_tolerance(value: Any, key: str = "--tolerance") -> float:
    """A verification tolerance (a scaled deviation): finite and > 0."""
    v = _real(value, key)
    if not math.isfinite(v) or v <= 0:
        raise ScenarioError(key, f"must be a finite number > 0, got {v:g}")
    return v


def check_count(value: Any, key: str, lo: int, hi: int, what: str = "") -> int:
    """A whole number in [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ScenarioError(key, f"must be a whole number{what}, got {value!r}")
    if not lo <= int(value) <= hi:
        raise ScenarioError(key, f"must be between {lo} and {hi}{what}, got {value}")
    return int(value)


def check_modes(value: Any, key: str = "--modes", lo: int = 1) -> int:
    return check_count(value, key, lo, MAX_MODES)


def check_seed(value: Any, key: str = "--seed") -> int:
    return check_count(value, key, 0, MAX_SEED)


def check_beam(length: Any, mass_per_length: Any, EI: Any) -> None:
    """The beam data of ``table1``: the scenario bounds of links[i].length, mass_per_length,
    EI (``--length``, ``--mass``, ``--EI``)."""
    for key, v, lo, hi in (("--length", length, MIN_LENGTH, MAX_LENGTH),
                           ("--mass", mass_per_length, MIN_MASS_PER_LENGTH, MAX_MASS_PER_LENGTH),
                           ("--EI", EI, MIN_EI, MAX_EI)):
        x = _real(v, key)
        if not (math.isfinite(x) and lo <= x <= hi):
            raise ScenarioError(key, f"must lie in [{lo:g}, {hi:g}], got {x:g}")
