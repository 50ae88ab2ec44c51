"""The sweep's kernels: one batch integrated and every case reduced to its row of metrics
(``run_batch_task``: ``run_single_task``, ``run_chain_task``, ``run_group_task``).

Metrics per case (one row in ``summary.h5`` / ``summary.csv``; sampled at the recorded steps, as
``flexsim run``'s summary is)
-----------------------------------------------------------------------------------------------
=============================  ======  ==================================================
theta_final_rad                rad     target θ_f (NaN when the input gives an amplitude)
maneuver_time_s                s       recorded time nearest T (NaN without a maneuver)
theta_at_T_rad                 rad     θ at that time
theta_error_at_T_rad           rad     θ(T) − θ_f
theta_end_rad                  rad     θ at the end of the run
theta_error_end_rad            rad     θ(end) − θ_f: the final angle error
max_abs_tip_deflection_m       m       max over time of |φ_a(L) u_a|
tip_deflection_ratio           -       max |tip deflection| / L
max_abs_torque_Nm              N m     peak |joint torque|
max_abs_tracking_error_rad     rad     closed loop: max |θ_a − θ| over the run (NaN otherwise)
                                       (called max_tracking_error_rad before; old
                                       summaries and sweep files are read with the new name)
rms_tracking_error_rad         rad     closed loop: RMS of θ_a − θ over the recorded steps
work_at_T_J, work_end_J        J       work of the torque W (Eq. 57) at T and at the end
residual_vibration_energy_J    J       vibration energy at the end: strain + kinetic energy
                                       relative to the best-fit rigid arm (≥ 0,
                                       ``flexsim.model.energy``; was residual_elastic_energy_J)
diverged                       -       the state became non-finite (other metrics NaN)
diverged_at_s                  s       time by which it was non-finite (NaN otherwise)
small_motion_violated          -       the paper's model beyond small motions: the run's fitted
                                       rule, tip_deflection_ratio > SMALL_MOTION_LIMIT (0.0354)
=============================  ======  ==================================================

Chains (several links, base rotation, gravity, payload, out-of-plane modes): the single-angle
columns ``theta_*`` are NaN and each actuated coordinate C (``psi``, ``theta1``, ``theta2``, ...)
and link J (1, 2, ...) has its own columns: ``C_final_rad`` (target θ_f of that joint's input),
``C_at_T_rad``, ``C_error_at_T_rad``, ``C_end_rad``, ``C_error_end_rad`` (the final angle error of
that joint) [rad], ``max_abs_torque_C_Nm`` [N m], ``max_abs_tip_deflection_linkJ_m`` and, with
out-of-plane modes, ``max_abs_tip_deflection_out_linkJ_m`` [m].  There ``maneuver_time_s`` is
the longest maneuver of the joints (NaN when the run ends before it), ``max_abs_tip_deflection_m``
the largest in-plane tip deflection of any link, ``tip_deflection_ratio`` the largest of
max |tip deflection| / L_J over links and directions, ``max_abs_torque_Nm`` over all joints,
``residual_vibration_energy_J`` the chain's vibration energy (``flexsim.model.chain.energy``), as
``chain_summary`` reports them.  Closed loops: ``theta_final_rad`` is the reference's end value,
``theta_error_*`` are θ − θ_a; prescribed motion: ``theta_final_rad`` is NaN.

A case whose state stops being finite is flagged and does not disturb the others (single link
and chains: zeroed and carried on; closed loops, whose driver stops a batch at a divergence: the
batch is rerun case by case).

The functions sent to pool workers and Dask (``run_batch_task`` and those it calls) live at
module level here, so that they pickle by reference as ``flexsim.sweep.kernel.<name>``.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from flexsim.model.single_link import energy, rhs
from flexsim.results.log import Log
from flexsim.results.metrics import (
    ESTIMATE_METRICS,
    FLAGS,
    GEOMETRIC_DEVIATION_LIMIT,
    METRICS,
    SMALL_MOTION_LIMIT,
)
from flexsim.rk4 import run_steps
from flexsim.sweep.plan import AnyBatch, Batch, Case, ChainBatch, GroupBatch, case_plant

# ----------------------------------------------------------------------------- kernel ---

@dataclass
class BatchResult:
    """Metrics (each (B,)) of one batch, optional per-case logs, and timing."""

    case_ids: np.ndarray
    metrics: dict[str, np.ndarray]
    logs: list[Log] | None
    seconds: float
    case_steps: int
    extra: dict[str, Any] = field(default_factory=dict)


def _nearest_index(t_rec: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Per case, the first index of the increasing ``t_rec`` nearest to T (what
    ``np.argmin(np.abs(t_rec - T))`` gives, ties to the earlier record); -1 for NaN.  By
    bisection: the nearest record is a neighbour of T's insertion point (the (records x cases)
    distance table cost 15 ms per 2500-case batch)."""
    out = np.full(T.shape, -1)
    ok = np.isfinite(T)
    if ok.any():
        Tk = T[ok]
        if t_rec.size == 1:
            out[ok] = 0
            return out
        i = np.clip(np.searchsorted(t_rec, Tk), 1, t_rec.size - 1)
        left = np.abs(t_rec[i - 1] - Tk) <= np.abs(t_rec[i] - Tk)
        out[ok] = np.where(left, i - 1, i)
    return out


def _integrate_isolating(f, x: np.ndarray, dt: float, n_steps: int, record_every: int,
                         record, bad: np.ndarray, done: np.ndarray) -> np.ndarray:
    """RK4 over a batch-last state x (n_state, B), isolating cases that diverge.

    Every ``max(record_every, 50)`` steps (as ``flexsim.rk4.integrate`` checks) and at the last
    step, a case whose state is not finite is flagged in ``bad``, its step count stored in
    ``done``, and its column zeroed so it cannot disturb the batch; ``record(r, x)`` is called
    for every recorded state.  Returns the final state.
    """
    return run_steps(f, x, dt, n_steps, record_every, record, divergence="isolate",
                     isolated=(bad, done)).x


def run_batch_task(batch: AnyBatch) -> BatchResult:
    """Integrate one batch (RK4, the batch's dt) and reduce every case to its metrics."""
    if isinstance(batch, ChainBatch):
        return run_chain_task(batch)
    if isinstance(batch, GroupBatch):
        return run_group_task(batch)
    return run_single_task(batch)


def _single_numpy(batch: Batch, t_rec: np.ndarray, iT: np.ndarray, keep: bool) -> tuple:
    """``run_single_task``'s numpy loop (``compiled=False``): the final states (2N+3, B), the
    energies and the reductions the compiled kernel returns, and the histories if kept."""
    model, B, dt = batch.model, batch.size, batch.dt
    N = model.n_modes
    n = N + 1
    re, n_steps = batch.record_every, batch.n_steps
    n_rec = t_rec.size
    f = rhs(model, batch.torque)
    at_T = {int(r): np.flatnonzero(iT == r) for r in np.unique(iT[iT >= 0])}
    phiL = np.ascontiguousarray(model.phi_tip.T)           # (N, B')
    hist = np.empty((n_rec, 2 * N + 3, B)) if keep else None
    hist_tau = np.empty((n_rec, B)) if keep else None
    x = np.ascontiguousarray(batch.x0.T)
    max_w = np.zeros(B)
    max_tau = np.zeros(B)
    theta_T = np.full(B, np.nan)
    work_T = np.full(B, np.nan)
    done = np.full(B, n_steps)          # steps completed while finite
    bad = np.zeros(B, bool)

    def record(r: int, x: np.ndarray) -> None:
        w = np.zeros(B)
        for i in range(N):
            w += phiL[i] * x[1 + i]
        np.maximum(max_w, np.abs(w), out=max_w)
        tr = t_rec[r]
        tau = batch.torque(tr, tr + 0.5 * dt)
        np.maximum(max_tau, np.abs(tau), out=max_tau)
        rows = at_T.get(r)
        if rows is not None:
            theta_T[rows] = x[0, rows]
            work_T[rows] = x[2 * n, rows]
        if hist is not None:
            hist[r] = x
            hist_tau[r] = tau

    with np.errstate(all="ignore"):
        x = _integrate_isolating(f, x, dt, n_steps, re, record, bad, done)
        u, th_d, u_d = x[1:n].T, x[n], x[n + 1:2 * n].T
        E = energy(model, u, th_d, u_d)
    return x, E, max_w, max_tau, theta_T, work_T, done, bad, hist, hist_tau


def _single_metrics(batch: Batch, t_rec: np.ndarray, iT: np.ndarray, x: np.ndarray, n: int,
                    E, max_w, max_tau, theta_T, work_T) -> dict[str, np.ndarray]:
    """The single-link batch's metric columns from its reductions (``run_single_task``)."""
    B = batch.size
    L = batch.length
    th_f = batch.theta_final
    has_T = iT >= 0
    ratio = max_w / L
    m = {
        "theta_final_rad": th_f,
        "maneuver_time_s": np.where(has_T, t_rec[np.maximum(iT, 0)], np.nan),
        "theta_at_T_rad": theta_T,
        "theta_error_at_T_rad": theta_T - th_f,
        "theta_end_rad": x[0].copy(),
        "theta_error_end_rad": x[0] - th_f,
        "max_abs_tip_deflection_m": max_w,
        "tip_deflection_ratio": ratio,
        "max_abs_torque_Nm": max_tau,
        "max_abs_tracking_error_rad": np.full(B, np.nan),
        "rms_tracking_error_rad": np.full(B, np.nan),
        "work_at_T_J": work_T,
        "work_end_J": x[2 * n].copy(),
        "residual_vibration_energy_J": E.vibration,
    }
    return m


def run_single_task(batch: Batch, compiled: bool | None = None) -> BatchResult:
    """Integrate a single-link batch (RK4, Eqs. 54-55) and reduce every case to its metrics.

    ``compiled`` as in ``flexsim.drivers.simulate.run_batch``: by default the compiled kernel
    (``flexsim.model.single_link_numba``, threads over cases for large batches in the main
    process, serial in pool workers), else the numpy loop; the same metrics either way (~1e-15
    relative), and per case the same bits whatever the batch a case is integrated in.
    """
    t_start = time.perf_counter()
    model, B, dt = batch.model, batch.size, batch.dt
    N = model.n_modes
    n = N + 1
    re, n_steps = batch.record_every, batch.n_steps
    n_rec = n_steps // re + 1
    t_rec = dt * re * np.arange(n_rec)
    iT = _nearest_index(t_rec, batch.maneuver_time)
    keep = batch.systems is not None
    kernel = None
    if compiled is not False:
        from flexsim.model import single_link_numba as kernel
    if kernel is not None and not kernel.supports(batch.torque):
        kernel = None
    if kernel is not None:
        res = kernel.integrate(model, batch.torque, batch.x0, dt, n_steps, re, isolate=True,
                               keep=keep, t_rec=t_rec, i_T=iT)
        x = np.ascontiguousarray(res.x_final.T)
        max_w, max_tau, theta_T, work_T = res.max_w, res.max_tau, res.theta_T, res.work_T
        done, bad = res.done, res.bad
        hist = res.X.transpose(0, 2, 1) if keep else None       # (n_rec, 2N+3, B) views
        hist_tau = res.tau if keep else None
        with np.errstate(all="ignore"):
            E = energy(model, x[1:n].T, x[n], x[n + 1:2 * n].T)
    else:
        x, E, max_w, max_tau, theta_T, work_T, done, bad, hist, hist_tau = _single_numpy(
            batch, t_rec, iT, keep)
    m = _single_metrics(batch, t_rec, iT, x, n, E, max_w, max_tau, theta_T, work_T)
    _nan_where(bad, m, ("theta_final_rad",))
    _flag_divergence(m, bad, done * dt, m["tip_deflection_ratio"])
    logs = _case_logs(batch, t_rec, hist, hist_tau, done) if keep else None
    return BatchResult(batch.case_ids, m, logs, time.perf_counter() - t_start, B * n_steps)


def _case_logs(batch: Batch, t_rec, hist, hist_tau, done) -> list[Log]:
    """Per-case run logs (as ``flexsim run`` writes them: the monitors' attributes too) from
    the batch's records."""
    from flexsim.drivers.simulate import Trajectory, run_batch, to_log
    from flexsim.model.single_link import rigid_single_link
    from flexsim.results.monitors import monitor_run
    from flexsim.system import labelled

    systems = batch.systems
    assert systems is not None
    # one rigid link where the cases share it (a varied EI does not change it), else per case
    shared = len({(s.integrals.I_origin, s.integrals.mass, float(s.model.length[0]))
                  for s in systems}) == 1
    rm = rigid_single_link([s.integrals for s in systems] if not shared else systems[0].integrals,
                           [float(s.model.length[0]) for s in systems] if not shared
                           else float(systems[0].model.length[0]))
    N = batch.model.n_modes
    x0r = np.stack([batch.x0[:, 0], batch.x0[:, N + 1], np.zeros(batch.size)], axis=1)
    rigid = run_batch(rm, batch.torque, x0r, batch.dt, batch.n_steps, batch.record_every)
    logs = []
    for j, s in enumerate(systems):
        r = int(done[j]) // batch.record_every + 1 if done[j] < batch.n_steps else len(t_rec)
        traj = Trajectory(t_rec[:r], np.ascontiguousarray(hist[:r, :, j])[:, None, :],
                          hist_tau[:r, j:j + 1], int(done[j]))
        rig = Trajectory(rigid.t[:r], rigid.X[:r, j:j + 1], rigid.torque[:r, j:j + 1],
                         int(done[j]))
        log = to_log(s, traj, rig)
        logs.append(labelled(monitor_run(log, s)[0], s)[0] if batch.monitors else log)
    return logs


def _nan_where(bad: np.ndarray, m: dict[str, np.ndarray], keep: tuple[str, ...]) -> None:
    """Metrics of diverged cases become NaN, except the ``keep`` keys and the columns that
    are the case's inputs, known before it runs: the targets ``theta_final_rad`` and
    ``C_final_rad`` and ``maneuver_time_s`` (the recorded time nearest T of the planned run)."""
    inputs = re.compile(r"theta_final_rad|maneuver_time_s|(psi|theta\d+)_final_rad")
    for key in m:
        if key not in keep and not inputs.fullmatch(key):
            m[key] = np.where(bad, np.nan, m[key])


def _flag_divergence(m: dict[str, np.ndarray], bad: np.ndarray, t_bad: np.ndarray,
                     tip_ratio: np.ndarray) -> None:
    """The flags every batch reports: ``diverged``, ``diverged_at_s``, ``small_motion_violated``
    (max |tip deflection| / L above ``flexsim.results.metrics.SMALL_MOTION_LIMIT``, the run's
    fitted small-motion rule: these batches are the paper's model)."""
    m["diverged"] = bad.copy()
    m["diverged_at_s"] = np.where(bad, t_bad, np.nan)
    m["small_motion_violated"] = ~bad & (tip_ratio > SMALL_MOTION_LIMIT)


def _chain_metrics(batch: ChainBatch, t_rec, iT, x, coords, E, max_w, max_wz, max_tau, th_T,
                   work_T) -> dict[str, np.ndarray]:
    """The chain batch's metric columns, common and per coordinate and link, from its
    reductions (``run_chain_task``)."""
    B, n, links = batch.size, batch.model.n, batch.model.links
    th_end = x[coords]
    th_f = batch.theta_final.T                                   # (p, B)
    ratio = np.max(np.maximum(max_w, max_wz) / batch.length.T, axis=0)
    nanB = np.full(B, np.nan)
    m: dict[str, np.ndarray] = {
        "theta_final_rad": nanB, "maneuver_time_s": np.where(iT >= 0, t_rec[np.maximum(iT, 0)],
                                                             np.nan),
        "theta_at_T_rad": nanB, "theta_error_at_T_rad": nanB, "theta_end_rad": nanB,
        "theta_error_end_rad": nanB,
        "max_abs_tip_deflection_m": np.max(max_w, axis=0),
        "tip_deflection_ratio": ratio,
        "max_abs_torque_Nm": np.max(max_tau, axis=0),
        "max_abs_tracking_error_rad": nanB, "rms_tracking_error_rad": nanB,
        "work_at_T_J": work_T, "work_end_J": x[2 * n].copy(),
        "residual_vibration_energy_J": E["vibration"],
    }
    for c, name in enumerate(batch.names):
        m[f"{name}_final_rad"] = th_f[c]
        m[f"{name}_at_T_rad"] = th_T[c]
        m[f"{name}_error_at_T_rad"] = th_T[c] - th_f[c]
        m[f"{name}_end_rad"] = th_end[c].copy()
        m[f"{name}_error_end_rad"] = th_end[c] - th_f[c]
        m[f"max_abs_torque_{name}_Nm"] = max_tau[c]
    for j, L in enumerate(links):
        m[f"max_abs_tip_deflection_link{j + 1}_m"] = max_w[j]
        if L.N_z:
            m[f"max_abs_tip_deflection_out_link{j + 1}_m"] = max_wz[j]
    return m


def run_chain_task(batch: ChainBatch) -> BatchResult:
    """Integrate a chain batch (RK4; ``flexsim.model.chain.rhs`` on the (2n+1, B) state) and
    reduce each case to the common metrics plus per-coordinate and per-link columns."""
    from flexsim.model.chain import energy as chain_energy
    from flexsim.model.chain import rhs as chain_rhs

    t_start = time.perf_counter()
    model, B, dt = batch.model, batch.size, batch.dt
    n, re, n_steps = model.n, batch.record_every, batch.n_steps
    links = model.links
    coords = np.concatenate([[0], model.theta_index]) if model.base_rotation \
        else np.asarray(model.theta_index)
    p = len(coords)
    f = chain_rhs(model, batch.torque)
    n_rec = n_steps // re + 1
    t_rec = dt * re * np.arange(n_rec)
    T = np.where(batch.maneuver_time <= t_rec[-1] + 1e-12, batch.maneuver_time, np.nan)
    iT = _nearest_index(t_rec, T)
    at_T = {int(r): np.flatnonzero(iT == r) for r in np.unique(iT[iT >= 0])}
    keep = batch.systems is not None
    hist = np.empty((n_rec, 2 * n + 1, B)) if keep else None
    hist_tau = np.empty((n_rec, B, p)) if keep else None
    x = np.ascontiguousarray(batch.x0.T)
    max_w = np.zeros((len(links), B))
    max_wz = np.zeros((len(links), B))
    max_tau = np.zeros((p, B))
    th_T = np.full((p, B), np.nan)
    work_T = np.full(B, np.nan)
    done = np.full(B, n_steps)
    bad = np.zeros(B, bool)

    def record(r: int, x: np.ndarray) -> None:
        for j, L in enumerate(links):
            qi = L.q_index
            if L.N_y:
                w = np.einsum("bc,cb->b", L.phi_E[:, :L.N_y], x[qi[:L.N_y]])
                np.maximum(max_w[j], np.abs(w), out=max_w[j])
            if L.N_z:
                w = np.einsum("bc,cb->b", L.phi_E[:, L.N_y:], x[qi[L.N_y:]])
                np.maximum(max_wz[j], np.abs(w), out=max_wz[j])
        tr = t_rec[r]
        tau = np.broadcast_to(batch.torque(tr, tr + 0.5 * dt), (B, p))
        np.maximum(max_tau, np.abs(tau.T), out=max_tau)
        rows = at_T.get(r)
        if rows is not None:
            th_T[:, rows] = x[coords][:, rows]
            work_T[rows] = x[2 * n, rows]
        if hist is not None:
            hist[r] = x
            hist_tau[r] = tau

    with np.errstate(all="ignore"):
        x = _integrate_isolating(f, x, dt, n_steps, re, record, bad, done)
        E = chain_energy(model, np.ascontiguousarray(x[:n].T), np.ascontiguousarray(x[n:2 * n].T))
    m = _chain_metrics(batch, t_rec, iT, x, coords, E, max_w, max_wz, max_tau, th_T, work_T)
    _nan_where(bad, m, ("theta_final_rad",) + tuple(f"{c}_final_rad" for c in batch.names))
    _flag_divergence(m, bad, done * dt, m["tip_deflection_ratio"])
    logs = _chain_logs(batch, t_rec, hist, hist_tau, done) if keep else None
    return BatchResult(batch.case_ids, m, logs, time.perf_counter() - t_start, B * n_steps)


def _chain_logs(batch: ChainBatch, t_rec, hist, hist_tau, done) -> list[Log]:
    """Per-case chain logs (as ``flexsim run`` writes them: the monitors' attributes too) from
    the batch's records."""
    from flexsim.drivers.simulate import Trajectory
    from flexsim.drivers.simulate_chain import chain_log, run_chain_batch
    from flexsim.results.monitors import monitor_run
    from flexsim.system import labelled

    n, nr = batch.model.n, batch.rigid_model.n
    x0r = np.zeros((batch.size, 2 * nr + 1))
    x0r[:, :nr] = batch.x0[:, :nr]
    x0r[:, nr:2 * nr] = batch.x0[:, n:n + nr]
    with np.errstate(all="ignore"):
        rigid = run_chain_batch(batch.rigid_model, batch.torque, x0r, batch.dt, batch.n_steps,
                                batch.record_every)
    logs = []
    for j, s in enumerate(batch.systems or ()):
        r = int(done[j]) // batch.record_every + 1 if done[j] < batch.n_steps else len(t_rec)
        traj = Trajectory(t_rec[:r], np.ascontiguousarray(hist[:r, :, j])[:, None, :],
                          hist_tau[:r, j:j + 1], int(done[j]))
        rig = Trajectory(rigid.t[:r], rigid.X[:r, j:j + 1], rigid.torque[:r, j:j + 1],
                         int(done[j]))
        with np.errstate(all="ignore"):
            logs.append(labelled(monitor_run(chain_log(s, traj, rig), s)[0], s)[0])
    return logs


# ----------------------------------------------------------- closed loops, prescribed ---

def _slice_records(obj: Any, j: int, r: int | None = None,
                   n_done: int | None = None) -> Any:
    """Case j (kept as a batch of one) of a record dataclass whose arrays are (R, B, ...);
    with r, its first r records and times and ``n_done`` its steps (a case of a closed-loop
    batch that ended before the others)."""
    import dataclasses

    if isinstance(obj, np.ndarray):
        return obj[:r, j:j + 1] if obj.ndim >= 2 else obj
    if dataclasses.is_dataclass(obj):
        new = {f.name: _slice_records(getattr(obj, f.name), j, r, n_done)
               for f in dataclasses.fields(obj) if f.name not in ("t", "n_done")}
        if r is not None and hasattr(obj, "t"):
            new["t"] = obj.t[:r]
        if n_done is not None and hasattr(obj, "n_done"):
            new["n_done"] = n_done
        return replace(obj, **new)
    return obj


def _log_metrics(log: Log, kind: str, lengths: np.ndarray) -> dict[str, float]:
    """The sweep columns of one run reduced from its log (closed loops, prescribed motion, the
    exact engine), from the same summary ``flexsim run`` prints (``flexsim.system``).

    One-coordinate runs fill the single-link columns; runs with several coordinates (chains)
    leave those NaN, as chain batches do, and fill the per-coordinate and per-link columns.
    """
    from flexsim.results.summary import residual_vibration_energy
    from flexsim.system import kind_by_name

    t = log["time"]
    s = kind_by_name(kind).summary(log)
    T = log.attrs.get("maneuver_time")
    i = int(np.argmin(np.abs(t - T))) if T is not None and t[-1] >= T else None
    out = {k: float("nan") for k in METRICS if k not in FLAGS}
    tip = np.abs(log["tip_deflection"])
    tip_out = np.abs(log.data.get("tip_deflection_out", np.zeros_like(tip)))
    out["tip_deflection_ratio"] = float(np.max(np.maximum(tip, tip_out).max(axis=0) / lengths))
    out["max_abs_tip_deflection_m"] = float(np.max(tip))
    out["max_abs_torque_Nm"] = s["max_abs_torque_Nm"]
    out["work_end_J"] = float(log["energy/work"][-1])
    out["residual_vibration_energy_J"] = residual_vibration_energy(log)
    if i is not None:
        out["maneuver_time_s"] = float(t[i])
        out["work_at_T_J"] = float(log["energy/work"][i])
    if "tracking_error" in log.data:
        from flexsim.results.metrics import LOOP_METRICS

        out["max_abs_tracking_error_rad"] = s["max_abs_tracking_error_rad"]
        out["rms_tracking_error_rad"] = s["rms_tracking_error_rad"]
        out.update({k: float(s.get(k, float("nan"))) for k in LOOP_METRICS})
    out.update({k: float(v) for k, v in s.items() if k in ESTIMATE_METRICS})  # the judge's own
    th = log["theta"]
    ref = log.data.get("reference/theta")
    target = (ref[-1] if ref is not None
              else np.asarray(log.attrs.get("theta_final", np.nan), float).reshape(-1))
    if th.shape[1] == 1:
        out["theta_final_rad"] = float(target[0]) if target.size else float("nan")
        if i is not None:
            out["theta_at_T_rad"] = float(th[i, 0])
            if ref is not None:
                out["theta_error_at_T_rad"] = float(th[i, 0] - ref[i, 0])
        out["theta_end_rad"] = float(th[-1, 0])
        out["theta_error_end_rad"] = float(th[-1, 0]) - out["theta_final_rad"]
        return out
    names = str(log.attrs.get("coordinates", "")).split(",")
    target = np.broadcast_to(target, (th.shape[1],)) if target.size in (1, th.shape[1]) \
        else np.full(th.shape[1], np.nan)
    for c, name in enumerate(names[:th.shape[1]]):
        out[f"{name}_final_rad"] = float(target[c])
        if i is not None:
            out[f"{name}_at_T_rad"] = float(th[i, c])
            out[f"{name}_error_at_T_rad"] = float(th[i, c] - target[c])
        out[f"{name}_end_rad"] = float(th[-1, c])
        out[f"{name}_error_end_rad"] = float(th[-1, c] - target[c])
        if c < log["torque"].shape[1]:
            out[f"max_abs_torque_{name}_Nm"] = float(np.max(np.abs(log["torque"][:, c])))
    for j in range(tip.shape[1]):
        out[f"max_abs_tip_deflection_link{j + 1}_m"] = float(np.max(tip[:, j]))
        if np.any(tip_out[:, j]):
            out[f"max_abs_tip_deflection_out_link{j + 1}_m"] = float(np.max(tip_out[:, j]))
    return out


def _run_group(batch: GroupBatch) -> list[tuple[Log, int, bool]]:
    """(log, steps done, finished) per case of a batch run with its own driver: closed loops
    of one controller batched along the case axis (the closed-loop driver,
    ``flexsim.drivers.closed_loop_chain.run_chain_closed_loop``, or its compiled twin where
    ``flexsim.drivers.loop_compiled.compiled`` routes there: the same records), every other
    kind case by case;
    every case's log goes through ``flexsim.system.run_system`` (what ``flexsim run`` does:
    monitors,
    divergence policy)."""
    from flexsim.system import Built, kind_by_name, run_system

    kind = kind_by_name(batch.kind)
    out: list[tuple[Log, int, bool]] = []
    if batch.kind == "chain" and batch.size > 1:
        return _run_nl_batch(batch)
    if batch.kind != "closed-loop":
        for system in batch.systems:
            res = run_system(Built(kind, system))
            dt = float(res.log.attrs["dt"])
            n = int(round(res.log["time"][-1] / dt))
            out.append((res.log, n, res.diverged is None))
        return out
    from flexsim.drivers.closed_loop_chain import finish_log
    from flexsim.drivers.loop_compiled import run_loop_batch

    cl0 = _stacked_gains(batch.systems)
    x0 = np.concatenate([cl.plant_system.x0 for cl in batch.systems])
    res = run_loop_batch(cl0, x0, cl0.n_steps, cl0.record_every)   # compiled where it applies
    ended = res.ended >= 0               # each such case ended where it would alone (the driver)
    done = np.where(ended, res.ended, res.traj.n_done)
    if res.traj.n_done < cl0.n_steps and batch.size > 1 and not ended.all():
        # stopped for another reason (the estimate ran away): rerun in parts
        return _rerun_parts(batch, ended)
    re = cl0.record_every
    for j, cl in enumerate(batch.systems):
        r = (int(done[j]) - 1) // re + 1 if ended[j] else res.traj.t.size
        one = _slice_records(res, j, r, int(done[j]))
        ran = run_system(Built(replace(kind, simulate=lambda c, one=one: finish_log(c, one)), cl))
        ok = ran.diverged is None
        n = int(done[j]) if ok or ended[j] else int(round(ran.log["time"][-1] / cl.dt))
        out.append((ran.log, n, ok))
    return out


def _rerun_parts(batch: GroupBatch, bad: np.ndarray) -> list[tuple[Log, int, bool]]:
    """A batch that a divergence stopped (the closed-loop driver, the nonlinear chain's
    compiled integration): the cases whose state is not finite at the stop run alone, the
    others again as one batch (where none or all are known bad: every case alone); the
    results in the batch's order."""
    B = batch.size
    parts = ([np.flatnonzero(~bad)] + [np.array([j]) for j in np.flatnonzero(bad)]
             if bad.any() and not bad.all() else [np.array([j]) for j in range(B)])
    res: dict[int, tuple[Log, int, bool]] = {}
    for idx in parts:
        got = _run_group(GroupBatch(batch.case_ids[idx], batch.kind,
                                    tuple(batch.systems[j] for j in idx), batch.keep,
                                    batch.metrics))
        res.update(zip(idx.tolist(), got))
    return [res[j] for j in range(B)]


def _stacked_gains(systems: tuple) -> Any:
    """The closed loop that drives a batch: the first case's, with every case's own gains of
    the pointwise-optimal law stacked along the batch axis where they differ (Eq. 26 takes
    gains (B, n, n); ``flexsim.sweep.plan.gains_batch`` groups such cases)."""
    import dataclasses

    from flexsim.sweep.plan import gains_batch

    cl0 = systems[0]
    if len(systems) == 1 or not gains_batch(cl0):
        return cl0
    gs = [cl.po_gains for cl in systems]
    names = [f.name for f in dataclasses.fields(gs[0]) if f.name != "h"]
    if all(np.array_equal(getattr(g, k), getattr(gs[0], k)) for g in gs for k in names):
        return cl0
    stacked = {k: np.stack([getattr(g, k) for g in gs]) for k in names}
    return replace(cl0, po_gains=replace(gs[0], **stacked))


def _run_nl_batch(batch: GroupBatch) -> list[tuple[Log, int, bool]]:
    """Nonlinear-chain cases of one arm, input kind and grid (``structure_key``; of one planar
    link, arms that differ in the lanes' per-case data: ``lanes_key``, each case's arm on
    the plant, ``NLChainPlant.cases``, or per arm where the lanes do not pay,
    ``_per_arm``): integrated together (``run_plant_batch``: one compiled call for the
    batch, each case the bits of its own run), then each case's log and summary as
    ``flexsim run`` makes them (``plant_log``, ``flexsim.system.run_system``; an estimate's
    variant without the rigid arm).  A batch in which a case stops being finite is rerun in
    parts (``_rerun_parts``: the compiled call cuts every case's records there)."""
    from flexsim.build_chain import JointInputs
    from flexsim.drivers.simulate_chain import plant_log, rigid_initial_state, run_plant_batch
    from flexsim.sweep.plan import _stack_profile
    from flexsim.system import Built, kind_by_name, run_system

    systems = batch.systems
    s0, B = systems[0], batch.size
    plant, rplant = s0.plant, s0.rigid_plant
    if any(s.nl is not s0.nl for s in systems):     # arms of their own (``lanes_key``)
        if not _lanes_for(B, s0.n_steps, s0.nl.n):    # too few for the lanes: per arm
            return _per_arm(batch)
        plant = replace(plant, cases=tuple(s.nl for s in systems))
        rplant = replace(rplant, cases=tuple(s.rigid_nl for s in systems))
    torque = JointInputs(tuple(_stack_profile([s.torque.profiles[i] for s in systems], B)
                               for i in range(len(s0.torque.profiles))))
    x0 = np.concatenate([s.x0 for s in systems])
    traj = run_plant_batch(plant, torque, x0, s0.dt, s0.n_steps, s0.record_every)
    if traj.n_done < s0.n_steps:
        return _rerun_parts(batch, ~np.isfinite(traj.X[-1]).all(axis=1))
    rigid = None       # an estimate's variant (``GroupBatch.metrics``) runs no rigid arm
    if batch.metrics and s0.rigid_arm:
        keys = [(id(s.nl), s.x0.tobytes()) for s in systems]   # (an arm and start: once)
        starts: dict[tuple, np.ndarray] = {}
        for k, s in zip(keys, systems):
            if k not in starts:
                starts[k] = rigid_initial_state(s)
        x0r = np.concatenate([starts[k] for k in keys])
        rigid = run_plant_batch(rplant, torque, x0r, s0.dt, s0.n_steps, s0.record_every)
    kind = kind_by_name(batch.kind)
    out = []
    for j, s in enumerate(systems):      # (the torques are stacked per case: (R, B, p))
        log = plant_log(s, _slice_records(traj, j),
                        None if rigid is None else _slice_records(rigid, j))
        ran = run_system(Built(replace(kind, simulate=lambda c, log=log: log), s))
        n = int(round(ran.log["time"][-1] / s0.dt))
        out.append((ran.log, n, ran.diverged is None))
    return out


def _per_arm(batch: GroupBatch) -> list[tuple[Log, int, bool]]:
    """A batch of arms of their own too small for the lanes (``_run_nl_batch``): the cases
    of each arm as one batch, the results in the batch's order."""
    groups: dict[int, list[int]] = {}
    for j, s in enumerate(batch.systems):
        groups.setdefault(id(s.nl), []).append(j)
    res: dict[int, tuple[Log, int, bool]] = {}
    for idx in groups.values():
        got = _run_nl_batch(GroupBatch(batch.case_ids[idx], batch.kind,
                                       tuple(batch.systems[j] for j in idx), batch.keep,
                                       batch.metrics))
        res.update(zip(idx, got))
    return [res[j] for j in range(batch.size)]


def _lanes_for(B: int, n_steps: int, n: int) -> bool:
    """Whether B cases of a planar link run in lanes (``chain_nl``'s choice)."""
    from flexsim.model.chain_nl import _lanes_for as take

    return take(B, n_steps, n)


def run_group_task(batch: GroupBatch) -> BatchResult:
    """Closed loops (``flexsim.drivers.closed_loop_chain.run_chain_closed_loop`` on the cases of one
    controller), prescribed motion and the exact engine (one case at a time); metrics from the
    per-case logs, so they are the single-case run's by construction."""
    t_start = time.perf_counter()
    runs = _run_group(batch)
    B = batch.size
    m = {k: np.full(B, np.nan) for k in METRICS if k not in FLAGS}
    bad = np.zeros(B, bool)
    logs = []
    steps = 0
    for j, ((log, n_done, ok), sys_) in enumerate(zip(runs, batch.systems)):
        plant = case_plant(Case(-1, sys_, batch.kind))
        steps += n_done
        lengths = np.array([L.length for L in plant.scenario.spec.links])
        if not batch.metrics:            # an estimate's variant: its log and whether it
            bad[j] = not ok              # diverged (``GroupBatch.metrics``)
        elif not ok:
            bad[j] = True
            m["diverged_at_s"][j] = n_done * plant.dt
            try:  # a diverged case keeps its inputs (targets, maneuver time), as batches do
                with np.errstate(all="ignore"):
                    known = _log_metrics(log, batch.kind, lengths)
            except Exception:  # a partial log too short or broken to reduce
                known = {}
            inputs = ("maneuver_time_s",) if "reference/theta" in log.data else None
            for k, v in known.items():  # (a closed loop's reference is cut with its log)
                if (k in inputs) if inputs else (k.endswith("_final_rad")
                                                 or k == "maneuver_time_s"):
                    m.setdefault(k, np.full(B, np.nan))[j] = v
        else:
            for k, v in _log_metrics(log, batch.kind, lengths).items():
                m.setdefault(k, np.full(B, np.nan))[j] = v
        logs.append(log)
    m["diverged"] = bad
    # the run's fitted rule: the paper's model only (its log carries the prediction)
    pred = np.array([float(lg.attrs.get("monitor_predicted_modal_deviation", 0.0))
                     for lg in logs])
    m["small_motion_violated"] = ~bad & (pred > GEOMETRIC_DEVIATION_LIMIT)
    return BatchResult(batch.case_ids, m, logs if batch.keep else None,
                       time.perf_counter() - t_start, steps)
