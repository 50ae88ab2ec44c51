"""flexsim linearize: A, B against the simulator's nonlinear right-hand side, poles against the
beam's tabulated roots and the rotating-link frequencies, C against the logged encoder."""

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io
from scipy.linalg import eigh
from typer.testing import CliRunner

import flexsim
from flexsim.analysis.linearize import linearize
from flexsim.cli import app
from flexsim.model.single_link import rhs

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "scenarios" / "seed_open_loop.yaml"
SPIN = ROOT / "scenarios" / "spinup_6_stiffening.yaml"  # clamped-free: f ≠ 0 couples θ and u
LAM_PINNED = np.array([3.92660231, 7.06858275, 10.21017612])  # tan λ = tanh λ (Blevins)


def _elastic(poles: np.ndarray) -> np.ndarray:
    return np.sort(poles.imag[poles.imag > 1e-6])


def test_poles_at_rest_are_the_pinned_free_frequencies():
    lm = linearize(flexsim.load_scenario(SEED), 0.0)
    w = LAM_PINNED**2 * np.sqrt(756.65 / (4.015 * 3.657**4))
    np.testing.assert_allclose(_elastic(lm.poles()), w, rtol=1e-7)
    assert np.abs(lm.poles().real).max() < 1e-9
    assert np.sum(np.abs(lm.poles()) < 1e-9) == 2  # rigid rotation: double zero


@pytest.mark.parametrize("speed", [2.0, 6.0, 12.0])
def test_poles_in_steady_rotation(speed):
    sc = flexsim.load_scenario(SEED)
    ig = flexsim.build_model(sc).integrals
    assert np.abs(ig.f).max() < 1e-12  # pinned-free: θ decouples, ω² = eig(k + (h − m)Ω², m)
    ref = np.sqrt(eigh(ig.k + (ig.h - ig.m) * speed**2, ig.m, eigvals_only=True))
    np.testing.assert_allclose(_elastic(linearize(sc, speed).poles()), ref, rtol=1e-9)


def test_poles_match_flexsim_modes_with_coupling():
    from flexsim.analysis.modes import in_plane_frequencies

    sc = flexsim.load_scenario(SPIN)
    ig = flexsim.build_model(sc).system.integrals
    assert np.abs(ig.f).max() > 0.1
    w = in_plane_frequencies(ig, [6.0], joint="free")[0]
    np.testing.assert_allclose(_elastic(linearize(sc, 6.0).poles()), w, rtol=1e-9)


@pytest.mark.parametrize("path, speed", [(SEED, 0.0), (SEED, 4.0), (SPIN, 6.0)])
def test_A_B_are_the_jacobian_of_the_simulator(path, speed):
    sc = flexsim.load_scenario(path)
    system = flexsim.build_model(sc)
    model = getattr(system, "system", system).model
    N = model.n_modes
    lm = linearize(sc, speed)
    T = np.zeros(1)
    f = rhs(model, lambda t, tm: T)
    x0 = np.zeros(2 * N + 3)
    x0[N + 1] = speed

    def xdot(x, tau):
        T[0] = tau
        return f(0.0, np.concatenate([x, [0.0]])[:, None].copy(), 0.0)[:-1, 0]

    eps = 1e-6
    J = np.column_stack([(xdot(x0[:-1] + eps * e, 0.0) - xdot(x0[:-1] - eps * e, 0.0)) / (2 * eps)
                         for e in np.eye(2 * N + 2)])
    Bn = (xdot(x0[:-1], eps) - xdot(x0[:-1], -eps)) / (2 * eps)
    scale = np.abs(lm.A).max()
    np.testing.assert_allclose(lm.A, J, atol=1e-6 * scale)
    np.testing.assert_allclose(lm.B[:, 0], Bn, atol=1e-6 * np.abs(lm.B).max())


def test_encoder_rows_reproduce_the_logged_q():
    sc = flexsim.load_scenario(SEED, ["simulation.duration=0.2"])
    log = flexsim.simulate(sc)
    lm = linearize(sc)
    X = np.hstack([log["theta"], log["modal"], log["theta_dot"], log["modal_dot"]])
    y = X @ lm.C.T
    np.testing.assert_allclose(y[:, 0], log["q"][:, 0], atol=1e-12)
    np.testing.assert_allclose(y[:, 1], log["q_dot"][:, 0], atol=1e-12)


def test_sensor_outputs():
    sc = flexsim.load_scenario(ROOT / "scenarios" / "closed_loop_fig9_rigid_frame.yaml")
    lm = linearize(sc)
    assert lm.outputs == ("q", "q_dot", "slope@0", "slope@0_dot")
    modes = flexsim.build_model(sc).system.modes
    np.testing.assert_allclose(lm.C[2, 1:4], modes.phi(np.array([0.0]), 1)[:, 0])
    np.testing.assert_allclose(lm.C[2, 1:4], lm.C[0, 1:4])  # slope at the pin = φ'(0)
    assert lm.D.shape == (4, 1) and not lm.D.any()


def test_cli_writes_h5_and_mat(tmp_path):
    out = tmp_path / "lin.mat"
    r = CliRunner().invoke(app, ["linearize", str(SEED), "--speed", "3", "--out", str(out),
                                 "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert sorted(Path(p).name for p in d["files"]) == ["lin.h5", "lin.mat"]
    ref = linearize(flexsim.load_scenario(SEED), 3.0)
    m = scipy.io.loadmat(out)
    with h5py.File(tmp_path / "lin.h5") as fh:
        for key in "ABCD":
            np.testing.assert_array_equal(m[key], getattr(ref, key))
            np.testing.assert_array_equal(fh[key][()], getattr(ref, key))
        assert fh.attrs["outputs"] == "q,q_dot"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lin.h5", "lin.mat"]


@pytest.mark.parametrize("args, key", [
    (("--speed", "nan"), "--speed"), (("--out", "x.txt"), "--out"),
    ((str(ROOT / "scenarios" / "planar_two_link.yaml"), "--speed", "inf"), "--speed")])
def test_cli_errors(tmp_path, args, key):
    scen = [] if args[0].endswith(".yaml") else [str(SEED)]
    argv = ["linearize", *scen, *args]
    if "--out" not in args:
        argv += ["--out", str(tmp_path / "l.h5")]
    else:
        argv[argv.index("x.txt")] = str(tmp_path / "x.txt")
    r = CliRunner().invoke(app, argv)
    assert r.exit_code == 2 and r.stderr.startswith(f"error: {key}:"), r.output
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("speed", [0.0, 6.0])
def test_python_control_poles_from_the_written_file_match_flexsim_modes(tmp_path, speed):
    """The file `flexsim linearize` writes, read back into python-control, has the poles ±iω of
    `flexsim modes --json` (the free joint: no torque) and the rigid rotation's double zero."""
    import control  # python-control, in the test extra

    runner = CliRunner()
    out = tmp_path / "lin.h5"
    r = runner.invoke(app, ["linearize", str(SEED), "--speed", f"{speed:g}", "--out", str(out)])
    assert r.exit_code == 0, r.output
    with h5py.File(out) as fh:
        A, B, C, D = (fh[k][()] for k in "ABCD")
    sys_ = control.ss(A, B, C, D)
    assert (sys_.ninputs, sys_.noutputs, sys_.nstates) == (1, 2, 8)
    poles = np.asarray(control.poles(sys_))
    r = runner.invoke(app, ["modes", str(SEED), "--speed", f"{speed:g}", "--joint", "free",
                            "--json", "--no-plots"])
    assert r.exit_code == 0, r.output
    w = np.array(json.loads(r.stdout)["in_plane"][0])
    assert w.size == 3 and np.all(w > 0)
    expect = np.sort(np.concatenate([1j * w, -1j * w, [0.0, 0.0]]).imag)
    np.testing.assert_allclose(np.sort(poles.imag), expect, rtol=1e-9, atol=1e-6)
    assert np.abs(poles.real).max() < 1e-6 * w.max()
    assert np.sum(np.abs(poles) < 1e-6) == 2


def test_chain_poles_equal_the_chain_frequencies():
    # at rest in the straight configuration the elastic poles are ±iω of the chain's own
    # generalised eigenproblem (independent: K from the link stiffness, not a Jacobian of G),
    # and the two rigid coordinates give zeros; checked through python-control
    import control

    from flexsim.analysis.linearize import linearize
    from flexsim.build import build
    from flexsim.build_chain import chain_frequencies
    from flexsim.scenario import load_scenario
    sc = load_scenario("scenarios/planar_two_link.yaml")
    lm = linearize(sc)
    s = build(sc)
    w = chain_frequencies(s.model, s.x0[:, :s.model.n])
    poles = control.ss(lm.A, lm.B, lm.C, lm.D).poles()
    el = np.sort(np.abs(poles.imag[poles.imag > 1e-6]))
    np.testing.assert_allclose(el, np.sort(w), rtol=1e-8)
    assert np.sum(np.abs(poles) < 1e-6) == 4
    # the encoder rows reproduce the chain's Eq. 27 reading of a random state
    from flexsim.model.chain import outputs
    y = np.random.default_rng(2).normal(size=s.model.n) * 0.01
    x = np.concatenate([y, np.zeros_like(y)])
    np.testing.assert_allclose((lm.C @ x)[:2], outputs(s.model, y[None])["q"][0], atol=1e-14)
