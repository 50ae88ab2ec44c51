"""Linear state-space models about rest or steady rotation, for control design.

Chains go through ``linearize_chain`` (numerical Jacobians of the chain engine); the single
link has the closed form below.

About the steady rotation θ̇ = Ω, u = u̇ = 0 with no torque (an equilibrium of Eqs. 54-55 for any
Ω; Ω = 0 is rest) the equations of ``flexsim.model.single_link`` are, to first order in the
perturbations (the Coriolis term 2 θ̇ uSu̇ and the uSu inertia are second order),

    M₀ ÿ + K(Ω) y = b T,    y = [θ, u],   M₀ = [[I_1, fᵀ], [f, m]],
    K(Ω) = blkdiag(0, k − S Ω²),   b = [1, φ'(0)],   S = m − h (the scenario's model flags),

so with the state x = [θ, u, θ̇ − Ω, u̇] (θ measured from the rotating reference Ω t) and the joint
torque as the input

    A = [[0, I], [−M₀⁻¹K, 0]],   B = [[0], [M₀⁻¹ b]].

Outputs: the encoder q = θ + φ'(0)·u and its rate q̇, then each configured distributed sensor
(``sensors``: slope, deflection or curvature at x_i, ``flexsim.sensing.output_matrix``) and its
rate; D = 0.  The elastic eigenvalues of A are ±iω with ω² the eigenvalues of k − SΩ² against
the free-joint reduced mass m − f fᵀ/I_1 (``flexsim modes --joint free``); the rigid rotation
gives a double zero.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import h5py
import numpy as np

from flexsim.errors import ScenarioError
from flexsim.scenario import Scenario
from flexsim.scenario.bounds import check_speed
from flexsim.sensing import UNITS, output_matrix


@dataclass(frozen=True)
class LinearModel:
    """ẋ = A x + B T, y = C x + D T; names and units of the states, input and outputs."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    speed: float
    states: tuple[str, ...]
    state_units: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    output_units: tuple[str, ...]
    name: str
    #: the generalised force G(y*, ẏ*) at the linearisation point, one per coordinate of y
    #: (N m on frame angles); zero at an equilibrium.  The model drops it (see ``warnings``).
    residual_force: np.ndarray | None = None
    warnings: tuple[str, ...] = ()

    def poles(self) -> np.ndarray:
        """Eigenvalues of A [1/s], sorted by imaginary part."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.lexsort((ev.real, ev.imag))]

    @property
    def is_equilibrium(self) -> bool:
        """Whether the linearisation point is an equilibrium (no residual force)."""
        return not self.warnings

    def to_statespace(self):
        """This model as a python-control ``StateSpace`` (``to_statespace``)."""
        return to_statespace(self)


def to_statespace(lm: LinearModel):
    """A python-control ``StateSpace`` of ``lm`` with its named inputs, states and outputs
    (``control.ss(A, B, C, D, inputs=..., outputs=..., states=..., name=...)``).

    Example::

        from flexsim.analysis.linearize import linearize, to_statespace
        sys = to_statespace(linearize(flexsim.load_scenario("scenarios/fig2_arm.yaml")))
        sys.input_labels    # ['T_psi', 'T_theta1', 'T_theta2']

    Needs python-control (``pip install control``; in flexsim's test extra): without it an
    ``ImportError`` says so."""
    try:
        import control
    except ImportError:
        raise ImportError("to_statespace needs python-control: pip install control") from None
    return control.ss(lm.A, lm.B, lm.C, lm.D, inputs=list(lm.inputs),
                      outputs=list(lm.outputs), states=list(lm.states),
                      name=lm.name or "flexsim")


def _equilibrium_warning(model, G0: np.ndarray, names: list[str], M: np.ndarray,
                         speed: float) -> tuple[str, ...]:
    """The warning for a linearisation point that is not an equilibrium (none if it is)."""
    g = float(np.max(np.abs(model.gravity))) if np.size(model.gravity) else 0.0
    scale = max(1.0, float(np.abs(M).max())) * max(1.0, speed**2, g)
    if not np.all(np.isfinite(G0)) or float(np.max(np.abs(G0), initial=0.0)) > 1e-9 * scale:
        r = len(names)
        rigid = np.abs(G0[:r])
        i = int(np.argmax(rigid)) if r else 0
        cause = "gravity" if g else "the steady rotation"
        where = (f" (|G| = {rigid[i]:.4g} N m on {names[i]})" if r and rigid[i] > 0 else "")
        return (f"the linearisation point is not an equilibrium: {cause} leaves a generalised "
                f"force there{where}; the model drops it (stored as residual_force in the "
                "files), as if a feed-forward torque held the arm",)
    return ()


def linearize(scenario: Scenario, speed: float = 0.0) -> LinearModel:
    """A, B, C, D of a single-link scenario about steady rotation at ``speed`` Ω [rad/s]."""
    from flexsim.analysis.modes import stiffening_matrix
    from flexsim.build import System, build
    from flexsim.scenario.kind import needs_chain

    speed = check_speed(speed, "--speed")        # the bound of scenario rates, as elsewhere
    spec = scenario.spec
    if needs_chain(spec):
        return linearize_chain(scenario, speed)
    bare = spec.model_copy(update={"input": None, "controller": None, "reference": None,
                                   "sensors": []})
    system = build(replace(scenario, spec=bare), modal=True)   # (the modal model of any engine)
    if not isinstance(system, System):  # pragma: no cover - needs_chain covers it
        raise ScenarioError("links", "linearize needs a single link")
    ig, modes = system.integrals, system.modes
    N = modes.n
    S = stiffening_matrix(ig, system.model.stiffening, system.model.softening)
    M0 = np.zeros((N + 1, N + 1))
    M0[0, 0], M0[0, 1:], M0[1:, 0], M0[1:, 1:] = ig.I_origin, ig.f, ig.f, ig.m
    K = np.zeros((N + 1, N + 1))
    K[1:, 1:] = ig.k - S * speed**2
    b = np.concatenate([[1.0], ig.dphi_root])
    Minv = np.linalg.inv(M0)
    n = N + 1
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ K
    B = np.zeros((2 * n, 1))
    B[n:, 0] = Minv @ b
    c_enc = np.concatenate([[1.0], ig.dphi_root])
    rows = [np.concatenate([c_enc, np.zeros(n)]), np.concatenate([np.zeros(n), c_enc])]
    outputs, units = ["q", "q_dot"], ["rad", "rad/s"]
    dist = [s for s in spec.sensors if s.kind != "encoder"]
    if dist:
        Cs = output_matrix(modes, [s.kind for s in dist], np.array([s.at for s in dist]))
        for i, s in enumerate(dist):
            row = np.concatenate([[0.0], Cs[i]])
            rows += [np.concatenate([row, np.zeros(n)]), np.concatenate([np.zeros(n), row])]
            tag = f"{s.kind}@{s.at:g}"
            outputs += [tag, f"{tag}_dot"]
            units += [UNITS[s.kind], f"{UNITS[s.kind]}/s"]
    C = np.array(rows)
    D = np.zeros((C.shape[0], 1))
    states = ("theta", *[f"u{a + 1}" for a in range(N)], "theta_dot",
              *[f"u{a + 1}_dot" for a in range(N)])
    sunits = ("rad", *["sqrt(kg) m"] * N, "rad/s", *["sqrt(kg) m/s"] * N)
    return LinearModel(A, B, C, D, float(speed), states, sunits, ("torque",), tuple(outputs),
                       tuple(units), scenario.name, np.zeros(n))


def linearize_chain(scenario: Scenario, speed: float = 0.0) -> LinearModel:
    """A, B, C, D of a chain about its initial configuration, at rest or in steady rotation.

    The point is y*, ẏ* = (ψ̇ = Ω with a base rotation, else every θ̇_j = Ω), q̇ = 0; with
    x = [y − y*, ẏ − ẏ*] and the joint torques as inputs,

        A = [[0, I], [−M⁻¹ ∂G/∂y, −M⁻¹ ∂G/∂ẏ]],   B = [[0], [M⁻¹ B(y*)]]

    from the chain engine's M, G, B (Eqs. 18-22; Jacobians by
    ``flexsim.analysis.modes.chain_jacobians``).
    Where G(y*, ẏ*) ≠ 0 (gravity, or a rotation that is not an equilibrium) the linearisation
    point is not an equilibrium: the model is still the Jacobian there and that constant force
    is dropped (as when gravity is compensated by a feedforward torque); it is kept as
    ``residual_force`` (also in the files) and ``warnings`` says so.  Outputs: the encoders
    (Eq. 27) and their rates, then each link's in-plane tip deflection and its rate
    (distributed sensors of chains are not wired here yet).
    """
    from flexsim.analysis.modes import (
        _inputs,
        _mass,
        chain_for_modes,
        chain_jacobians,
        layout,
        steady_rates,
    )
    from flexsim.model.chain import outputs
    from flexsim.model.plant import coordinate_names

    bare = scenario.spec.model_copy(update={"input": None, "controller": None,
                                            "reference": None, "sensors": []})
    model, y0 = chain_for_modes(bare)
    n = model.n
    yd = steady_rates(model, speed)
    G0, K, Cv = chain_jacobians(model, y0[0], yd)
    M = _mass(model, y0)[0]
    Minv = np.linalg.inv(M)
    Bm = _inputs(model, y0)[0]
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ K
    A[n:, n:] = -Minv @ Cv
    B = np.zeros((2 * n, Bm.shape[1]))
    B[n:] = Minv @ Bm
    E = np.eye(n)
    out = outputs(layout(model), E)   # linear maps (at q = 0 for the nonlinear chain)
    enc, tip = out["q"].T, out["tip_deflection"].T   # (p, n), (l, n)
    Z = np.zeros_like
    C = np.vstack([np.hstack([enc, Z(enc)]), np.hstack([Z(enc), enc]),
                   np.hstack([tip, Z(tip)]), np.hstack([Z(tip), tip])])
    p, nl = enc.shape[0], tip.shape[0]
    names = list(coordinate_names(model.base_rotation, len(model.links)))
    joints = [f"q_{nm}" for nm in names]
    outs = (joints + [f"{j}_dot" for j in joints] + [f"tip{j + 1}" for j in range(nl)]
            + [f"tip{j + 1}_dot" for j in range(nl)])
    ounits = ["rad"] * p + ["rad/s"] * p + ["m"] * nl + ["m/s"] * nl
    modal = [f"link{j + 1}_u{a + 1}" for j, L in enumerate(model.links) for a in range(L.N)]
    states = tuple(names + modal + [f"{x}_dot" for x in names + modal])
    sunits = tuple(["rad"] * len(names) + ["sqrt(kg) m"] * len(modal)
                   + ["rad/s"] * len(names) + ["sqrt(kg) m/s"] * len(modal))
    lm = LinearModel(A, B, C, np.zeros((C.shape[0], B.shape[1])), float(speed), states, sunits,
                     tuple(f"T_{nm}" for nm in names), tuple(outs), tuple(ounits),
                     scenario.name, np.asarray(G0, float).copy(),
                     _equilibrium_warning(model, np.asarray(G0, float), names, M, speed))
    return lm


def linear_outputs(path: str | Path) -> list[Path]:
    """The two files ``write_linear`` writes for ``path``: ``.h5`` first, then ``.mat``
    (``ScenarioError("--out")`` for another suffix)."""
    path = Path(path)
    if path.suffix.lower() not in (".h5", ".mat"):
        raise ScenarioError("--out", f"give a file ending in .h5 or .mat, got {path.name!r}")
    return [path.with_suffix(".h5"), path.with_suffix(".mat")]


def write_linear(lm: LinearModel, path: str | Path,
                 inputs: Sequence[str | Path] = ()) -> list[Path]:
    """Write ``path`` (.h5) and the MATLAB file beside it (.mat), or the reverse, as one
    atomic set (``flexsim.results.outputs.output_set``), after checking both names
    (``check_outputs``: neither one of ``inputs``, both regular writable files or new).

    Returns both paths (HDF5 first)."""
    from scipy.io import savemat

    from flexsim.results.outputs import atomic_write, check_outputs, output_set

    h5, mat = check_outputs(linear_outputs(path), inputs)

    def write_h5(tmp: Path) -> None:
        with h5py.File(tmp, "w") as fh:
            for key in ("A", "B", "C", "D"):
                fh.create_dataset(key, data=getattr(lm, key))
            for key in ("states", "state_units", "inputs", "outputs", "output_units"):
                fh.attrs[key] = ",".join(getattr(lm, key))
            fh.attrs["speed"] = lm.speed
            fh.attrs["name"] = lm.name
            fh.attrs["equilibrium"] = lm.is_equilibrium
            if lm.residual_force is not None:
                ds = fh.create_dataset("residual_force", data=lm.residual_force)
                ds.attrs["units"] = "N m (frame angles), sqrt(kg) m/s^2 (modal coordinates)"

    def write_mat(tmp: Path) -> None:
        extra = {} if lm.residual_force is None else {"residual_force": lm.residual_force}
        savemat(tmp, {"A": lm.A, "B": lm.B, "C": lm.C, "D": lm.D, "speed": lm.speed,
                      "states": np.array(lm.states, dtype=object),
                      "inputs": np.array(lm.inputs, dtype=object),
                      "outputs": np.array(lm.outputs, dtype=object), **extra})

    with output_set():
        atomic_write(h5, write_h5, ".h5")
        atomic_write(mat, write_mat, ".mat")
    return [h5, mat]
