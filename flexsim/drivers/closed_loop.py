"""The paper's single link in the closed-loop driver (Section III, Section V Figs. 9-12).

Every closed loop runs in ``flexsim.drivers.closed_loop_chain`` (sense → estimate → control model →
law → held torque; its module docstring).  What is particular to the paper's single link — one
undamped link in a horizontal plane, in-plane modes only, no point torquers
(``flexsim.scenario.kind.loop_closed_form``) — lives here:

* ``SingleLinkLoopPlant``: the plant integrated in closed form (Eqs. 54-55 with all N modes,
  ``flexsim.model.single_link.rhs``, the fast path), its encoder q = θ + φ'_a(0) u_a (Eq. 27)
  and distributed readings y = C u, the rigid comparison link I_1 θ̈ = T (integrated exactly
  over each step of constant torque) and the log layout of ``flexsim.drivers.simulate.to_log``;
* the control models on the link's own integrals with its ``stiffening``/``softening`` flags
  (``single_link_control``, ``flexsim.controllers.models``): ``rigid``
  I_1 θ̈ = T; ``modal`` = the driver's ``reduced`` (Eq. 28; on pinned-free functions f = 0 and
  it is Eq. 54 on N_c modes, Eq. 61 for one); ``top-row`` (Eq. 29);
* the summary of a single-link closed-loop log (``closed_loop_summary``).

The single-link log carries, beyond ``flexsim.drivers.simulate.to_log``, what the driver adds to
every closed-loop log (``flexsim.drivers.closed_loop_chain``): ``reference/*``
(``reference/torque_rigid`` =
I_1 θ̈_a, Fig. 12), ``tracking_error`` (θ_a − θ), ``tracking_error_rate``, ``estimate/*``,
``measurement/*``, ``control/torque_computed`` and the attributes ``closed_loop``, ``law``,
``control_model``, ``feedback``, ``modes_estimated``, ``sample_time``, ``C1``..``C4``,
``extraction_cond``, ...

The driver's functions are ``flexsim.drivers.closed_loop_chain``'s (``build_chain_closed_loop``,
``run_chain_closed_loop``, ``simulate_chain_closed_loop``, ``to_chain_closed_loop_log``); this
module imports nothing of it (it sits below the driver).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsim.build import System
from flexsim.controllers.models import ModalControlModel, RigidControlModel, modal_control_model
from flexsim.drivers.simulate import to_log
from flexsim.drivers.trajectory import Trajectory
from flexsim.model.beam import BeamModes
from flexsim.model.integrals import modal_integrals
from flexsim.model.single_link import SingleLinkModel, rhs
from flexsim.results.log import Log
from flexsim.scenario import ScenarioSpec


@dataclass(frozen=True)
class SingleLinkLoopPlant:
    """The single link of Eqs. 54-55 as the closed-loop driver's plant (module docstring).

    State x (2N+3, B) batch-last, rows [θ, u, θ̇, u̇, W]; the torque T held over a sample is
    (B, 1).
    """

    model: SingleLinkModel
    C: np.ndarray     # (S, N) distributed sensors on the plant's modes
    I1: float

    def dynamics(self, T: np.ndarray):
        T0 = T[:, 0]
        return rhs(self.model, lambda t, t_mid: T0)

    def readings(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """Noise-free q, q̇ (B, 1) (Eq. 27) and y, ẏ (B, S)."""
        n = self.model.n_modes + 1
        dphi0 = self.model.dphi0[0]
        u, u_d = x[1:n], x[n + 1:2 * n]
        q = x[0] + dphi0 @ u
        q_d = x[n] + dphi0 @ u_d
        return q[:, None], q_d[:, None], (self.C @ u).T, (self.C @ u_d).T

    def rigid_start(self, x0: np.ndarray) -> np.ndarray:
        """The rigid link (3, B): θ, θ̇ of the plant at t = 0 (and a zero work row)."""
        n = self.model.n_modes + 1
        xr = np.zeros((3, x0.shape[0]))
        xr[0], xr[1] = x0[:, 0], x0[:, n]
        return xr

    def rigid_step(self, T: np.ndarray):
        """One step of I_1 θ̈ = T under the held torque (exact for a constant T)."""
        I1 = self.I1

        def step(t: float, xr: np.ndarray, dt: float) -> np.ndarray:
            acc = T[:, 0] / I1
            xr[0] += dt * xr[1] + 0.5 * dt * dt * acc
            xr[1] += dt * acc
            return xr

        return step

    def torque_rigid(self, ref: np.ndarray, ref_d: np.ndarray, ref_dd: np.ndarray) -> np.ndarray:
        """I_1 θ̈_a (R, 1): the torque a rigid link needs along the reference (Fig. 12)."""
        return self.I1 * ref_dd

    def tip_rigid(self, ref: np.ndarray) -> np.ndarray:
        """The rigid link's end point (R, 3) at the reference angle: L (cos θ_a, sin θ_a, 0)."""
        L = float(self.model.length[0])
        th = ref[:, 0]
        return np.stack([L * np.cos(th), L * np.sin(th), np.zeros_like(th)], axis=1)

    def base_log(self, cl, traj: Trajectory, rigid: Trajectory) -> Log:
        """``flexsim.drivers.simulate.to_log`` of case 0 (``cl.system``: the built ``System``)."""
        return to_log(cl.system, Trajectory(traj.t, traj.X, traj.torque[:, :, 0], traj.n_done),
                      rigid)


def single_link_plant(system: System, C: np.ndarray) -> SingleLinkLoopPlant:
    return SingleLinkLoopPlant(system.model, C, float(system.integrals.I_origin))


def single_link_control(spec: ScenarioSpec, system: System, kind: str,
                        modes_c: BeamModes) -> RigidControlModel | ModalControlModel:
    """The control model ``kind`` (rigid | reduced | top-row) of the link on the N_c modes
    ``modes_c`` (module docstring)."""
    if kind == "rigid":
        return RigidControlModel(system.integrals.I_origin)
    link = spec.links[0]
    return modal_control_model(modal_integrals(modes_c), link.length, modes_c.n,
                               spec.model.stiffening, spec.model.softening, kind == "top-row")


