"""Natural frequencies of the elastic motion linearised about steady rotation: each engine's
Campbell diagram (``link_campbell``, ``chain_campbell``, ``exact_campbell``: the ``campbell``
fields of their ``flexsim.build.ENGINES`` records; ``flexsim.analysis.modes.campbell`` is the
one entry, which picks the record).

In-plane (Eqs. 54-55 about θ̇ = Ω, u = 0; S = m − h with stiffening, m for the conventional
model, 0 for the linear one):

    m ü + f φ̈ + [k − S Ω²] u = 0,        I_1 φ̈ + f·ü = 0 (free joint, T = 0)

with φ = θ − Ω t.  Two joint conditions:

``locked``  the joint angle q = θ + φ'_a(0) u_a follows the rotation exactly (prescribed motion,
    ``flexsim.drivers.prescribed``): on the constraint θ = q − φ'(0)·u the generalised coordinates
    are u, y = A u with A = [−φ'(0)ᵀ; I], and the frequencies are those of (AᵀKA, AᵀMA) with
    K = diag(0, k − SΩ²), M = [[I_1, fᵀ], [f, m]].  For clamped-free functions (φ'(0) = 0) this
    is eig(k + (h − m)Ω², m): the rotating cantilever.
``free``  the joint carries no torque (steady coasting): the rigid rotation is eliminated with
    the angular momentum, φ̈ = −f·ü / I_1, giving eig(k − SΩ², m − f fᵀ / I_1).  At Ω = 0 this
    is ``flexsim.build.linear_frequencies`` (clamped-free functions converge to the pinned beam).

Out-of-plane (bending normal to the plane of rotation, w_z):  eig(k + h Ω², m).  The revolute
joint's axis is normal to the plane, so it restrains the root slope of out-of-plane bending:
for a link without ``modes_out`` the out-of-plane functions are clamped-free whatever the
in-plane ones, with EI_out = EI; there is no softening term (the centrifugal field lies in the
plane of rotation).  A link with ``modes_out`` (its own ``EI_out``, ``shape_out``) goes through
the chain engine below.

Chains (``chain_campbell``; every scenario that ``flexsim.scenario.kind.needs_chain``, damping
aside): the chain equations M(y) ÿ + G(y, ẏ) = B T (``flexsim.model.chain``) are linearised
about the initial configuration y* (``initial``) in steady rotation ẏ* — ψ̇ = Ω with
``base_rotation`` (θ̇_j = 0), else θ̇_1 = θ̇_2 = ... = Ω, the arm turning rigidly about joint 1
(the frame angles θ_j are absolute) — with q̇ = 0.  G is a polynomial of degree ≤ 2 in the modal
coordinates and rates (the Lagrangian is truncated at second order, Eq. 38), so its central
differences with a unit step in q are exact; those in the frame angles (trigonometric) use a
Richardson-extrapolated step.  K_full = ∂G/∂y, M = M(y*), and the two joint conditions above
become

``locked``  the joint rates Bᵀẏ (the encoder rates; Bᵀ of Eq. 22 maps ẏ on the rates conjugate to
    the joint torques) vanish: y = y* + A δq with A = [−(B_rᵀ)⁻¹ B_qᵀ; I] (r: ψ, θ; q: modes),
    K_eff = Aᵀ K_full A, M_eff = Aᵀ M A.  With vanishing root slopes this is ∂G_q/∂q and M_qq;
    for one link it is the single-link ``locked`` formula (tested to 1e-9).
``free``  no joint torque, the joint coordinates carry no restoring force: K_eff = ∂G_q/∂q,
    M_eff = M_qq − M_qr M_rr⁻¹ M_rq.  At rest without gravity this is
    ``flexsim.model.chain.chain_frequencies`` exactly; in rotation (or under gravity) the
    stiffness of the joint coordinates themselves (an elbow in the centrifugal field) and their
    coupling to the modes are left out, as the single-link ``free`` formula leaves out nothing
    only because its joint coordinate is cyclic.

Left out, as the single-link formula k + (h − m)Ω² leaves them out: the velocity terms
Aᵀ (∂G/∂ẏ) A — gyroscopic (Coriolis) coupling and modal damping.  For one link turning about
its joint they vanish at u = 0 (the Coriolis force on a transverse velocity is axial); for a
chain in another configuration they need not, and their size is reported in ``notes``
(max |C|/√(max |K| max |M|) ~ Ω/ω).  Likewise a linearisation point that is not an equilibrium
(a bent arm in rotation, gravity) keeps the undeformed configuration: the static deflection is
left out and a note says so.  "In-plane" and "out-of-plane" name the link's own plane (modes
along the link frame's y and z): with ``base_rotation`` the plane of rotation is horizontal, so
the in-plane (y, vertical) modes stiffen as k + hΩ² and the out-of-plane (z) ones as
k + (h − m)Ω².  When the two families couple (a deformed initial configuration) the
frequencies whose mode shapes carry the largest in-plane mass fraction, as many as there are
in-plane modes, are called in-plane.

A negative eigenvalue (the conventional model above its first frequency) is an instability:
its frequency is NaN here, ``null`` in JSON and "unstable" in tables.

Nondimensional (Hamza-Cherif & Houmat 2004): λ = ω √(m L⁴ / EI), μ = Ω √(m L⁴ / EI).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.model.beam import beam_modes
from flexsim.model.integrals import (  # noqa: F401  (the single link's frequencies: re-exported)
    JOINTS,
    ModalIntegrals,
    _freq,
    in_plane_frequencies,
    modal_integrals,
    reduced_mass,
    stiffening_matrix,
)
from flexsim.model.linalg import eigvalsh_pair
from flexsim.scenario import Scenario, ScenarioSpec
from flexsim.scenario.bounds import MAX_SPEEDS as BOUNDS_MAX_SPEEDS
from flexsim.scenario.bounds import check_speeds
from flexsim.scenario.checks import check_chain_model
from flexsim.scenario.kind import needs_chain, paper_model


def out_of_plane_integrals(length: float, mass_per_length: float, EI_out: float,
                           n: int) -> ModalIntegrals:
    """Modal integrals of n clamped-free out-of-plane functions (module doc)."""
    return modal_integrals(beam_modes("clamped-free", n, length, mass_per_length, EI_out))


def out_of_plane_frequencies(integrals: ModalIntegrals,
                             speeds: np.ndarray | list[float]) -> np.ndarray:
    """Out-of-plane frequencies [rad/s], eig(k + h Ω², m): (n_speeds, N)."""
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    N = integrals.m.shape[0]
    out = np.empty((speeds.size, N))
    for i, W in enumerate(speeds):
        out[i] = _freq(eigvalsh_pair(integrals.k + integrals.h * W**2, integrals.m)) if N else []
    return out


def nondim_scale(mass_per_length: float, length: float, EI: float) -> float:
    """√(m L⁴ / EI) [s]: λ = ω · scale, μ = Ω · scale."""
    return float(np.sqrt(mass_per_length * length**4 / EI))


@dataclass(frozen=True)
class Campbell:
    """Frequencies against speed of one link; arrays (n_speeds, N) [rad/s]."""

    name: str
    speed: np.ndarray
    in_plane: np.ndarray
    out_of_plane: np.ndarray
    scale: float          # √(m L⁴/EI) [s] (of the first link)
    joint: str
    model: str            # "stiffening", "linear" or "conventional"
    notes: tuple[str, ...] = ()  # what the linearisation left out, where it matters (chains)

    def as_json(self) -> dict:
        """``{"speed": [...], "in_plane": [[...], ...], "out_of_plane": [[...], ...]}`` [rad/s],
        NaN (unstable) as null."""
        def clean(a: np.ndarray) -> list:
            return [[None if not np.isfinite(v) else float(v) for v in row] for row in a]
        return {"speed": [float(v) for v in self.speed], "in_plane": clean(self.in_plane),
                "out_of_plane": clean(self.out_of_plane)}


#: a Campbell diagram of more speeds is not a plot; faster than this the link would fly apart
MAX_SPEEDS = BOUNDS_MAX_SPEEDS
DEFAULT_SPEEDS = 51  # enough for smooth Campbell curves
MAX_SPEED = 1e4  # [rad/s], the bound of scenario rates (flexsim.scenario)


def parse_speeds(spec: str, key: str = "--speed") -> np.ndarray:
    """'START:STOP:COUNT' (inclusive, COUNT >= 1) or 'a,b,c' -> speeds [rad/s]
    (``flexsim.scenario.bounds.check_speeds``)."""
    try:
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise ValueError
            a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1:
                raise ScenarioError(key, f"COUNT must be >= 1, got {n}")
            if n > MAX_SPEEDS:
                raise ScenarioError(key, f"COUNT must be <= {MAX_SPEEDS}, got {n}")
            vals = np.linspace(a, b, n)
        else:
            items = spec.split(",")
            if len(items) > MAX_SPEEDS:
                raise ScenarioError(key, f"at most {MAX_SPEEDS} speeds, got {len(items)}")
            vals = np.array([float(v) for v in items])
    except ValueError:
        raise ScenarioError(key, f"expected START:STOP:COUNT or a,b,c, got {spec!r}") from None
    return check_speeds(vals, key)


def _model_name(stiffening: bool, softening: bool | None) -> str:
    softening = stiffening if softening is None else softening
    if stiffening:
        return "stiffening" if softening else "stiffening-only"
    return "conventional" if softening else "linear"


def default_joint(scenario: Scenario) -> str:
    """``locked`` when the scenario prescribes the joint motion, else ``free``."""
    inp = scenario.spec.input
    return "locked" if inp is not None and getattr(inp, "prescribe", None) else "free"


def link_campbell(scenario: Scenario, speeds: np.ndarray | None = None,
                  joint: str | None = None, n_modes: int | None = None) -> Campbell:
    """``campbell`` on the closed form of the single link (Eqs. 54-55 linearised about steady
    rotation, module docstring)."""
    spec = scenario.spec
    link = spec.links[0]
    N = link.modes if n_modes is None else n_modes
    shape = link.shape or "pinned-free"
    ints = modal_integrals(beam_modes(shape, N, link.length, link.mass_per_length, link.EI))
    joint = default_joint(scenario) if joint is None else joint
    if joint not in JOINTS:
        raise ScenarioError("--joint", f"must be one of {', '.join(JOINTS)}, got {joint!r}")
    S = stiffening_matrix(ints, spec.model.stiffening, spec.model.softening)
    if speeds is None:
        inp = spec.input
        top = getattr(inp, "omega_s", None) if inp is not None and not isinstance(inp, list) \
            else None
        if top is None:
            w0 = in_plane_frequencies(ints, [0.0], S, joint)[0]
            top = 3.0 * float(w0[0]) if N else 10.0
        speeds = np.linspace(0.0, top, DEFAULT_SPEEDS)
    EI_out = getattr(link, "EI_out", None) or link.EI
    n_out = getattr(link, "modes_out", 0) or N
    out_ints = out_of_plane_integrals(link.length, link.mass_per_length, EI_out, n_out)
    return Campbell(scenario.name, np.asarray(speeds, float),
                    in_plane_frequencies(ints, speeds, S, joint),
                    out_of_plane_frequencies(out_ints, speeds),
                    nondim_scale(link.mass_per_length, link.length, link.EI), joint,
                    _model_name(spec.model.stiffening, spec.model.softening))


def exact_campbell(scenario: Scenario, speeds: np.ndarray | None = None,
                   joint: str | None = None, n_modes: int | None = None) -> Campbell:
    """Frequencies against speed on the exact engine (``model.engine: exact``): the rigid
    finite-element model linearised about the undeformed arm (``flexsim.model.exact.
    frequencies``), in-plane and out-of-plane parts separately.  At a speed Ω > 0 the first
    joint turns at Ω (prescribed, so the joint is locked at speed); at rest ``joint`` applies.
    Centrifugal and Coriolis terms are included.  Columns: as many as the link's modes (or
    ``n_modes``), the model's lowest frequencies."""
    from flexsim.model import exact

    spec = scenario.spec
    link = spec.links[0]
    joint = default_joint(scenario) if joint is None else joint
    if joint not in JOINTS:
        raise ScenarioError("--joint", f"must be one of {', '.join(JOINTS)}, got {joint!r}")
    model = exact.exact_model(spec, exact.segments_of(spec))
    n_in = n_modes if n_modes is not None else max(link.modes, 1)
    n_out = n_modes if n_modes is not None else max(link.modes_out or link.modes, 1)
    if speeds is None:
        inp = spec.input
        top = getattr(inp, "omega_s", None) if inp is not None and not isinstance(inp, list) \
            else None
        if top is None:
            top = 3.0 * float(exact.frequencies(model, joint == "locked", 0.0, "in")[0])
        speeds = np.linspace(0.0, top, DEFAULT_SPEEDS)
    speeds = np.asarray(speeds, float)

    def row(part: str, n: int, W: float) -> np.ndarray:
        try:
            w = exact.frequencies(model, joint == "locked", float(W), part)
        except ValueError:  # the parts do not decouple (a bent or 3-D arm): all together
            w = exact.frequencies(model, joint == "locked", float(W))
        out = np.full(n, np.nan)
        out[:min(n, w.size)] = w[:n]
        return out

    rigid_out = link.EI_out is None
    W_in = np.array([row("in", n_in, W) for W in speeds])
    W_out = (np.full((speeds.size, 0), np.nan) if rigid_out
             else np.array([row("out", n_out, W) for W in speeds]))
    notes = ("exact engine: the first joint is prescribed at Ω > 0 (locked at speed)",)
    if rigid_out:
        notes += ("no EI_out: the links are rigid out of plane on the exact engine",)
    return Campbell(scenario.name, speeds, W_in, W_out,
                    nondim_scale(link.mass_per_length, link.length, link.EI), joint,
                    "exact", notes)


# --- chains and out-of-plane modes through the chain engine ---------------------------------

def uses_chain(spec: ScenarioSpec) -> bool:
    """True where ``campbell`` goes through the chain engine: ``needs_chain`` with the modal
    damping left out (it does not change the undamped frequencies)."""
    return needs_chain(spec, undamped=True)


@dataclass(frozen=True)
class NLForModes:
    """The nonlinear chain (``flexsim.model.chain_nl``: exact kinematics, full energy,
    orientation constraints) for the linearisations: its M, G and B, with the layout (n,
    links, indices, linear output maps at q = 0) of the paper's ``ChainModel`` on the same
    functions."""

    chain: Any
    nl: Any

    def __getattr__(self, name: str) -> Any:
        return getattr(self.chain, name)


def _mass(model, y: np.ndarray) -> np.ndarray:
    if isinstance(model, NLForModes):
        from flexsim.model.chain_nl import evaluate

        return evaluate(model.nl, y, np.zeros_like(y))["M"]
    from flexsim.model.chain import mass_matrix

    return mass_matrix(model, y)


def _inputs(model, y: np.ndarray) -> np.ndarray:
    if isinstance(model, NLForModes):
        from flexsim.model.chain_nl import evaluate

        return evaluate(model.nl, y, np.zeros_like(y))["B"]
    from flexsim.model.chain import input_matrix

    return input_matrix(model, y)


def layout(model):
    """The ``ChainModel`` whose layout and (at q = 0, linear) output maps a model has."""
    return model.chain if isinstance(model, NLForModes) else model


def chain_for_modes(spec: ScenarioSpec, n_modes: int | None = None):
    """The scenario's ``ChainModel`` (``NLForModes`` unless the paper's model) and its
    initial configuration y* (1, n), with ``n_modes`` modes per direction (out-of-plane only
    where the link has ``modes_out``).  Unlike ``build_chain`` it does not check the RK4
    step: no simulation is run."""
    from flexsim.build_chain import (
        gravity_of,
        initial_state,
        link_data,
        nonlinear_chain,
    )
    from flexsim.model.chain import chain_model

    check_chain_model(spec)   # (before the mode counts change: the same rule either way)
    if n_modes is not None:
        links = [link.model_copy(update={"modes": n_modes,
                                         "modes_out": n_modes if link.modes_out else 0})
                 for link in spec.links]
        spec = spec.model_copy(update={"links": links})
    modes, ints = link_data(spec)
    model = chain_model([ints], spec.base_rotation, gravity_of(spec))
    y0 = initial_state(spec, model)[:, :model.n]
    if not paper_model(spec):
        model = NLForModes(model, nonlinear_chain(spec, modes, ints))
    return model, y0


def steady_rates(model, speed: float) -> np.ndarray:
    """ẏ* (n,) of steady rotation at Ω: ψ̇ = Ω with base rotation, else θ̇_j = Ω (all j), q̇ = 0."""
    yd = np.zeros(model.n)
    if model.base_rotation:
        yd[model.psi_index] = speed
    else:
        yd[model.theta_index] = speed
    return yd


def locked_basis(model, y: np.ndarray) -> np.ndarray:
    """A (n, n_modes) spanning the motions with the joint rates Bᵀẏ = 0 (module doc)."""
    Bt = _inputs(model, y.reshape(1, -1))[0].T               # (p, n)
    r = model.n - model.n_modes
    A = np.zeros((model.n, model.n_modes))
    A[:r] = -np.linalg.solve(Bt[:, :r], Bt[:, r:])
    A[r:] = np.eye(model.n_modes)
    return A


def _G(model, Y: np.ndarray, YD: np.ndarray) -> np.ndarray:
    if isinstance(model, NLForModes):
        from flexsim.model.chain_nl import evaluate

        return evaluate(model.nl, Y, YD)["G"]
    from flexsim.model.chain import dynamics

    return dynamics(model, np.ascontiguousarray(Y), np.ascontiguousarray(YD))[1]


def chain_jacobians(model, y: np.ndarray, yd: np.ndarray, rigid_columns: bool = True,
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """G*, ∂G/∂y and ∂G/∂ẏ (n,), (n, n), (n, n) at (y, ẏ), both (n,).

    Modal columns and all rate columns: central differences with a unit step, exact because G
    is a polynomial of degree ≤ 2 in them; frame-angle columns (only with ``rigid_columns``,
    else zero): Richardson-extrapolated central differences, error O(h⁴) with h = 10⁻³.
    """
    n, r = model.n, model.n - model.n_modes
    E = np.eye(n)
    K = np.zeros((n, n))
    Yd = np.broadcast_to(yd, (n, n))
    Y = np.broadcast_to(y, (n, n))
    q = slice(r, n)

    def d(h: float, cols: slice) -> np.ndarray:
        return ((_G(model, y + h * E[cols], Yd[cols]) - _G(model, y - h * E[cols], Yd[cols])).T
                / (2.0 * h))

    if isinstance(model, NLForModes):   # not a polynomial in q: Richardson differences
        K[:, q] = (4.0 * d(0.5e-4, q) - d(1e-4, q)) / 3.0
    else:
        K[:, q] = 0.5 * (_G(model, y + E[q], Yd[q]) - _G(model, y - E[q], Yd[q])).T
    if rigid_columns and r:
        h = 1e-3
        K[:, :r] = (4.0 * d(0.5 * h, slice(0, r)) - d(h, slice(0, r))) / 3.0
    C = 0.5 * (_G(model, Y, yd + E) - _G(model, Y, yd - E)).T
    return _G(model, y[None], yd[None])[0], K, C


@dataclass(frozen=True)
class ChainLinearisation:
    """The elastic eigenproblem of a chain at one speed, in the modal coordinates q (n_modes):
    K_eff δq + M_eff δq̈ = 0 (``C``, the velocity terms left out, and ``residual``, the
    generalised force at the linearisation point, for the notes)."""

    K: np.ndarray
    M: np.ndarray
    C: np.ndarray
    residual: np.ndarray
    in_plane: np.ndarray   # indices into q of the in-plane (y) modes
    out_of_plane: np.ndarray


def chain_linearisation(model, y: np.ndarray, speed: float, joint: str = "locked",
                        ) -> ChainLinearisation:
    """K_eff, M_eff of the module doc about configuration y (n,) in steady rotation at Ω."""
    if joint not in JOINTS:
        raise ValueError(f"joint must be one of {JOINTS}, got {joint!r}")
    y = np.asarray(y, float).ravel()
    r = model.n - model.n_modes
    yd = steady_rates(model, speed)
    M = _mass(model, y[None])[0]
    if joint == "locked":
        A = locked_basis(model, y)
        G0, K, C = chain_jacobians(model, y, yd, rigid_columns=bool(np.any(A[:r])))
        Ke, Me, Ce, res = A.T @ K @ A, A.T @ M @ A, A.T @ C @ A, A.T @ G0
    else:
        G0, K, C = chain_jacobians(model, y, yd, rigid_columns=False)
        q = slice(r, model.n)
        Me = M[q, q] - M[q, :r] @ np.linalg.solve(M[:r, :r], M[:r, q]) if r else M[q, q]
        Ke, Ce, res = K[q, q], C[q, q], G0[q]
    offs = np.cumsum([0] + [L.N for L in model.links])
    ins = np.concatenate([np.arange(o, o + L.N_y) for o, L in zip(offs, model.links)])
    outs = np.concatenate([np.arange(o + L.N_y, o + L.N) for o, L in zip(offs, model.links)])
    return ChainLinearisation(Ke, Me, Ce, res, ins.astype(int), outs.astype(int))


def _split_eig(lin: ChainLinearisation) -> tuple[np.ndarray, np.ndarray, float]:
    """In-plane and out-of-plane frequencies [rad/s] (NaN: unstable) and the relative size of
    the coupling between the two families (0 when they decouple)."""
    K = 0.5 * (lin.K + lin.K.T)
    M = 0.5 * (lin.M + lin.M.T)
    i, o = lin.in_plane, lin.out_of_plane
    scale_K, scale_M = max(np.abs(K).max(initial=0.0), 1e-300), max(np.abs(M).max(), 1e-300)
    cross = max(np.abs(K[np.ix_(i, o)]).max(initial=0.0) / scale_K,
                np.abs(M[np.ix_(i, o)]).max(initial=0.0) / scale_M)
    if cross <= 1e-12:
        def block(ix: np.ndarray) -> np.ndarray:
            if not ix.size:
                return np.zeros(0)
            return _freq(eigvalsh_pair(K[np.ix_(ix, ix)], M[np.ix_(ix, ix)]))
        return block(i), block(o), cross
    from scipy.linalg import eigh

    lam, V = eigh(K, M)                       # V M-orthonormal
    frac = np.einsum("ak,ab,bk->k", V[i], M[np.ix_(i, i)], V[i])   # mass fraction in-plane
    is_in = np.zeros(lam.size, bool)
    is_in[np.argsort(-frac, kind="stable")[:i.size]] = True        # as many as y modes
    w = _freq(lam)
    return w[is_in], w[~is_in], cross


def chain_campbell(scenario: Scenario, speeds: np.ndarray | None = None,
                   joint: str | None = None, n_modes: int | None = None) -> Campbell:
    """Frequencies of a chain (or of a link with out-of-plane modes) against speed, linearised
    about the initial configuration (module doc).  Default speeds: 0 to a spin-up's Ω_s, or to
    3 ω_1 at rest, 51 values (``DEFAULT_SPEEDS``)."""
    spec = scenario.spec
    joint = default_joint(scenario) if joint is None else joint
    if joint not in JOINTS:
        raise ScenarioError("--joint", f"must be one of {', '.join(JOINTS)}, got {joint!r}")
    model, y0 = chain_for_modes(spec, n_modes)
    y0 = y0[0]
    if speeds is None:
        items = spec.input if isinstance(spec.input, list) else [spec.input]
        tops = [getattr(it, "omega_s", None) for it in items]
        tops = [t for t in tops if t is not None]
        if tops:
            top = float(tops[0])
        else:
            w0 = np.concatenate(_split_eig(chain_linearisation(model, y0, 0.0, joint))[:2])
            top = 3.0 * float(np.nanmin(w0)) if w0.size and np.isfinite(w0).any() else 10.0
        speeds = np.linspace(0.0, top, DEFAULT_SPEEDS)
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    rows_in, rows_out, notes = [], [], []
    gyro = asym = cross_max = 0.0
    off_eq = []
    for W in speeds:
        lin = chain_linearisation(model, y0, float(W), joint)
        w_in, w_out, cross = _split_eig(lin)
        rows_in.append(w_in)
        rows_out.append(w_out)
        sK = max(np.abs(lin.K).max(initial=0.0), 1e-300)
        sM = max(np.abs(lin.M).max(initial=0.0), 1e-300)
        gyro = max(gyro, np.abs(lin.C).max(initial=0.0) / np.sqrt(sK * sM))
        asym = max(asym, np.abs(lin.K - lin.K.T).max(initial=0.0) / sK)
        cross_max = max(cross_max, cross)
        if np.abs(lin.residual).max(initial=0.0) > 1e-9 * sK:
            off_eq.append(float(W))
    if gyro > 1e-9:
        notes.append(f"velocity terms (gyroscopic coupling, damping) left out: max |C| / "
                     f"√(max|K| max|M|) = {gyro:.3g}")
    if asym > 1e-9:
        notes.append(f"the stiffness is not symmetric (relative {asym:.3g}): its symmetric part "
                     "is used")
    if cross_max > 1e-12:
        notes.append(f"in-plane and out-of-plane modes couple (relative {cross_max:.3g}): "
                     "each frequency assigned by the mass fraction of its mode shape")
    if off_eq:
        notes.append("the configuration is not an equilibrium at Ω = "
                     + ", ".join(f"{v:g}" for v in off_eq[:4]) + (" ..." if len(off_eq) > 4
                                                                   else "")
                     + " rad/s: the static deflection is left out")
    link = spec.links[0]
    return Campbell(scenario.name, speeds, np.array(rows_in).reshape(speeds.size, -1),
                    np.array(rows_out).reshape(speeds.size, -1),
                    nondim_scale(link.mass_per_length, link.length, link.EI), joint,
                    (_model_name(spec.model.stiffening, spec.model.softening)
                     if not isinstance(model, NLForModes) else
                     f"{spec.model.kinematics} kinematics, full energy"
                     + (", orientation constraints" if spec.model.orientation_constraints
                        else "")), tuple(notes))


def plot_campbell(c: Campbell, stem: Path, hz: bool = False) -> list[Path]:
    """``<stem>_campbell.png`` (ω against Ω, with the lines ω = Ω, 2Ω, 3Ω; ``hz``: in Hz) and
    ``<stem>_campbell_nondim.png`` (λ against μ); returns the paths."""
    from flexsim.plots.base import save_figures
    from flexsim.plots.campbell import campbell_figures

    return save_figures(campbell_figures(c, hz), Path(stem))
