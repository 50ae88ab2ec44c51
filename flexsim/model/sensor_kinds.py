"""The kinds of distributed sensor (Section V, Eqs. 59-63): one record per kind (issue 22).

A distributed sensor at x on a link reads a derivative of the link's deflection there,
y = u^{(d)}(x) = φ_a^{(d)}(x) u_a on the modal engines (``flexsim.sensing.output_matrix``,
linear in the modal coordinates), and the same quantity of the exact engine's element polygon
(``flexsim.drivers.exact_run.EXACT_READINGS``):

``deflection``  d = 0, u(x) [m]
``slope``       d = 1, u'(x) [rad] (the paper's strain sensor, Eq. 59)
``curvature``   d = 2, u''(x) [1/m] (what a strain gauge reads: ε = −y u'')

The schema's ``sensors[].kind`` (with ``encoder``, the joint's), the output matrices, the
log's units and the exact engine's readings read ``SENSOR_KINDS``.  A new kind: its record
here and its reading on the exact engine (``EXACT_READINGS``), plus docs and tests.  Physics
only: this module imports nothing.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SensorKind:
    """One kind of distributed sensor: its ``name`` (the scenario's ``kind``), the order
    ``deriv`` of the derivative of the deflection it reads, and the ``unit`` of its reading
    (its rate's is ``unit + "/s"``)."""

    name: str
    deriv: int
    unit: str


#: every distributed sensor kind, in the order the schema lists them (after ``encoder``)
SENSOR_KINDS: dict[str, SensorKind] = {k.name: k for k in (
    SensorKind("slope", 1, "rad"),
    SensorKind("deflection", 0, "m"),
    SensorKind("curvature", 2, "1/m"),
)}
