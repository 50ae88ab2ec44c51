"""A run's own errors from the modes and the time step (issue 23): the variants that estimate
them and the comparison of their logs with the run's.

Every modal run (``flexsim run``, ``flexsim.run``, ``flexsim converge``, the open-loop rows of
``flexsim sweep``), open or closed loop, is repeated twice by ``flexsim.system.run_system``:

=========  ==========================================  ========================================
estimate   the variant                                 error of the run, from the difference
=========  ==========================================  ========================================
``modes``  every link with one in-plane (and one       |f_N − f_{N−1}|: the error of the run
           out-of-plane) mode fewer; a closed loop:    with one mode fewer, an upper estimate
           one mode more (the modes a loop leaves      of the run's own while the modes converge
           out can destabilise it: spillover, which    (measured 1.8-3.1× the true error, below);
           fewer modes never show)                     a loop: |f_N − f_{N+1}|, a probe (below)
``dt``     the step doubled (``simulation.dt`` × 2);   |f_dt − f_2dt| / 15 (RK4: order 4;
           halved where 2·dt is beyond RK4's limit,    halved: |f_dt − f_dt/2| · 16/15)
           or no divisor of a loop's sample time, or
           the run's stability ratio is above
           ``DOUBLED_STEP_RATIO`` (pre-asymptotic)
``model``  the paper's reduced model only: the same run  |f_paper − f_defaults|: the paper's
           on flexsim's defaults (``PHYSICS_MODEL``)   simplifications (second-order field,
                                                       quadratic energy, no orientation
                                                       constraints), measured by a second
                                                       method that agrees with the exact
                                                       engine to 0.02 mm on the seed link
=========  ==========================================  ========================================

The ``model`` estimate replaces a fitted prediction (40 (max |tip|/L)², the monitors'
``predicted_deviation``): it sees what breaks the paper's model wherever it breaks — out-of-plane
bending carried across a joint, the inertia about ψ near the vertical, the (w/L)² growth — and
what does not (the stiffened spin-up).  A sweep's batches run no variants (its
``error_estimate_*`` columns come from each case rerun as ``flexsim run`` runs it); their
``small_motion_violated`` flag keeps the fitted rule and its threshold
(``flexsim.results.monitors``).

The difference is taken on the frame-independent outputs along the whole run, at the common
record times: the encoders ``q`` [rad], the inertial ``tip_position`` [m] (distance) and the
tip deflections in the run's own frame [m].  Each is scaled as ``flexsim verify`` scales it
(angles by max(peak |q − q(0)|, 0.1 rad), the tip position by the arm length, the tip
deflection by its peak, at least 1e-3 L), and the largest scaled value is the estimate's
``..._scaled``; a warning says so when it exceeds ``WARN_SCALED`` = 5 %, the default tolerance
of ``flexsim verify``: the truncation alone could then make the modal answer fail
verification.  The time step warns above ``DT_WARN_SCALED`` = 1 %, the judge's tolerance: its
error is numerical and a smaller step removes it.  The exact engine's answer, the judge, is
held to ``model.tolerance`` (1e-3 rad, 1 %) by ``flexsim.drivers.exact_run.converged_log``.

Closed loops (modal plants; a loop on the exact plant is judged by ``flexsim verify``): the
step estimate is as accurate as in open loop (within 1 % of the error against dt/8 on the
Fig. 9 and Fig. 11 loops).  The modal answer of a loop need not converge with the modes — the
paper's high-gain laws destabilise on the modes they leave out — so the ``modes`` estimate
there is a probe, not a bound: the Fig. 10, full-actuation and two-link loops diverge with one
mode more (a warning says so), the Fig. 9 loop is 6.4 % off with four modes and 16 % with
eight, the gentle one-sensor loop 3.7 % with four and diverges from five.

Measured on the seed link on the defaults (clamped-loaded functions, θ_f = 2 rad, T = 1 s,
3 s), true errors against the exact engine converged to 2e-5 rad: 3 modes: estimate 0.178 rad,
0.150 m (true 0.057 rad, 0.071 m); 5 modes: 0.035 rad, 0.017 m (true 0.012 rad, 0.0058 m);
8 modes: true 1.35 mrad, 0.55 mm (tests/test_estimates.py).
"""

from __future__ import annotations

import numpy as np

from flexsim.results.log import Log

#: scaled estimate above which a run warns (= flexsim.analysis.verify.DEFAULT_TOLERANCE)
WARN_SCALED = 0.05
#: scaled time-step estimate above which a run warns: the judge's relative tolerance (the
#: default ``model.tolerance``, 1 %).  The step's error is numerical, removed by a smaller
#: ``simulation.dt`` at the cost of run time alone, so it must stay negligible next to the
#: modelling errors ``flexsim verify`` judges at 5 %, as the judge's own error does
DT_WARN_SCALED = 0.01
#: the run's RK4 stability ratio (dt·ω_max / 2√2) above which the step error is estimated
#: against half the step, not twice it: at 2·dt the stiffest mode sits at ω_max·2·dt > 0.71,
#: where RK4 damps it numerically (|R| < 0.99996 per step) and the doubled run's error is no
#: longer 16× the run's (measured 4.0× and 8.5× on the three-link arm of
#: tests/test_estimates.py at ratios 0.30 and 0.15), so |f_dt − f_2dt| / 15 underestimates
#: (5× and 2× there); |f_dt − f_dt/2| · 16/15 holds wherever dt/2 is the better run
DOUBLED_STEP_RATIO = 0.125
#: RK4's global order: the error of the run at dt from the difference with 2·dt
RK4_ORDER = 4


#: the records a variant keeps at most (every s-th of the run's: the comparison is on those;
#: a variant's outputs, energies included, cost about as much as its integration)
VARIANT_RECORDS = 400


def _records(spec) -> tuple[int, int]:
    """(steps, records) of a run."""
    from flexsim.scenario import steps_for

    n = steps_for(spec.simulation.duration, spec.simulation.dt)
    return n, n // spec.simulation.log_every


def _stride(R: int, ok=lambda s: True) -> int:
    """The smallest divisor s of R with R / s ≤ ``VARIANT_RECORDS`` (and ``ok(s)``), else 1."""
    for s in range(max(1, -(-R // VARIANT_RECORDS)), R + 1):
        if R % s == 0 and ok(s):
            return s
    return 1


def mode_variant(spec, more: bool = False) -> tuple[list[str] | None, int]:
    """The overrides of the ``modes`` variant (one mode fewer per link and direction, where
    a link has any; None for a rigid arm) and the stride of the run's records it keeps.
    ``more`` (closed loops): one mode more instead, where a link has any — in feedback the
    modes a run leaves out are what matters (spillover: they may destabilise the loop, which
    a run with fewer modes can never show)."""
    out = []
    step = 1 if more else -1
    for j, L in enumerate(spec.links):
        if L.modes > 0:
            out.append(f"links.{j}.modes={L.modes + step}")
        if getattr(L, "modes_out", 0) > 0:
            out.append(f"links.{j}.modes_out={L.modes_out + step}")
    _, R = _records(spec)
    s = _stride(R)
    le = spec.simulation.log_every
    return (out + [f"simulation.log_every={le * s}"] if out else None), s


#: the ``model`` variant of a run on the paper's reduced model: flexsim's defaults with the
#: same functions and modes (the stiffening is part of the full energy)
PHYSICS_MODEL = ("model.kinematics=exact", "model.kinetic_energy=full",
                 "model.orientation_constraints=true", "model.stiffening=true",
                 "model.softening=null")


def dt_variant(spec) -> tuple[list[str], int]:
    """The overrides of the ``dt`` variant and the stride of the run's records that fall on
    the variant's: with an even number of steps, every s-th record (``VARIANT_RECORDS``), the
    variant logging every le·s/2 of its steps; else every other record (``log_every`` odd) or
    every record."""
    le = spec.simulation.log_every
    ov = [f"simulation.dt={2.0 * spec.simulation.dt!r}"]
    n, R = _records(spec)
    if n % 2 == 0:
        s = _stride(R, lambda s: (le * s) % 2 == 0)
        if (le * s) % 2 == 0:
            return [*ov, f"simulation.log_every={le * s // 2}"], s
    if le % 2 == 0:
        return [*ov, f"simulation.log_every={le // 2}"], 1
    return ov, 2


def step_variant(spec, log: Log) -> tuple[list[str], float, int, bool]:
    """The time-step variant of a run: (overrides, divisor of the difference, stride, whether
    at half the step).  Twice the step (``dt_variant``, divisor 15) unless the run's stability
    ratio is above ``DOUBLED_STEP_RATIO``: then half the step (``half_dt_variant``)."""
    if float(log.attrs.get("monitor_rk4_stability_ratio", 0.0)) > DOUBLED_STEP_RATIO:
        return (*half_dt_variant(spec), True)
    return (*doubled_dt_variant(spec), False)


def doubled_dt_variant(spec) -> tuple[list[str], float, int]:
    """``dt_variant``'s overrides with the divisor of the difference (15: RK4's error at dt
    is 1/15 of its difference with 2·dt) and the stride."""
    ov, stride = dt_variant(spec)
    return ov, 2.0**RK4_ORDER - 1.0, stride


def half_dt_variant(spec) -> tuple[list[str], float, int]:
    """Where twice the step is beyond RK4's stability limit: the overrides of the run at half
    the step (every s-th record, ``VARIANT_RECORDS``), the divisor of the difference (15/16:
    the error of the run at dt is 16/15 of its difference with dt/2) and the stride s."""
    _, R = _records(spec)
    s = _stride(R)
    ov = [f"simulation.dt={0.5 * spec.simulation.dt!r}",
          f"simulation.log_every={2 * spec.simulation.log_every * s}"]
    return ov, (2.0**RK4_ORDER - 1.0) / 2.0**RK4_ORDER, s


def scales(log: Log, lengths: np.ndarray) -> dict[str, float]:
    """The scale of each compared output (``flexsim verify``'s)."""
    q = np.asarray(log["q"], float)
    ang = max(float(np.nanmax(np.abs(q - q[:1]))) if q.size else 0.0, 0.1)
    peak = float(np.nanmax(np.abs(log["tip_deflection"]))) if np.size(log["tip_deflection"]) \
        else 0.0
    return {"q": ang, "tip_position": float(np.sum(lengths)),
            "tip_deflection": max(peak, 1e-3 * float(np.min(lengths)))}


def difference(run: Log, variant: Log, stride: int = 1) -> dict[str, float]:
    """max over the common records of |run − variant| per output [rad or m] (the run's records
    ``::stride`` against the variant's); NaN where they do not line up."""
    a_t = np.asarray(run["time"])[::stride]
    b_t = np.asarray(variant["time"])
    R = min(a_t.size, b_t.size)
    nan = float("nan")
    if R == 0 or not np.allclose(a_t[:R], b_t[:R], rtol=0, atol=1e-9 * max(1.0, a_t[R - 1])):
        return dict.fromkeys(("q", "tip_position", "tip_deflection"), nan)
    out = {}
    for k in ("q", "tip_position", "tip_deflection"):
        d = np.abs(np.asarray(run[k], float)[::stride][:R] - np.asarray(variant[k], float)[:R])
        if k == "tip_position":
            d = np.sqrt(np.sum(d**2, axis=-1))
        out[k] = float(np.max(d)) if d.size else 0.0
    if "tip_deflection_out" in run.data and "tip_deflection_out" in variant.data:
        d = np.abs(np.asarray(run["tip_deflection_out"], float)[::stride][:R]
                   - np.asarray(variant["tip_deflection_out"], float)[:R])
        if d.size:
            out["tip_deflection"] = max(out["tip_deflection"], float(np.max(d)))
    return out


def estimate_names(name: str) -> tuple[str, str, str]:
    """The summary keys of one estimate: ``error_estimate_<name>_angle_rad``, ``_tip_m``,
    ``_scaled``."""
    return tuple(f"error_estimate_{name}_{s}" for s in ("angle_rad", "tip_m", "scaled"))


def estimate(name: str, run: Log, variant: Log | None, lengths: np.ndarray,
             divisor: float = 1.0, stride: int = 1) -> dict[str, float]:
    """The summary entries of one estimate: ``error_estimate_<name>_angle_rad``,
    ``..._tip_m`` (the larger of the tip position and tip deflection) and ``..._scaled``; NaN
    where the variant diverged (``variant`` None)."""
    nan = float("nan")
    keys = estimate_names(name)
    if variant is None:
        return dict.fromkeys(keys, nan)
    d = {k: v / divisor for k, v in difference(run, variant, stride).items()}
    sc = scales(run, lengths)
    scaled = max(d[k] / sc[k] for k in d)
    return dict(zip(keys, (d["q"], max(d["tip_position"], d["tip_deflection"]), scaled)))


#: each estimate's warning: what it measures, and what to do about it (a closed loop's modes:
#: ``LOOP_MODES_ADVICE``); shared by ``warning`` and the sweep's ``estimate_warnings``
LABELS = {"modes": "modes: the estimated truncation error",
          "dt": "time step: the estimated RK4 error",
          "model": "paper's model: its deviation from physics"}
ADVICE = {"modes": "add modes (see flexsim converge)", "dt": "reduce simulation.dt",
          "model": "run the defaults, or verify against the exact engine (flexsim verify)"}
LOOP_MODES_ADVICE = ("the loop is sensitive to the modes it leaves out (spillover): verify it "
                     "on the exact plant (flexsim verify)")


def warn_limit(name: str) -> float:
    """The scaled estimate above which ``name``'s estimate warns."""
    return DT_WARN_SCALED if name == "dt" else WARN_SCALED


def warning(name: str, values: dict[str, float], diverged: str | None = None,
            halved: bool = False, more: bool = False, refused: bool = False) -> str | None:
    """The run's warning for an estimate above its threshold (``WARN_SCALED``; the time step:
    ``DT_WARN_SCALED``) or for a variant that diverged (``refused``: that could not be built,
    ``diverged`` then says why); ``halved``: the time-step variant ran at half the step;
    ``more``: the modes variant had one mode more (closed loops)."""
    what = ({"modes": f"the same run with one mode {'more' if more else 'fewer'} per link",
             "dt": f"the same run at {'half' if halved else 'twice'} the step",
             "model": "the same run on flexsim's defaults: exact kinematics, the full kinetic "
                      "energy, orientation constraints"}[name],
            LOOP_MODES_ADVICE if more and name == "modes" else ADVICE[name])
    if diverged is not None and refused:
        label = {"modes": "modes", "dt": "time step", "model": "paper's model"}[name]
        return f"{label}: {what[0]} cannot run ({diverged}): no estimate of its error"
    if diverged is not None:
        if name == "dt":
            return (f"time step: {what[0]} diverges ({diverged}): dt is within a factor 2 of "
                    f"RK4's stability limit, no estimate of the step's error; {what[1]}")
        if name == "model":
            return (f"paper's model: {what[0]} does not run to its end ({diverged}): no "
                    "estimate of the model's error")
        if more:
            return (f"modes: {what[0]} does not run to its end ({diverged}): the first mode "
                    f"the loop leaves out destabilises it; {what[1]}")
        return (f"modes: {what[0]} does not run to its end ({diverged}): no estimate of the "
                "truncation error")
    s = values.get(f"error_estimate_{name}_scaled", float("nan"))
    limit = warn_limit(name)
    if not s > limit:
        return None
    return (f"{LABELS[name]} ({what[0]}) reaches {100 * s:.3g} % of the scale flexsim verify uses "
            f"({values[f'error_estimate_{name}_angle_rad']:.3g} rad on the encoders, "
            f"{values[f'error_estimate_{name}_tip_m']:.3g} m at the tip), above "
            f"{100 * limit:g} %: {what[1]}")
