"""One interface over every physics engine: the ``Plant`` protocol (DESIGN.md, "Data flow").

A plant is the physics of one arm, built once and never mutated (Pinocchio's Model; per-run
state lives in the driver).  What a driver needs of it:

``engine``        ``"single-link"`` (the closed form of Eqs. 54-55), ``"modal-chain"`` (the
                  paper's substructure synthesis, ``flexsim.model.chain``),
                  ``"nonlinear-chain"`` (``flexsim.model.chain_nl``) or ``"exact"``
                  (geometrically exact links, ``flexsim.model.exact``)
``point_torquers``  whether ``dynamics`` takes point torquers' columns ``act`` (the modal
                  chains; a closed loop hands them only to a plant that takes them)
``coordinates``   the actuated coordinates, ψ first with a base rotation: ``psi``,
                  ``theta1``, ``theta2``, ... (one joint torque each)
``n_state``       rows of the batch-last state x (n_state, B); the last row is the work
                  W = ∫ Tᵀ q̇ dt of the joint torques on the joint rates (Eq. 57 generalised)
``dynamics(torque, act=None)``  the right-hand side f(t, x, t_mid) -> ẋ for
                  ``flexsim.rk4.integrate``, the joint torques ``torque(t, t_mid) -> (B|1, p)``
                  [N m] evaluated inside each stage (``t_mid`` keeps piecewise inputs fourth
                  order); with point torquers ``act`` (n, a), the constant input columns of
                  their moments (Eq. 30's form; none on the single link and the exact engine),
                  ``torque`` gives (B|1, p + a), joint torquers first.  A closed loop holds a
                  torque over each sample: ``torque`` returns that array
``terms(y, ẏ)``   M (B, n, n), G (B, n), B (B, n, p) of M(y) ÿ + G(y, ẏ) = B(y) T (Eq. 18-22
                  for the chains, Eqs. 54-55 for the single link; the exact engine's CRBA and
                  bias forces): the mass matrix, the bias forces (Coriolis, centrifugal,
                  elastic, gravity, damping) and the input matrix at the configurations
                  y (B, n) with rates ẏ; ``dynamics`` integrates exactly these (tested)
``outputs(X)``    recorded states X (R, n_state) -> the log datasets with the same meaning for
                  every engine: ``theta``/``theta_dot`` (R, p) frame angles, ``q``/``q_dot``
                  encoders, ``tip_deflection``/``tip_deflection_out`` (R, l), ``tip_position``
                  (R, 3), ``energy/kinetic``, ``strain``, ``gravity``, ``work``, ``vibration``
                  (``flexsim.model.energy``) [SI]; ``units`` gives
                  their units
``readings(x, sensors)``  the noise-free sensor readings of the batch-last state x
                  (n_state, B): encoders q, q̇ (B, p) (Eq. 27) and the distributed sensors
                  y, ẏ (B, S) of ``sensors`` (a ``Sensors``: link, kind, position each, and
                  their output matrices on a modal plant's modes), in link order
``frequencies(x0, joint)``  the elastic frequencies [rad/s], ascending, of the plant
                  linearised at rest at the configuration of the state x0, with the joints
                  ``free`` (torque driven) or ``locked`` (the closed loop's shapers and
                  damping layer design on them)
``integrate(torque, x0, dt, n_steps, record_every)``  the compiled whole integration
                  (t, X (R, B, n_state), torque records (R, B, p), n_done), or None where it
                  does not apply (then the driver steps ``dynamics``); a fifth element, where
                  a plant adds one, is the log values its integration made (``outputs(X,
                  records)`` takes them: the nonlinear chain's planar single link)

The RK4 stability limit dt·ω_max ≤ 2√2 is checked where each model is built, on its own
frequencies (``flexsim.build.linear_frequencies``, the exact model's ``omega_max``, the
monitors' ``flexsim.results.monitors``): the plant promises no ``omega_max`` of its own.

``log_attrs(system)``  the plant's own attributes of the run log: every plant its
                  ``coordinates`` and its ``layout`` (``LAYOUTS``: ``single-link``, the paper's
                  datasets of Eqs. 54-55; ``chain``, per coordinate and per link); the chains
                  and the exact engine also ``n_links`` (``chain_log_attrs``), the exact
                  engine its ``engine``

Implementations: ``SingleLinkPlant`` (the closed form of Eqs. 54-55, ``flexsim.model.single_link``:
the fast path and the oracle; the modal chain reproduces it to 1e-11, tested), ``ChainPlant``
(the paper's modal chain), ``NLChainPlant`` (the nonlinear modal chain) and the exact engine's
``flexsim.drivers.exact_run.ExactPlant``.  The open-loop driver (``flexsim.drivers.simulate_chain``:
``run_plant_batch``, ``plant_log``, ``simulate_plant``) and the closed-loop driver
(``flexsim.drivers.closed_loop_chain``: the plant and, beside it, the rigid comparison arm
``rigid_plant`` of the built run, both stepped by ``dynamics`` under the held torque, sensed by
``readings``) run every one of them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from flexsim.model import single_link as _sl
from flexsim.model.energy import energy_datasets, relative_kinetic
from flexsim.model.linalg import eigvalsh_pair

if TYPE_CHECKING:  # the chain's modules load with the first chain (a single link needs none)
    from flexsim.model.chain import ChainModel

RHS = Callable[[float, np.ndarray, float], np.ndarray]
Torque = Callable[[float, float], np.ndarray]


class Plant(Protocol):
    """What every physics engine provides (module docstring)."""

    engine: str
    point_torquers: bool     # whether ``dynamics`` takes point torquers' columns ``act``

    @property
    def coordinates(self) -> tuple[str, ...]: ...

    @property
    def actuated_index(self) -> np.ndarray: ...

    @property
    def n_state(self) -> int: ...

    def dynamics(self, torque: Torque, act: np.ndarray | None = None) -> RHS: ...

    def terms(self, y: np.ndarray, yd: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def outputs(self, X: np.ndarray) -> dict[str, np.ndarray]: ...

    def readings(self, x: np.ndarray, sensors: Sensors
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...

    def frequencies(self, x0: np.ndarray, joint: str = "free") -> np.ndarray: ...

    def integrate(self, torque: Torque, x0: np.ndarray, dt: float, n_steps: int,
                  record_every: int = 1) -> tuple | None: ...

    def units(self) -> dict[str, str]: ...

    def log_attrs(self, system) -> dict: ...


@dataclass(frozen=True)
class Sensors:
    """The distributed sensors a plant's ``readings`` reads (``flexsim.sensing``'s kinds).

    ``where``: (link, kind, at) of each, in link order (``at`` [m] from the link root); a
    modal plant reads y_j = C_j q_j with ``C`` (per link, (S_j, N_y,j): the shapes' values,
    slopes or curvatures at the sensors, ``flexsim.sensing.output_matrix``) on the in-plane
    coordinates ``index`` (per link) of y; the exact engine reads ``where`` on its elements
    and takes the rates by a central difference of step ``rate_eps`` [s] along the velocity
    (``flexsim.drivers.exact_run.measure``)."""

    where: tuple[tuple[int, str, float], ...] = ()
    C: tuple[np.ndarray, ...] = ()
    index: tuple[np.ndarray, ...] = ()
    rate_eps: float | None = None


def _linear_readings(sensors: Sensors, yv: np.ndarray, ydv: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """y, ẏ (B, S) of sensors linear in the modal coordinates (a modal chain's, batch first)."""
    B = yv.shape[0]
    y = [yv[:, qi] @ C.T for C, qi in zip(sensors.C, sensors.index)]
    y_d = [ydv[:, qi] @ C.T for C, qi in zip(sensors.C, sensors.index)]
    return (np.concatenate(y, axis=1) if y else np.zeros((B, 0)),
            np.concatenate(y_d, axis=1) if y_d else np.zeros((B, 0)))


def _elastic_frequencies(M: np.ndarray, K: np.ndarray, qi: np.ndarray, joint: str,
                         E: np.ndarray) -> np.ndarray:
    """√λ of K v = λ M v with the joints locked (``locked``: the encoders q = E y held, Eq. 27,
    so on the null space of E, as the closed form's Eq. 54 holds q = θ + φ'·u) or of the
    whole chain with its rigid modes dropped (``free``), ascending, negatives clipped to 0.
    (Holding the frame angles instead gives the free frequencies on pinned-free functions,
    whose frame is not the joint: 15.8 against 4.07 rad/s on the Fig. 11 link.)"""
    if joint == "locked":
        _, _, vt = np.linalg.svd(E)
        Nl = vt[E.shape[0]:].T                  # (n, n − p): the motions the encoders miss
        lam = eigvalsh_pair(Nl.T @ K @ Nl, Nl.T @ M @ Nl)
    else:
        lam = eigvalsh_pair(K, M)[M.shape[0] - qi.size:]
    return np.sqrt(np.clip(lam, 0.0, None))


def no_point_torquers(act: np.ndarray | None, engine: str) -> None:
    if act is not None and act.shape[1]:
        raise ValueError(f"the {engine} plant takes no point torquers")


def coordinate_names(base_rotation: bool, n_links: int) -> tuple[str, ...]:
    """The actuated coordinates of an arm, in state order: ``psi`` (the base rotation about the
    vertical, when there is one), then the absolute frame angles ``theta1``, ``theta2``, ...
    (DESIGN.md conventions).  The one definition: every plant's ``coordinates``, the logs'
    ``coordinates`` attribute and the linear models' output names read it."""
    return (("psi",) if base_rotation else ()) + tuple(f"theta{j + 1}" for j in range(n_links))


#: the values of a run log's ``layout`` attribute (``Plant.log_attrs``): ``single-link`` (the
#: paper's datasets of one link, Eqs. 54-55: ``flexsim.results.summary.single_link_summary``,
#: the export's ``theta_1`` columns) and ``chain`` (per coordinate and per link: the chains'
#: and the exact engine's)
LAYOUTS = ("single-link", "chain")


def chain_log_attrs(plant, system) -> dict:
    """The log attributes of a chain plant (``plant_log``): the coordinate names, the layout
    (``chain``) and the number of links.  An engine other than the two modal chains adds its
    ``engine`` name in its own ``log_attrs`` (the exact one); the modal chains' logs name none
    (the scenario stored with the log says which modal model ran: logs stay as they were)."""
    return {"coordinates": ",".join(system.joint_names), "layout": "chain",
            "n_links": len(system.scenario.spec.links)}


COMMON_UNITS = {"theta": "rad", "q": "rad", "theta_dot": "rad/s", "q_dot": "rad/s",
                "tip_deflection": "m", "tip_deflection_out": "m", "tip_position": "m",
                "modal": "sqrt(kg) m", "modal_dot": "sqrt(kg) m/s"}


@dataclass(frozen=True)
class SingleLinkPlant:
    """The paper's single link (Eqs. 54-55, ``flexsim.model.single_link``) as a ``Plant``:
    x = [θ, u, θ̇, u̇, W] (2N+3).  Its log is the paper's layout (DESIGN.md "Log"):

    * ``q = θ + φ'_a(0) u_a``  the joint angle an encoder reads (Eq. 27, 58)
    * ``tip_deflection = φ_a(L) u_a``  in-plane deflection of the free end, in the link frame
    * ``tip_position``  end point in the inertial frame: (L + u_x(L)) b_1 + u_y(L) b_2 with the
      foreshortening u_x(L) = -½ G_ab(L) u_a u_b (Eq. 35) when stiffening is modelled
    * ``energy/kinetic``, ``energy/strain`` (½ k u u), ``energy/gravity`` (0), ``energy/work``
      (Eq. 57), ``energy/vibration``: ``flexsim.model.energy``'s vocabulary
    """

    model: _sl.SingleLinkModel
    engine: str = "single-link"
    point_torquers = False   # (class attributes: not fields)

    @property
    def coordinates(self) -> tuple[str, ...]:
        return ("theta",)

    @property
    def actuated_index(self) -> np.ndarray:
        """Its actuated coordinate in y = [θ, u]: θ."""
        return np.array([0])

    @property
    def n_state(self) -> int:
        return 2 * self.model.n_modes + 3

    def dynamics(self, torque: Torque, act: np.ndarray | None = None) -> RHS:
        """Eqs. 54-55 (``flexsim.model.single_link.rhs``) under ``torque`` (B|1,) or (B|1, 1)."""
        no_point_torquers(act, self.engine)
        return _sl.rhs(self.model, torque)

    def frequencies(self, x0: np.ndarray | None = None, joint: str = "free") -> np.ndarray:
        """In-plane frequencies at rest (Eqs. 54-55 linearised, ``flexsim.analysis.modes.
        in_plane_frequencies`` at Ω = 0): eig(k, m − f fᵀ/I_1) with the joint free, eig(k,
        m − φ'fᵀ − fφ'ᵀ + I_1 φ'φ'ᵀ) locked; NaN for a negative eigenvalue (x0 unused)."""
        md = self.model
        m, f, d, I1 = md.m[0], md.f[0], md.dphi0[0], float(md.I1[0])
        if joint == "locked":
            Mr = m - np.outer(d, f) - np.outer(f, d) + I1 * np.outer(d, d)
        else:
            Mr = m - np.outer(f, f) / I1
        if not md.n_modes:
            return np.zeros(0)
        lam = eigvalsh_pair(md.k[0] - md.S[0] * 0.0**2, Mr)
        lam = np.where(np.abs(lam) < 1e-12 * max(1.0, float(np.max(np.abs(lam)))), 0.0, lam)
        with np.errstate(invalid="ignore"):
            return np.where(lam >= 0.0, np.sqrt(np.abs(lam)), np.nan)

    def readings(self, x: np.ndarray, sensors: Sensors
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q = θ + φ'_a(0) u_a, q̇ (B, 1) (Eq. 27) and y = C u, ẏ (B, S) (``sensors.C[0]``)."""
        n = self.model.n_modes + 1
        dphi0 = self.model.dphi0[0]
        u, u_d = x[1:n], x[n + 1:2 * n]
        q = x[0] + dphi0 @ u
        q_d = x[n] + dphi0 @ u_d
        C = sensors.C[0] if sensors.C else np.zeros((0, n - 1))
        return q[:, None], q_d[:, None], (C @ u).T, (C @ u_d).T

    def integrate(self, torque: Torque, x0: np.ndarray, dt: float, n_steps: int,
                  record_every: int = 1):
        """The whole RK4 integration compiled
        (``flexsim.model.single_link_numba.compiled_records``): (t, X (R, B, 2N+3), torque
        (R, B, 1), n_done); None where the kernel does not apply."""
        from flexsim.model.single_link_numba import compiled_records

        rec = compiled_records(self.model, torque, x0, dt, n_steps, record_every)
        if rec is None:
            return None
        t, X, tau, n_done = rec
        return t, X, tau[:, :, None], n_done

    def terms(self, y: np.ndarray, yd: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eqs. 54-55 as M ÿ + G = B T for y = [θ, u], ẏ (B, N+1): M = [[I_1 + uSu, fᵀ],
        [f, m]], G = [2 θ̇ u̇·Su, k u − θ̇² S u], B = [1, φ'(0)]ᵀ (S = S_m m − S_h h)."""
        model = self.model
        u, th_d, u_d = y[:, 1:], yd[:, 0], yd[:, 1:]
        Su = _sl.matvec(model.S, u)
        G = np.empty_like(y, dtype=float)
        G[:, 0] = 2.0 * th_d * np.einsum("bi,bi->b", u_d, Su)
        G[:, 1:] = _sl.matvec(model.k, u) - (th_d * th_d)[:, None] * Su
        Bm = np.ones((y.shape[0], y.shape[1], 1))
        Bm[:, 1:, 0] = model.dphi0
        return _sl.mass_matrix(model, u), G, Bm

    def outputs(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """Datasets of recorded states X (R, 2N+3) (class docstring)."""
        model = self.model
        n = model.n_modes + 1
        theta, u, th_d, u_d = X[:, 0], X[:, 1:n], X[:, n], X[:, n + 1:2 * n]
        dphi0, phiL = model.dphi0[0], model.phi_tip[0]
        w = u @ phiL
        ux = -0.5 * np.einsum("ti,ij,tj->t", u, model.G_tip[0], u) if model.stiffening else 0.0
        L = float(model.length[0])
        c, s = np.cos(theta), np.sin(theta)
        tip = np.stack([(L + ux) * c - w * s, (L + ux) * s + w * c, np.zeros_like(theta)],
                       axis=-1)
        E = _sl.energy(model, u[:, None, :], th_d[:, None], u_d[:, None, :])
        en = energy_datasets(E.kinetic[:, 0], E.strain[:, 0], 0.0, X[:, 2 * n],
                             E.vibration[:, 0] - E.strain[:, 0])
        return {
            "theta": theta[:, None], "theta_dot": th_d[:, None],
            "q": (theta + u @ dphi0)[:, None], "q_dot": (th_d + u_d @ dphi0)[:, None],
            "modal": u, "modal_dot": u_d,
            "tip_deflection": w[:, None],
            "tip_position": tip, **en,
        }

    def units(self) -> dict[str, str]:
        return COMMON_UNITS

    def log_attrs(self, system) -> dict:
        """Its coordinate (``theta``) and the paper's single-link layout (``LAYOUTS``)."""
        return {"coordinates": ",".join(self.coordinates), "layout": "single-link"}


@dataclass(frozen=True)
class ChainPlant:
    """The modal chain (``flexsim.model.chain``) as a ``Plant``: y = [ψ?, θ, q], x = [y, ẏ, W]."""

    model: ChainModel
    engine: str = "modal-chain"
    point_torquers = True

    @property
    def coordinates(self) -> tuple[str, ...]:
        return coordinate_names(self.model.base_rotation, len(self.model.links))

    @property
    def actuated_index(self) -> np.ndarray:
        """Its actuated coordinates in y = [ψ?, θ, q]: ψ (base rotation), the frame angles."""
        model = self.model
        lead = [0] if model.base_rotation else []
        return np.concatenate([lead, model.theta_index]).astype(int)

    @property
    def n_state(self) -> int:
        return 2 * self.model.n + 1

    def dynamics(self, torque: Torque, act: np.ndarray | None = None) -> RHS:
        """``flexsim.model.chain.rhs`` (with the point torquers' columns ``act``)."""
        from flexsim.model.chain import rhs

        return rhs(self.model, torque, act)

    #: its M is the paper's, truncated at quadratic order (Eq. 38): the monitors check that it
    #: stays positive definite (``flexsim.results.monitors.check_chain``)
    truncated_mass = True

    def mass_matrix(self, y: np.ndarray) -> np.ndarray:
        """M(y) (B, n, n) for y (B, n) (``flexsim.model.chain.mass_matrix``)."""
        from flexsim.model.chain import mass_matrix

        return mass_matrix(self.model, y)

    def omega_max(self, x0: np.ndarray) -> float:
        """The highest elastic frequency [rad/s] linearised at rest in the configuration of
        x0 (1, n_state), joints free (``flexsim.model.chain.chain_frequencies``); 0 without
        modes.  The monitors' RK4 margin reads it."""
        from flexsim.model.chain import chain_frequencies

        w = chain_frequencies(self.model, np.asarray(x0)[:, :self.model.n])
        return float(w[-1]) if w.size else 0.0

    def frequencies(self, x0: np.ndarray, joint: str = "free") -> np.ndarray:
        """Elastic frequencies of M(y0) and the links' stiffness K (``_elastic_frequencies``)."""
        from flexsim.model.chain import mass_matrix

        model = self.model
        M = mass_matrix(model, np.asarray(x0, float)[None, :model.n])[0]
        K = np.zeros_like(M)
        for L in model.links:
            K[np.ix_(L.q_index, L.q_index)] = L.k[0]
        qi = np.concatenate([L.q_index for L in model.links]).astype(int)
        from flexsim.model.chain import outputs

        E = outputs(model, np.eye(model.n))["q"].T          # q = E y (Eq. 27: linear in y)
        return _elastic_frequencies(M, K, qi, joint, E)

    def readings(self, x: np.ndarray, sensors: Sensors
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The encoders of Eq. 27 (``flexsim.model.chain.outputs``: linear in y, so the same
        map gives the rates) and y_j = C_j q_j per link."""
        from flexsim.model.chain import outputs

        n = self.model.n
        yv, ydv = x[:n].T, x[n:2 * n].T
        q, q_d = outputs(self.model, yv)["q"], outputs(self.model, ydv)["q"]
        return (q, q_d) + _linear_readings(sensors, yv, ydv)

    def terms(self, y: np.ndarray, yd: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M, G, B of Eqs. 18-22 (``flexsim.model.chain.dynamics``)."""
        from flexsim.model.chain import dynamics

        return dynamics(self.model, np.atleast_2d(y), np.atleast_2d(yd))

    def integrate(self, torque: Torque, x0: np.ndarray, dt: float, n_steps: int,
                  record_every: int = 1):
        """The whole RK4 integration compiled (``flexsim.model.chain_numba.integrate``):
        (t (R,), X (R, B, 2n+1), torque records, n_done), equal to stepping ``dynamics`` with
        ``flexsim.rk4.integrate`` to round-off; None where the kernel does not apply (a
        torque other than ``JointInputs`` of sine / versine / bang-bang / table / no-input
        profiles): then step ``dynamics``."""
        if self.model.packed is None:
            return None
        from flexsim.model.chain_numba import integrate

        return integrate(self.model, torque, x0, dt, n_steps, record_every)

    def outputs(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """Datasets of recorded states X (R, 2n+1): ``flexsim.model.chain.outputs`` (encoders of
        Eq. 27, tip deflections, end point) and ``energy``, plus the modal coordinates."""
        from flexsim.model.chain import energy, outputs

        model = self.model
        n = model.n
        y, yd = X[:, :n], X[:, n:2 * n]
        rig = np.concatenate([model.theta_index] if not model.base_rotation
                             else [[0], model.theta_index])
        out = outputs(model, y)
        outd = outputs(model, yd)  # encoder readings are linear in y: the same map gives rates
        E = energy(model, y, yd)
        en = energy_datasets(E["kinetic"], E["strain"], E["gravity"], X[:, 2 * n],
                             E["vibration"] - E["strain"])
        qi = (np.concatenate([L.q_index for L in model.links]) if model.links
              else np.zeros(0, int))
        data = {
            "theta": y[:, rig], "theta_dot": yd[:, rig],
            "q": out["q"], "q_dot": outd["q"],
            "modal": y[:, qi], "modal_dot": yd[:, qi],
            "tip_deflection": out["tip_deflection"],
            "tip_deflection_out": out["tip_deflection_out"],
            "tip_position": out["tip_position"], **en,
        }
        return data

    def log_attrs(self, system) -> dict:
        return chain_log_attrs(self, system)

    def units(self) -> dict[str, str]:
        return COMMON_UNITS


@dataclass(frozen=True)
class NLChainPlant:
    """The modal chain with exact kinematics / full kinetic energy / orientation constraints
    (``flexsim.model.chain_nl``) as a ``Plant``: y = [ψ?, θ, q], x = [y, ẏ, W] as
    ``ChainPlant``, with the same log datasets and definitions."""

    nl: object                 # flexsim.model.chain_nl.NLChain
    engine: str = "nonlinear-chain"
    #: a batch's arms, one per case, nl the first (a sweep over link data on one planar
    #: link: ``chain_nl.integrate``'s ``cases``); empty: every case is nl's
    cases: tuple = ()
    #: whether ``integrate`` makes the log's values of its records (energies, end point, tip:
    #: its fifth element); the rigid arm beside a run is logged by its angles alone
    #: (``simulate_chain.plant_log``), and a sweep batch's records of them cost ~0.06 MB a
    #: case of 1,000 steps of fresh memory
    records: bool = True
    point_torquers = True

    @property
    def coordinates(self) -> tuple[str, ...]:
        return coordinate_names(self.nl.base_rotation, self.nl.n_links)

    @property
    def actuated_index(self) -> np.ndarray:
        """Its actuated coordinates in y: the first ``n_joints`` (ψ?, the frame angles)."""
        return np.arange(int(self.nl.n_joints))

    @property
    def n_state(self) -> int:
        return 2 * self.nl.n + 1

    def frequencies(self, x0: np.ndarray, joint: str = "free") -> np.ndarray:
        """Elastic frequencies of its M(y0) and stiffness (``_elastic_frequencies``)."""
        from flexsim.model.chain_nl import encoder_matrix, evaluate, modal_index, stiffness_matrix

        y0 = np.asarray(x0, float)[None, :self.nl.n]
        M = evaluate(self.nl, y0, np.zeros_like(y0))["M"][0]
        return _elastic_frequencies(M, stiffness_matrix(self.nl), modal_index(self.nl), joint,
                                    encoder_matrix(self.nl))

    def readings(self, x: np.ndarray, sensors: Sensors
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The encoders q = E y (``flexsim.model.chain_nl.encoder_matrix``, Eq. 27, as the log's
        ``q``) and y_j = C_j q_j per link: the modal coordinates read as on the paper's chain
        (slopes and curvatures of the field exactly, deflections to first order)."""
        from flexsim.model.chain_nl import encoder_matrix

        n = self.nl.n
        yv, ydv = x[:n].T, x[n:2 * n].T
        E = encoder_matrix(self.nl)
        return (yv @ E.T, ydv @ E.T) + _linear_readings(sensors, yv, ydv)

    def dynamics(self, torque: Torque, act: np.ndarray | None = None) -> RHS:
        """f(t, x, t_mid) on the batch-last x (2n+1, B); ``torque(t, t_mid)`` gives the joint
        torques (B|1, p) and, with point torquers ``act`` (n, a) (Eq. 30), their torques
        after them (B|1, p + a); the last row integrates the input power."""
        from flexsim.model.chain_nl import accelerations

        m = self.nl
        n, p = m.n, m.n_joints

        def f(t: float, x: np.ndarray, t_mid: float) -> np.ndarray:
            T = np.atleast_2d(torque(t, t_mid))
            F = None
            if act is not None and act.shape[1]:
                T = np.broadcast_to(T, (x.shape[1], T.shape[1]))
                F = T[:, p:] @ act.T
            ydd, pw = accelerations(m, x[:n].T, x[n:2 * n].T, T[:, :p], F)
            out = np.empty_like(x)
            out[:n] = x[n:2 * n]
            out[n:2 * n] = ydd.T
            out[2 * n] = pw
            return out

        return f

    def integrate(self, torque: Torque, x0: np.ndarray, dt: float, n_steps: int,
                  record_every: int = 1):
        """``ChainPlant.integrate``'s contract, by ``flexsim.model.chain_nl.integrate``, and a
        fifth element: the log's values the planar single link's kernel makes during the
        integration (``outputs``'s ``records``), else None."""
        from flexsim.model.chain_nl import integrate

        return integrate(self.nl, torque, x0, dt, n_steps, record_every, records=self.records,
                         cases=self.cases or None)

    #: its M is the full kinetic energy's, positive definite by construction
    truncated_mass = False

    def mass_matrix(self, y: np.ndarray) -> np.ndarray:
        """M(y) (B, n, n) for y (B, n)."""
        from flexsim.model.chain_nl import evaluate

        return evaluate(self.nl, y, np.zeros_like(y))["M"]

    def omega_max(self, x0: np.ndarray) -> float:
        """As ``ChainPlant.omega_max``, by ``flexsim.model.chain_nl.frequencies`` (kept per
        chain and configuration: a sweep's cases on one arm compute it once); 0 without
        modes."""
        from flexsim.model.chain_nl import frequencies

        w = frequencies(self.nl, np.asarray(x0)[0, :self.nl.n])
        return float(w[-1]) if w.size else 0.0

    def terms(self, y: np.ndarray, yd: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M, G, B of the nonlinear chain (``flexsim.model.chain_nl.evaluate``)."""
        from flexsim.model.chain_nl import evaluate

        e = evaluate(self.nl, np.atleast_2d(y), np.atleast_2d(yd))
        return e["M"], e["G"], e["B"]

    def outputs(self, X: np.ndarray, records: np.ndarray | None = None
                ) -> dict[str, np.ndarray]:
        """Datasets of recorded states X (R, 2n+1), defined as ``ChainPlant.outputs``: the
        tip deflections are the tip's transverse positions in each link's frame.  On the
        planar single link's kernel the values that need the terms (energies, end point, tip)
        are its ``records`` (R, N_RECORD): the integration's own (``integrate``), or made here
        by the same compiled arithmetic, so both give the same bits."""
        from flexsim.model.chain_nl import encoder_matrix, evaluate, modal_index

        m = self.nl
        n = m.n
        y, yd = X[:, :n], X[:, n:2 * n]
        rig = np.arange(m.n_joints)
        qi = modal_index(m)
        E = encoder_matrix(m)
        pot = np.zeros(y.shape[0])
        for j in range(m.n_links):
            o, N = int(m.qoff[j]), int(m.Ny[j] + m.Nz[j])
            q = y[:, o:o + N]
            pot += 0.5 * ((q @ m.K[j, :N, :N]) * q).sum(axis=1)
        if records is None:
            ev = evaluate(m, y, yd)
            records = ev["records"]
        if records is not None:     # the planar link: (kinetic, gravity, K_rel, end, tip)
            en = energy_datasets(records[:, 0], pot, records[:, 1], X[:, 2 * n],
                                 records[:, 2])
            tips = records[:, 6:7], records[:, 7:8], records[:, 3:6].copy()
        else:
            kin = 0.5 * np.einsum("ba,bac,bc->b", yd, ev["M"], yd)
            en = energy_datasets(kin, pot, ev["gravity"], X[:, 2 * n],
                                 relative_kinetic(ev["M"], yd, rig))
            tips = ev["tip_deflection"], ev["tip_deflection_out"], ev["end"].copy()
        return {
            "theta": y[:, rig], "theta_dot": yd[:, rig],
            "q": y @ E.T, "q_dot": yd @ E.T,
            "modal": y[:, qi], "modal_dot": yd[:, qi],
            "tip_deflection": tips[0], "tip_deflection_out": tips[1],
            "tip_position": tips[2], **en,
        }

    def log_attrs(self, system) -> dict:
        return chain_log_attrs(self, system)

    def units(self) -> dict[str, str]:
        return COMMON_UNITS
