"""What a log's numbers are measured against, named in the log itself (issue 24).

Two root attributes every run log carries (``flexsim.system.run_system`` adds them):

``tip_deflection_frame``  the reference line of ``tip_deflection`` (and ``_out``): ``mean-axis``
                          for pinned-free and free-free functions (the link's frame is its
                          mean line: the deflection carries no rigid rotation about the joint,
                          ∫ ρ x u dx = 0, Eq. 6), ``root-tangent`` for clamped-free and
                          clamped-loaded ones (the frame is the tangent at the joint: the
                          defaults with orientation constraints).  One value when every link
                          agrees, else one per link, comma-separated (``mean-axis,root-tangent``).
                          The same scenario therefore gives a different tip deflection on the
                          defaults (root tangent) than with the paper's pinned-free functions
                          (mean axis), by the frame angle between the two lines; the vibration
                          energy does not change (``flexsim.model.energy``).
``modal_coordinates``     the names of the ``modal`` / ``modal_dot`` columns in their order:
                          ``<link>_<in|out>_<k>`` (``1_in_1``, ``1_in_2``, ``1_out_1``,
                          ``2_in_1``, ...); absent when the run has none (the exact engine,
                          rigid links).  ``flexsim export`` names the CSV columns by these and by
                          ``coordinates`` (``theta_psi``, ``torque_theta1``, ...).
"""

from __future__ import annotations

from typing import Any

from flexsim.model.beam import SHAPE_DEFS

#: reference line of the tip deflection by admissible functions
FRAME_OF_SHAPE = {name: d.frame for name, d in SHAPE_DEFS.items()}


def tip_deflection_frames(shapes: Any) -> tuple[str, ...]:
    """The reference line of each link's in-plane tip deflection (module docstring), from
    the links' in-plane functions (``flexsim.model.beam.link_shapes``)."""
    return tuple(FRAME_OF_SHAPE[s] for s in shapes)


def modal_names(spec: Any) -> tuple[str, ...]:
    """``<link>_<in|out>_<k>`` of every modal coordinate in the log's order (link by link,
    in-plane then out-of-plane); empty for the exact engine."""
    from flexsim.scenario.kind import exact_engine  # (pydantic: not for ``flexsim report``)

    if exact_engine(spec):
        return ()
    out: list[str] = []
    for j, link in enumerate(spec.links):
        out += [f"{j + 1}_in_{k + 1}" for k in range(link.modes)]
        out += [f"{j + 1}_out_{k + 1}" for k in range(link.modes_out)]
    return tuple(out)


def label_attrs(spec: Any, shapes: Any, log: Any = None) -> dict[str, str]:
    """The attributes of the module docstring for a run of ``spec`` whose links have the
    in-plane functions ``shapes``; ``modal_coordinates`` only where the log's ``modal``
    dataset has as many columns (the closed-form single link's paper layout, the chains)."""
    frames = tip_deflection_frames(shapes)
    attrs = {"tip_deflection_frame": frames[0] if len(set(frames)) == 1 else ",".join(frames)}
    names = modal_names(spec)
    modal = None if log is None else log.data.get("modal")
    if names and (modal is None or (getattr(modal, "ndim", 0) == 2
                                    and modal.shape[1] == len(names))):
        attrs["modal_coordinates"] = ",".join(names)
    return attrs


def frame_words(frame: str) -> str:
    """``mean-axis`` -> "mean axis"; per link: "link 1 mean axis, link 2 root tangent"."""
    parts = [p.replace("-", " ") for p in str(frame).split(",") if p]
    if len(parts) <= 1:
        return parts[0] if parts else "?"
    return ", ".join(f"link {j + 1} {p}" for j, p in enumerate(parts))
