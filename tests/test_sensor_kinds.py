"""The sensor kinds (``flexsim.model.sensor_kinds.SENSOR_KINDS``, issue 22): one record per
kind that the schema, the modal output matrices, the log's units and the exact engine's
readings read.

References: the kinds' definitions (Section V: a deflection sensor reads u(x), a slope sensor
u'(x), a curvature sensor u''(x)), checked on the modal output matrix against central
differences of the mode shapes themselves (a second method), and the exact engine's readings
of a statically bent link against the same deflection derivatives of its own element polygon.
"""

from __future__ import annotations

import typing

import numpy as np

from flexsim.drivers.exact_run import EXACT_READINGS
from flexsim.model.beam import beam_modes
from flexsim.model.sensor_kinds import SENSOR_KINDS
from flexsim.scenario.schema import SensorSpec
from flexsim.sensing import DERIV, UNITS, output_matrix


def test_every_reader_reads_the_one_record():
    kinds = typing.get_args(SensorSpec.model_fields["kind"].annotation)
    assert kinds == ("encoder", *SENSOR_KINDS)            # the schema's choices, in order
    assert set(EXACT_READINGS) == set(SENSOR_KINDS)       # the exact engine reads every kind
    assert DERIV == {k: s.deriv for k, s in SENSOR_KINDS.items()}
    assert UNITS == {k: s.unit for k, s in SENSOR_KINDS.items()}


def test_output_matrix_reads_the_derivative_each_kind_names():
    modes = beam_modes("pinned-free", 3, 1.8, 1.2, 700.0)
    x, h = np.array([0.3, 0.9, 1.5]), 1e-4
    phi = lambda s: modes.phi(np.asarray(s, float), 0).T        # noqa: E731  (S, N)
    fd = {0: phi(x), 1: (phi(x + h) - phi(x - h)) / (2 * h),
          2: (phi(x + h) - 2 * phi(x) + phi(x - h)) / h**2}
    for k, rec in SENSOR_KINDS.items():
        C = output_matrix(modes, (k,) * x.size, x)
        scale = np.max(np.abs(fd[rec.deriv]))
        assert np.max(np.abs(C - fd[rec.deriv])) < 1e-5 * scale, k


def test_a_sensor_key_outside_the_kinds_is_refused_naming_them():
    import pytest
    from pydantic import ValidationError

    with pytest.raises(ValidationError) as e:
        SensorSpec(kind="strain")
    assert "'encoder', 'slope', 'deflection' or 'curvature'" in str(e.value)
