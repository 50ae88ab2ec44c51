"""Validity monitors of a finished (or partial) run log (issue #6, item 3).

Checks
------
small motions, inertia   r(t) = (I_1 + (m − h)_ab u_a u_b) / I_1, the θ̈ coefficient of Eq. 54
    relative to the rigid link's.  The paper (end of Sec. V) proposes this quantity: as it falls
    towards zero the elastic motion is large and the small-motions model loses validity.  The
    check always uses the physical m − h (whatever the model flags), so the linear model's runs
    are judged on the same scale.  Warning when min r < INERTIA_RATIO_LIMIT = 0.25.
small motions, tip       max |φ_a(L) u_a| / L: the paper model's predicted deviation below.
RK4 stability ratio      dt·ω_max / 2√2 (``monitor_rk4_stability_ratio``; 1 is the limit), ω_max
    the highest elastic frequency linearised about the run's peak |θ̇| (stiffening included,
    ``flexsim.analysis.modes``; also at rest, the larger taken).  RK4 is unstable beyond
    dt·ω = 2√2 on the imaginary axis, where lightly damped modes sit (2.785 is the limit on the
    negative real axis, for pure decay); warning above RK4_MARGIN_LIMIT = √2 (a ratio of 0.5),
    where the highest mode's RK4 amplitude and phase errors are no longer small.  This is a
    stability figure, bigger is worse; the error of the step itself is estimated by running
    the scenario at twice the step (``flexsim.results.estimates``).
divergence               the log is incomplete (the state stopped being finite) or runs away:
    |tip deflection| > RUNAWAY_LIMIT·L = 1·L, a deflection longer than the link itself.

Against the exact engine (``flexsim verify``): the paper's model truncates the kinetic energy at
second order, so its error grows like the square of the deflection.  Measured on the seed link
(3 modes, against the exact engine at 16 segments), the scaled tip-deflection deviation minus
its small-amplitude floor (the 3-mode truncation, ~2 %) is 40·(max |tip|/L)² within a factor
1.5 over max |tip|/L = 0.01-0.07 (T = 1 s and 2 s, θ_f = 0.25-2 rad) and saturates beyond
(phase error, ~150 %): ``predicted_deviation`` = 40 (max |tip|/L)², warning above 5 %
(max |tip|/L > 0.035).  The seed maneuver (θ_f = 2 rad, T = 1 s, 0.28) predicts 300 % (measured
155 %); θ_f = 1 rad, T = 2 s (0.023) predicts 2 % (measured 3.3 % with the floor).

Why these thresholds.  The shipped seed maneuvers (the paper's Section V link) reach
max |tip|/L = 0.28 (the Figs. 5-8 maneuver; the paper reports 0.7 m = 0.19 L and calls it
"consistent with a small motions assumption") and up to 0.37 (bang-bang, versine, resonant), with
r down to 0.42 — the regime the paper itself simulates and interprets.  The inertia threshold
flags a run that goes clearly beyond it: three quarters of the rigid inertia lost.  The fit is a
heuristic, not an error bound, and misses what it was not fitted on (the stiffened spin-up: a
13 % false alarm where verify measures 0.5 %; the Fig. 2 arm: 0.02 % where the paper's model is
off by 370 %): a run with its estimates (``flexsim.system.own_errors``) measures the paper
model's deviation instead (``flexsim.results.estimates``, the ``model`` variant) and drops the
fitted warning.  ``flexsim.sweep``, which runs no variants, flags ``small_motion_violated``
with the fitted rule and the same threshold, ``SMALL_MOTION_LIMIT`` = sqrt(0.05 / 40) = 0.0354
of the link length, for paper-model cases only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsim.model.integrals import ModalIntegrals
from flexsim.model.tableau import RK4_IMAG_LIMIT
from flexsim.results.log import Log
from flexsim.results.metrics import (  # the fit and its threshold, shared with the sweep
    GEOMETRIC_DEVIATION_COEFF,
    GEOMETRIC_DEVIATION_LIMIT,
)

INERTIA_RATIO_LIMIT = 0.25   # min (I_1 + (m − h)uu) / I_1
RK4_MARGIN_LIMIT = 0.5 * RK4_IMAG_LIMIT  # dt·ω_max (= √2)
RUNAWAY_LIMIT = 1.0          # |tip deflection| / L that counts as divergence


@dataclass(frozen=True)
class MonitorReport:
    """Values of the checks and the warnings they raise (one line each)."""

    min_inertia_ratio: float
    t_min_inertia_ratio: float
    max_tip_ratio: float
    t_max_tip_ratio: float
    peak_speed: float      # max |θ̇| [rad/s]
    omega_max: float       # [rad/s]
    rk4_margin: float      # dt·ω_max [-]
    diverged: bool
    diverged_at: float     # [s], NaN when not diverged
    diverged_check: str
    warnings: tuple[str, ...]
    paper: bool = True     # the paper's model (the predicted-deviation fit concerns it only)

    @property
    def predicted_deviation(self) -> float:
        """Predicted max |w_modal − w_exact| / max |w_exact| of the tip deflection (module
        docstring, "Against the exact engine")."""
        return predicted_deviation(self.max_tip_ratio)

    def values(self) -> dict[str, float]:
        """The numbers, keyed as in the run summary (units in the names); the predicted
        deviation from the exact engine and the inertia ratio only for the paper's model,
        whose fit and validity check they are (the nonlinear chain's M, of the full kinetic
        energy, is positive definite by construction: it is not evaluated at every record,
        which cost as much as the integration)."""
        pred = ({"monitor_predicted_modal_deviation": self.predicted_deviation}
                if self.paper else {})
        ratio = {"monitor_min_inertia_ratio": self.min_inertia_ratio} if self.paper else {}
        return {**ratio, **pred,
                "monitor_max_tip_ratio": self.max_tip_ratio,
                "monitor_peak_speed_rad_s": self.peak_speed,
                "monitor_omega_max_rad_s": self.omega_max,
                "monitor_rk4_stability_ratio": self.rk4_margin / RK4_IMAG_LIMIT,
                "monitor_diverged": float(self.diverged)}


def inertia_ratio(integrals: ModalIntegrals, u: np.ndarray) -> np.ndarray:
    """(I_1 + (m − h)_ab u_a u_b) / I_1 (Eq. 54) for modal histories u (..., N)."""
    D = integrals.m - integrals.h
    return 1.0 + np.einsum("...i,ij,...j->...", u, D, u) / integrals.I_origin


def omega_max(integrals: ModalIntegrals, speed: float, S: np.ndarray, joint: str) -> float:
    """Highest elastic frequency [rad/s] at rest and at ``speed`` (the larger; 0 without modes)."""
    from flexsim.model.integrals import in_plane_frequencies

    if integrals.m.shape[0] == 0:
        return 0.0
    w = in_plane_frequencies(integrals, [0.0, speed], S, joint)
    return float(np.nanmax(w))


def _divergence(t: np.ndarray, finite: np.ndarray, tip: np.ndarray, complete: bool,
                ) -> tuple[bool, float, str]:
    """(diverged, time [s], which check): runaway tip, non-finite state, or a run stopped early;
    the earliest wins.  ``tip`` : |tip deflection| / L per record."""
    diverged, at, which = False, float("nan"), ""
    run = np.nonzero(finite & (tip > RUNAWAY_LIMIT))[0]
    if run.size:
        diverged, at, which = True, float(t[run[0]]), (
            f"runaway: |tip deflection| > {RUNAWAY_LIMIT:g} L")
    if not finite.all():
        i = int(np.argmin(finite))
        if not diverged or t[i] < at:
            diverged, at, which = True, float(t[i]), "non-finite state"
    if not complete and not diverged:
        diverged, at, which = True, float(t[-1]), "run stopped early"
    return diverged, at, which


def predicted_deviation(tip_ratio: float) -> float:
    """GEOMETRIC_DEVIATION_COEFF · tip_ratio², the geometric error of the paper's model."""
    return GEOMETRIC_DEVIATION_COEFF * tip_ratio**2 if np.isfinite(tip_ratio) else float("nan")


def _common_warnings(tip_ratio: float, t_tip: float, margin: float, omega_text: str,
                     paper: bool = True) -> list[str]:
    """The tip and RK4-margin warnings shared by the single-link and chain checks; the two
    small-motion warnings concern the paper's model only (``paper``): the nonlinear chain
    (exact kinematics, full energy) holds at large deflections."""
    out = []
    dev = predicted_deviation(tip_ratio) if paper else 0.0
    if dev > GEOMETRIC_DEVIATION_LIMIT:
        out.append(f"small motion: |tip deflection|/L reaches {tip_ratio:.3g} at t = "
                   f"{t_tip:.4g} s; beyond small motions the paper's model is expected to "
                   f"deviate from the exact engine by ~{100 * min(dev, 9.99):.0f} % in tip "
                   "deflection (run flexsim verify, or model.engine: exact)")
    if margin > RK4_MARGIN_LIMIT:
        out.append(f"RK4 stability: dt·ω_max = {margin:.3g}, {margin / RK4_IMAG_LIMIT:.3g} of "
                   f"RK4's limit 2√2 (ω_max = {omega_text}; warned above "
                   f"{RK4_MARGIN_LIMIT / RK4_IMAG_LIMIT:g})")
    return out


def _rows_all(a: np.ndarray) -> np.ndarray:
    """``a.all(axis=1)`` of a boolean (R, k) array with few columns, column by column:
    numpy's reduction over a short last axis costs ~10 µs a call on a 1,000-record log, a
    per-case cost of a sweep (these monitors run on every case)."""
    if a.shape[1] == 0:
        return a.all(axis=1)
    out = a[:, 0].copy()
    for k in range(1, a.shape[1]):
        out &= a[:, k]
    return out


def _rows_max(a: np.ndarray) -> np.ndarray:
    """``np.max(a, axis=1)`` of an (R, k) array with few columns, column by column (the same
    values, NaN included: ``np.maximum`` propagates it as the reduction does)."""
    if a.shape[1] == 0:
        return np.max(a, axis=1)
    out = a[:, 0].copy()
    for k in range(1, a.shape[1]):
        np.maximum(out, a[:, k], out=out)
    return out


def check(log: Log, integrals: ModalIntegrals, length: float, dt: float, S: np.ndarray,
          joint: str = "free") -> MonitorReport:
    """Run every check on ``log`` (datasets ``time``, ``modal``, ``tip_deflection``,
    ``theta_dot``; attribute ``complete``).  ``S`` : the run's S matrix (for ω_max)."""
    t = np.asarray(log["time"])
    u = np.asarray(log["modal"])
    w = np.asarray(log["tip_deflection"])[:, 0]
    th_d = np.asarray(log["theta_dot"])[:, 0]
    warnings: list[str] = []
    finite = _rows_all(np.isfinite(u)) & np.isfinite(w) & np.isfinite(th_d)
    r = inertia_ratio(integrals, u) if u.shape[1] else np.ones_like(t)
    tip = np.abs(w) / length
    rf = np.where(finite, r, np.inf)
    tf = np.where(finite, tip, -np.inf)
    i_r, i_t = int(np.argmin(rf)), int(np.argmax(tf))
    peak = float(np.max(np.abs(np.where(finite, th_d, 0.0))))
    wmax = omega_max(integrals, peak, S, joint)
    margin = dt * wmax
    # divergence: incomplete log, non-finite records, or runaway
    diverged, at, which = _divergence(t, finite, tip, log.attrs.get("complete", True))
    if rf[i_r] < INERTIA_RATIO_LIMIT:
        warnings.append(f"small motions: (I_1 + (m − h)uu)/I_1 (Eq. 54) falls to {rf[i_r]:.3g} "
                        f"< {INERTIA_RATIO_LIMIT:g} at t = {t[i_r]:.4g} s")
    warnings += _common_warnings(tf[i_t], t[i_t], margin, f"{wmax:.4g} rad/s at the peak "
                                 f"speed {peak:.4g} rad/s, stiffening included")
    if diverged:
        warnings.append(f"diverged: {which} at t = {at:.4g} s")
    return MonitorReport(float(rf[i_r]), float(t[i_r]), float(tf[i_t]), float(t[i_t]), peak,
                         wmax, margin, diverged, at, which, tuple(warnings))


def check_system(log: Log, system, joint: str = "free") -> MonitorReport:
    """``check`` with the data of a built ``flexsim.build.System`` (or anything with
    ``.system``: closed-loop and prescribed runs)."""
    from flexsim.model.integrals import stiffening_matrix

    base = getattr(system, "system", system)
    model = base.model
    S = stiffening_matrix(base.integrals, model.stiffening, model.softening)
    return check(log, base.integrals, float(model.length[0]), base.dt, S, joint)


def check_chain(log: Log, system) -> MonitorReport:
    """The monitors for a chain (``flexsim.build_chain.ChainSystem``).

    The inertia check (the paper's model only: the nonlinear chain's M is exact) generalises
    Eq. 54's: r(t) = λ_min(M(y)) / λ_min(M(y with q = 0)), the
    smallest eigenvalue of the (truncated) mass matrix relative to the undeformed arm in the
    same configuration — for chains the quadratic terms can make M indefinite at modest
    deflections (the planar two-link arm at 0.3 L of link-1 tip deflection, while the
    rigid block alone still looks healthy); the tip check takes the worst link,
    max_j |tip_j| / L_j; ω_max is the chain's highest frequency linearised at rest in the
    initial configuration (rotation stiffening not included).
    """
    model = system.model      # (the paper chain's layout: also the nonlinear chain's)
    plant = system.plant
    paper = plant.truncated_mass   # the paper's truncated M: its validity check applies
    t = np.asarray(log["time"])
    n = model.n
    rig = np.array(([model.psi_index] if model.base_rotation else []) + list(model.theta_index))
    qi = np.concatenate([L.q_index for L in model.links])
    y = np.zeros((t.size, n))
    y[:, rig] = np.asarray(log["theta"])
    y[:, qi] = np.asarray(log["modal"])
    finite = _rows_all(np.abs(y) < 1e100)       # (not NaN, not infinite, not huge)
    yf = np.where(finite[:, None], y, 0.0)
    if paper:
        y0 = yf.copy()
        y0[:, qi] = 0.0
        lam = np.linalg.eigvalsh(plant.mass_matrix(yf))[:, 0]
        lam0 = np.linalg.eigvalsh(plant.mass_matrix(y0))[:, 0]
        r = np.where(finite, lam / lam0, np.inf)
    else:            # the full kinetic energy's M is positive definite by construction
        r = np.full(t.size, np.nan)
    L = np.array([float(Lk.L[0]) for Lk in model.links])
    tip = np.where(finite, _rows_max(np.abs(np.asarray(log["tip_deflection"])) / L),
                   -np.inf)
    i_r, i_t = (int(np.argmin(r)) if paper else 0), int(np.argmax(tip))
    peak = float(np.max(np.abs(np.where(finite[:, None], np.asarray(log["theta_dot"]), 0.0))))
    wmax = plant.omega_max(system.x0) if model.n_modes else 0.0
    margin = system.dt * wmax
    diverged, at, which = _divergence(t, finite, tip, log.attrs.get("complete", True))
    warnings: list[str] = []
    if paper and r[i_r] < INERTIA_RATIO_LIMIT:   # the truncated M (the paper's model)
        warnings.append(f"small motions: λ_min(M)/λ_min(M at q = 0) falls to {r[i_r]:.3g} "
                        f"< {INERTIA_RATIO_LIMIT:g} at t = {t[i_r]:.4g} s")
    warnings += _common_warnings(tip[i_t], t[i_t], margin, f"{wmax:.4g} rad/s at rest",
                                 paper=paper)
    if diverged:
        warnings.append(f"diverged: {which} at t = {at:.4g} s")
    return MonitorReport(float(r[i_r]), float(t[i_r]) if paper else float("nan"),
                         float(tip[i_t]), float(t[i_t]), peak,
                         wmax, margin, diverged, at, which, tuple(warnings), paper)


def with_report(log: Log, rep: MonitorReport) -> Log:
    """A copy of ``log`` with the monitor values and warnings in its attributes."""
    attrs = dict(log.attrs)
    attrs.update(rep.values())
    attrs["monitor_warnings"] = "\n".join(rep.warnings)
    if rep.diverged:
        attrs["complete"] = False
        attrs["diverged_at"] = rep.diverged_at
        attrs["diverged_check"] = rep.diverged_check
    old = str(attrs.get("warnings", "") or "")
    attrs["warnings"] = "\n".join([x for x in (old, *rep.warnings) if x])
    return Log(log.data, log.units, attrs)


def attach_monitors(log: Log, system, joint: str = "free") -> Log:
    """``with_report(log, check_system(log, system, joint))``."""
    return with_report(log, check_system(log, system, joint))


def truncate(log: Log, t_end: float) -> Log:
    """The records of ``log`` up to and including time ``t_end``; marked incomplete."""
    t = np.asarray(log["time"])
    n = int(np.searchsorted(t, t_end, side="right"))
    data = {k: np.asarray(v)[:n] if np.ndim(v) and len(v) == t.size else v
            for k, v in log.data.items()}
    attrs = dict(log.attrs)
    attrs["complete"] = False
    return Log(data, log.units, attrs)


def monitor_run(log: Log, system) -> tuple[Log, MonitorReport | None]:
    """The monitors of one ``flexsim run``: the log with the report in its attributes.

    The report is the built run's (``monitors``: ``check_system``'s for a single link,
    ``flexsim.build.System``; ``check_chain``'s for a chain, ``flexsim.build_chain.
    ChainSystem``; None on the exact engine), that of the system it wraps (``.system``) for
    a closed loop or a prescribed run.
    Prescribed runs carry their report already (checked with the joint locked); torque-driven
    and closed-loop runs are checked with the joint free.  A run that diverged by the runaway
    check is cut at that time and marked incomplete.
    """
    base = getattr(system, "system", system)   # closed loops, prescribed runs: their plant's
    if "modal" not in log.data:
        return log, None
    rep = base.monitors(log, "locked" if "prescribed" in log.attrs else "free")
    if rep is None:   # an engine without monitors (the exact engine)
        return log, None
    if "monitor_warnings" in log.attrs:  # the driver attached it already
        return log, rep
    if rep.diverged and rep.diverged_check.startswith("runaway") and log.attrs.get("complete",
                                                                                    True):
        log = truncate(log, rep.diverged_at)
    return with_report(log, rep), rep
