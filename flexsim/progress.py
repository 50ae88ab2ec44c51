"""Progress of long computations, for the command line's bar (% and ETA) (issue 24, item 7).

The library reports, the CLI draws.  A computation calls ``report(fraction)`` at points it
passes anyway (``flexsim.rk4.run_steps``: every ``max(record_every, 50)`` steps, where it checks
divergence; ``flexsim.plots.animate``: every frame); the CLI installs a sink with
``reporting(sink)`` for the length of a command, only on a terminal.  Without a sink a report
costs one context-variable read.  ``phase(lo, hi)`` maps the fractions of a part of the work
(``verify``'s two engines) onto [lo, hi] of the whole.

Compiled whole-run kernels (the open-loop modal chains, the single link's numba kernel) run in
one call and report only their end; the Python-stepped ones (closed loops, the exact engine,
prescribed motion) and animations report as they go.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar

Sink = Callable[[float], None]
_SINK: ContextVar[Sink | None] = ContextVar("flexsim_progress", default=None)


def report(fraction: float) -> None:
    """The current computation is ``fraction`` (0..1) done."""
    sink = _SINK.get()
    if sink is not None:
        sink(min(max(float(fraction), 0.0), 1.0))


@contextmanager
def reporting(sink: Sink | None) -> Iterator[None]:
    """Send the reports made inside the block to ``sink`` (None: to nobody)."""
    token = _SINK.set(sink)
    try:
        yield
    finally:
        _SINK.reset(token)


@contextmanager
def phase(lo: float, hi: float) -> Iterator[None]:
    """Inside the block, fractions 0..1 report as lo..hi of the enclosing sink's."""
    outer = _SINK.get()
    if outer is None:
        yield
        return
    with reporting(lambda f: outer(lo + (hi - lo) * f)):
        yield
    outer(hi)
