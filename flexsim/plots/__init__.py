"""Figures (PNG) of run logs, sweeps and Campbell diagrams.

Every plot module builds its figures first (``*_figures(...) -> dict[name, Figure]``, easy to
test: each axis has its labels) and then writes them as ``<stem>_<name>.png``
(``flexsim.plots.base.save_figures``).  Importing this package does not import matplotlib: the
modules below do, when a figure is drawn.

=================  ==========================================================================
``base``           shared helpers: saving, titles citing the paper's figures, time axes
``single_link``    Figs. 5-8 of the paper for the single link (``plot_log``)
``chain``          joint angles, tips, torques, energies and arm shapes of a chain
``closed_loop``    tracking, torques and modal estimates of a closed loop (Figs. 9-11)
``campbell``       frequencies against speed (``flexsim modes``)
``sweep``          metric maps and lines over a sweep's varied keys
``animate``        the deformed arm over time (GIF / MP4)
=================  ==========================================================================
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def plot_run(log: Any, stem: Path) -> list[Path]:
    """Write the figures of a run log (``flexsim run``, ``flexsim plot``) as ``<stem>_*.png``:
    the chain's figures for a chain log, the closed loop's for a closed loop, else the single
    link's; return their paths.  A diverged log is drawn up to where it diverged, marked
    (``flexsim.plots.base.finite_part``)."""
    from flexsim.plots.base import finite_part
    from flexsim.results.logcheck import log_layout

    log = finite_part(log)
    if log_layout(log.attrs) == "chain":
        from flexsim.plots.chain import plot_chain

        return plot_chain(log, Path(stem))
    if log.attrs.get("closed_loop"):
        from flexsim.plots.closed_loop import plot_closed_loop

        return plot_closed_loop(log, Path(stem))
    from flexsim.plots.single_link import plot_log

    return plot_log(log, Path(stem))
