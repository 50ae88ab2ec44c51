r"""Linear analysis of a sampled closed loop (issue 21): ``flexsim loop SCENARIO``.

The closed loop is a map from one sample to the next: at t_k the controller reads the sensors
(``flexsim.drivers.closed_loop_chain.measure``), estimates (``estimate``), evaluates its law
(``control_torque``, the damping layer), queues the torque behind its delay, and the plant
integrates under the held torque for h = ``sample_time`` (RK4 at dt, as the run does).  Its state
is z = [plant state x (the work row left out), the torques already queued (delay), the damping
filter's state, the previous modal-rate estimate (``top-row``)].  ``loop_analysis`` linearises
that map about the start with the reference held there, z_{k+1} ≈ Φ z_k, by central
differences of the driver's own functions (step ``EPS``), so what is analysed is the loop that
runs, sensing and hold and delay included (noise and encoder resolution left out).

Reported: the spectral radius ρ = max |λ(Φ)|, the worst eigenvalue's frequency ω = |arg λ|/h
[rad/s] and damping ratio ζ = −ln|λ| / |ln λ|, and stable (ρ < 1 − ``MARGIN``), marginal
(|ρ − 1| ≤ ``MARGIN``: e.g. undamped modes that the law leaves alone) or unstable.  A loop that
is unstable here diverges from any small disturbance; one that is stable here may still
diverge at large amplitude (the nonlinear plant), which only a run shows.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.scenario import Scenario

EPS = 1e-4
MARGIN = 1e-3


@dataclass(frozen=True)
class LoopReport:
    name: str
    plant: str
    sample_time: float
    n_states: int
    eigenvalues: np.ndarray     # all, by decreasing modulus
    spectral_radius: float
    worst_frequency: float      # [rad/s]
    worst_damping: float        # [-]
    verdict: str                # stable | marginal | unstable

    def as_dict(self) -> dict:
        return {"name": self.name, "plant": self.plant, "sample_time_s": self.sample_time,
                "n_states": self.n_states, "spectral_radius": self.spectral_radius,
                "worst_frequency_rad_s": self.worst_frequency,
                "worst_damping_ratio": self.worst_damping, "verdict": self.verdict}


def _quiet(cl):
    """The loop without sensor noise and encoder resolution, the reference held at start."""
    from flexsim.drivers.closed_loop_chain import HoldReference

    links = tuple(replace(ls, noise=0 * ls.noise, rate_noise=0 * ls.rate_noise)
                  for ls in cl.links)
    refs = tuple(HoldReference(np.asarray(fn(0.0)[0], float).reshape(1)) for fn in cl.references)
    return replace(cl, links=links, enc_noise=0 * cl.enc_noise,
                   enc_rate_noise=0 * cl.enc_rate_noise, enc_resolution=0 * cl.enc_resolution,
                   references=refs)


def sample_map(cl, z: np.ndarray) -> np.ndarray:
    """z_{k+1} (n_z, B) from z_k (n_z, B) at t = 0 (module docstring)."""
    from flexsim.drivers.closed_loop_chain import control_torque, estimate, measure
    from flexsim.rk4 import RK4, rk_step

    x0 = cl.plant_system.x0
    nx = x0.shape[1] - 1
    B = z.shape[1]
    P, d = cl.n_inputs, cl.delay
    vi = cl.modal_index
    nxi = cl.damping.n_state if cl.damping is not None else 0
    x = np.vstack([z[:nx], np.zeros((1, B))])
    o = nx
    pending = [z[o + i * P:o + (i + 1) * P].T.copy() for i in range(d)]
    o += d * P
    xi = z[o:o + nxi].T.copy() if nxi else None
    o += nxi
    top = cl.kind == "top-row"
    ud_prev = z[o:o + vi.size].T if top else None
    rng = np.random.default_rng(0)
    q, q_d, s, s_d = measure(cl, x, rng)
    est = estimate(cl, q, q_d, s, s_d)
    v_dd = np.zeros((B, vi.size))
    ud = None
    if top:
        ud = est.y_d[:, vi]
        v_dd = (ud - ud_prev) / cl.h
    off = None
    if cl.damping is not None:
        off = cl.damping.offset(xi, cl.p)
        add, xi = cl.damping(xi, s, z_applied_torque(cl, z, B))
    T_c = control_torque(cl, est, 0.0, pending, v_dd, (q, q_d, s, s_d), off)
    if cl.damping is not None:
        T_c = T_c.copy()
        T_c[:, :add.shape[1]] += add
    pending.append(T_c)
    T = pending.pop(0)
    f = cl.plant.dynamics(T)
    for i in range(cl.steps_per_sample):
        x = rk_step(RK4, f, i * cl.dt, x, cl.dt)
    parts = [x[:nx]] + [p.T for p in pending]
    if nxi:
        parts.append(xi.T)
    if top:
        parts.append(ud.T)
    parts.append(T.T)  # the torque now held (the static part of the next PPF reading)
    return np.vstack(parts)


def z_applied_torque(cl, z: np.ndarray, B: int) -> np.ndarray:
    """The torque held over the sample before t_k: the last block of z."""
    P = cl.n_inputs
    return z[-P:].T


def _state_size(cl) -> tuple[int, np.ndarray]:
    nx = cl.plant_system.x0.shape[1] - 1
    n = (nx + cl.delay * cl.n_inputs + (cl.damping.n_state if cl.damping is not None else 0)
         + (cl.modal_index.size if cl.kind == "top-row" else 0) + cl.n_inputs)
    z0 = np.zeros(n)
    z0[:nx] = cl.plant_system.x0[0, :nx]
    return n, z0


def loop_analysis(scenario: Scenario, plant: str | None = None, modes: int | None = None,
                  ) -> LoopReport:
    """Linearise the scenario's sampled closed loop about its start (module docstring);
    ``plant`` ``modal`` | ``exact`` overrides ``model.engine``, ``modes`` every link's
    ``modes``."""
    from flexsim.drivers.closed_loop_chain import build_chain_closed_loop

    spec = scenario.spec
    if spec.controller is None:
        raise ScenarioError("controller", "flexsim loop needs a closed-loop scenario")
    if plant not in (None, "modal", "exact"):
        raise ScenarioError("--plant", f"modal or exact, got {plant!r}")
    if plant is not None or modes is not None:
        from flexsim.scenario import validate

        import yaml

        data = yaml.safe_load(scenario.text) if scenario.text else spec.model_dump(
            exclude_none=True)
        if plant is not None:
            data.setdefault("model", {})["engine"] = plant
        if modes is not None:
            if modes < 0:
                raise ScenarioError("--modes", f"must be >= 0, got {modes}")
            for lk in data["links"]:
                lk["modes"] = int(modes)
        scenario = validate(data, scenario.base_dir, scenario.name)
    cl = _quiet(build_chain_closed_loop(scenario))
    return analyse(cl, scenario.name, plant or scenario.spec.model.engine)


def analyse(cl, name: str = "", plant: str = "") -> LoopReport:
    """The report of a built closed loop ``cl`` (``build_chain_closed_loop``)."""
    n, z0 = _state_size(cl)
    Z = np.repeat(z0[:, None], 2 * n, axis=1)
    idx = np.arange(n)
    Z[idx, 2 * idx] += EPS
    Z[idx, 2 * idx + 1] -= EPS
    with np.errstate(all="ignore"):
        out = sample_map(cl, Z)
    Phi = (out[:, 0::2] - out[:, 1::2]) / (2 * EPS)
    if not np.all(np.isfinite(Phi)):
        raise ScenarioError("controller", "the sampled loop map is not finite at the start")
    lam = np.linalg.eigvals(Phi)
    lam = lam[np.argsort(-np.abs(lam), kind="stable")]
    w = lam[0]
    rho = float(abs(w))
    h = cl.h
    ln = np.log(w) if w != 0 else complex(-np.inf, 0)
    freq = float(abs(ln.imag) / h) if np.isfinite(ln.real) else 0.0
    zeta = float(-ln.real / abs(ln)) if np.isfinite(ln.real) and abs(ln) > 0 else 1.0
    verdict = ("unstable" if rho > 1 + MARGIN else "marginal" if rho >= 1 - MARGIN
               else "stable")
    return LoopReport(name, plant, h, n, lam, rho, freq, zeta, verdict)


def format_report(rep: LoopReport) -> str:
    lines = [f"closed loop {rep.name} on the {rep.plant} plant, h = {rep.sample_time:g} s, "
             f"{rep.n_states} states",
             f"  spectral radius max|z| = {rep.spectral_radius:.6f}  ({rep.verdict})",
             f"  worst eigenvalue: z = {rep.eigenvalues[0]:.6g}, frequency "
             f"{rep.worst_frequency:.4g} rad/s, damping ratio {rep.worst_damping:.4g}"]
    return "\n".join(lines)
