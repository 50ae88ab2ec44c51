"""Frequencies against rotation speed (flexsim.analysis.modes, `flexsim modes`): issue #6,
item 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from flexsim.analysis.modes import (
    in_plane_frequencies,
    out_of_plane_frequencies,
    out_of_plane_integrals,
    stiffening_matrix,
)
from flexsim.model.beam import beam_modes
from flexsim.model.integrals import modal_integrals
from tests.conftest import ROOT

# βL of the clamped-free and pinned-free beams (roots of 1 + cos cosh = 0, tan = tanh)
BL_CLAMPED = [1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349]
BL_PINNED = [3.9266023120, 7.0685827503, 10.2101761242, 13.3517687778]
# Hamza-Cherif & Houmat (2004), Table 2: rotating cantilever, out-of-plane λ_1 at μ = 2..10
MU = [2.0, 4.0, 6.0, 8.0, 10.0]
HAMZA_CHERIF = [4.1373, 5.5850, 7.3603, 9.2568, 11.2023]


def _unit(shape: str, n: int):
    """Modal integrals of a unit beam (m = L = EI = 1): λ = ω, μ = Ω."""
    return modal_integrals(beam_modes(shape, n, 1.0, 1.0, 1.0))


def test_rest_locked_clamped_is_the_cantilever():
    w = in_plane_frequencies(_unit("clamped-free", 6), [0.0], joint="locked")[0]
    np.testing.assert_allclose(w[:4], np.square(BL_CLAMPED), rtol=1e-9)


def test_rest_free_joint_is_the_pinned_beam():
    """Pinned-free functions (f = 0) give the pinned beam exactly; clamped-free functions with
    the rigid rotation eliminated converge to it from above (Rayleigh-Ritz)."""
    w = in_plane_frequencies(_unit("pinned-free", 6), [0.0], joint="free")[0]
    np.testing.assert_allclose(w[:4], np.square(BL_PINNED), rtol=1e-8)
    w_c = in_plane_frequencies(_unit("clamped-free", 12), [0.0], joint="free")[0]
    assert np.all(w_c[:3] >= np.square(BL_PINNED[:3]) * (1 - 1e-12))
    np.testing.assert_allclose(w_c[:3], np.square(BL_PINNED[:3]), rtol=1e-3)


def test_rest_out_of_plane_is_the_cantilever():
    w = out_of_plane_frequencies(out_of_plane_integrals(1.0, 1.0, 1.0, 6), [0.0])[0]
    np.testing.assert_allclose(w[:4], np.square(BL_CLAMPED), rtol=1e-9)


def test_hamza_cherif_out_of_plane_lambda1_converged():
    lam = {n: out_of_plane_frequencies(out_of_plane_integrals(1.0, 1.0, 1.0, n), MU)[:, 0]
           for n in (4, 8, 12)}
    # converged in the mode count to 1e-3 relative (Ritz: from above, monotone)
    assert np.all(np.abs(lam[8] / lam[12] - 1) < 1e-3)
    assert np.all(lam[4] >= lam[8] - 1e-12) and np.all(lam[8] >= lam[12] - 1e-12)
    np.testing.assert_allclose(lam[12], HAMZA_CHERIF, rtol=1e-4)


def test_in_plane_equals_out_of_plane_minus_mu_squared():
    """λ_in² = λ_out² − μ² for the rotating cantilever (k + (h − m)Ω² vs k + hΩ², m = I)."""
    ints = _unit("clamped-free", 10)
    lin = in_plane_frequencies(ints, MU, joint="locked")
    lout = out_of_plane_frequencies(ints, MU)
    np.testing.assert_allclose(lin**2, lout**2 - np.square(MU)[:, None], rtol=1e-9)


def test_conventional_model_loses_its_first_mode_at_omega_1():
    """S = m (no stiffening): λ² = λ_0² − μ², unstable (NaN) beyond the first frequency."""
    ints = modal_integrals(beam_modes("clamped-free", 4, 10.0, 1.2, 14000.0))
    S = stiffening_matrix(ints, stiffening=False, softening=True)
    w0 = in_plane_frequencies(ints, [0.0], S)[0]
    assert w0[0] == pytest.approx(3.80, abs=5e-3)  # the 3.80 rad/s
    speeds = [1.0, 3.0, 3.79, 3.81, 6.0]
    w = in_plane_frequencies(ints, speeds, S)
    for i, W in enumerate(speeds):
        expect = np.sqrt(np.where(w0**2 > W**2, w0**2 - W**2, np.nan))
        np.testing.assert_allclose(w[i], expect, rtol=1e-9)
    assert np.isnan(w[3:, 0]).all() and np.isfinite(w[:3, 0]).all()
    lin = in_plane_frequencies(ints, speeds, stiffening_matrix(ints, False, False))
    np.testing.assert_allclose(lin, np.broadcast_to(w0, lin.shape), rtol=1e-12)


def _cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flexsim.cli", *args], capture_output=True,
                          text=True, cwd=cwd)


def test_cli_modes_json_and_plots(tmp_path):
    sc = ROOT / "scenarios" / "spinup_6_stiffening.yaml"
    r = _cli("modes", str(sc), "--speed", "0:10:3", "--json", "--out", str(tmp_path / "c"))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert list(d) == ["speed", "in_plane", "out_of_plane", "warnings"]
    assert d["speed"] == [0.0, 5.0, 10.0]
    ints = modal_integrals(beam_modes("clamped-free", 4, 10.0, 1.2, 14000.0))
    np.testing.assert_allclose(d["in_plane"], in_plane_frequencies(ints, [0, 5, 10]), rtol=1e-12)
    np.testing.assert_allclose(d["out_of_plane"], out_of_plane_frequencies(ints, [0, 5, 10]),
                               rtol=1e-12)
    assert (tmp_path / "c_campbell.png").stat().st_size > 1000
    assert (tmp_path / "c_campbell_nondim.png").stat().st_size > 1000


def test_cli_modes_unstable_is_null_and_bad_speed_exits_2(tmp_path):
    sc = ROOT / "scenarios" / "spinup_6_conventional.yaml"
    r = _cli("modes", str(sc), "--speed", "2,6", "--json", "--no-plots")
    d = json.loads(r.stdout)
    assert d["in_plane"][0][0] == pytest.approx(np.sqrt(3.7977**2 - 4.0), rel=1e-3)
    assert d["in_plane"][1][0] is None
    r = _cli("modes", str(sc), "--speed", "1:2", "--no-plots", cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip().startswith("error: --speed:") and len(r.stderr.splitlines()) == 1
    assert not any(tmp_path.iterdir())
