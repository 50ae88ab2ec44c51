"""The sweep's ``--estimates`` columns with the variants batched (issue 23 on issue 26's
batches): every case's own error estimates as ``flexsim run`` makes them
(``flexsim.system.own_errors``: one mode fewer per link, a closed loop one more; twice the
step, or half of it near RK4's limit; the paper's model against the defaults), but each
variant runs for all the cases of a batch that ask for it as one more planned and batched
sweep (``plan_cases``, ``make_batches``, ``run_batch_task``) instead of case by case.

A batched case gives the bits of its run alone (the sweep's contract), so the columns equal
``flexsim run``'s (tested).  The decisions that read the run's log (the stability ratio, the
paper model's fitted deviation) need the monitors' attributes, which the logs of the two
paper-model fast paths (``run_single_task``, ``run_chain_task``) do not carry: those cases,
and a variant the scenario rules refuse, go case by case (``case_by_case``)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.sweep.kernel import BatchResult, run_batch_task
from flexsim.sweep.plan import (
    DEFAULT_BATCH,
    Batch,
    GroupBatch,
    case_specs,
    make_batches,
    plan_cases,
)

#: cases per batch when the logs are kept for the estimates (a log of 1,000 records of the
#: seed link is ~0.2 MB): three blocks of the kernels' lanes (``plan.LANE_BLOCK``)
ESTIMATE_BATCH = 192

#: the monitors' attributes the variant decisions read (``results.estimates.step_variant``;
#: ``system.measures_model`` reads the fitted deviation, which the same report writes)
_NEEDED = ("monitor_rk4_stability_ratio",)


@dataclass(frozen=True)
class _Variants:
    """The cases of one variant as ``plan_cases`` reads a sweep: the case's values, then the
    variant's overrides (applied after them, as ``with_overrides`` applies them to the run)."""

    base: dict
    base_dir: Path
    name: str
    keys: tuple[str, ...]
    cases: tuple[tuple[Any, ...], ...]
    allow_outside: bool

    def labels(self, i: int) -> tuple[Any, ...]:
        return self.cases[i]


def estimate_keys() -> list[str]:
    """The modal, time-step and model estimate columns (``ESTIMATE_METRICS``)."""
    from flexsim.results.metrics import ESTIMATE_METRICS

    return [k for k in ESTIMATE_METRICS if k.startswith("error_estimate_")]


def estimate_rows(sweep, res: BatchResult
                  ) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray]]:
    """The ``error_estimate_*`` columns of a finished batch (its logs kept), the case ids
    that must go case by case (``case_by_case``) and, per estimate, where its variant ran
    (``ran``: NaN in a column is a variant that did not run to its end only there; elsewhere
    the estimate does not apply, as ``flexsim run`` leaves it out: the paper model's on a run
    on the defaults, or on a single link well inside small motions); NaN where a case
    diverged or its kind has no estimate (the exact engine; a closed loop unless
    ``sweep.estimates`` is True)."""
    from flexsim.results import estimates as E
    from flexsim.system import estimate_variants, estimated_spec

    keys = estimate_keys()
    ids = np.asarray(res.case_ids)
    cols = {k: np.full(ids.size, np.nan) for k in keys}
    ran = {name: np.zeros(ids.size, bool) for name in E.LABELS}
    serial: list[int] = []
    wanted: dict[tuple[str, tuple[str, ...]], list[tuple]] = {}
    specs = case_specs(sweep, ids.tolist())
    for r, i in enumerate(ids.tolist()):
        log = res.logs[r]
        spec = specs[r]
        loop = spec.controller is not None
        if not estimated_spec(spec) or (loop and sweep.estimates is not True):
            continue
        if bool(res.metrics["diverged"][r]):
            continue                      # a diverged run has no estimates (flexsim run's)
        if any(k not in log.attrs for k in _NEEDED):
            serial.append(i)
            continue
        variants, _ = estimate_variants(spec, log, loop)   # (``flexsim run``'s own)
        for name, ov, div, st in variants:
            if ov is None:
                for k in E.estimate_names(name):
                    cols[k][r] = 0.0
                continue
            wanted.setdefault((name, tuple(ov)), []).append((r, i, div, st, spec))
    lengths = {}
    for (name, ov), rows in wanted.items():
        try:
            logs = _run_variant(sweep, [row[1] for row in rows], ov)
        except ScenarioError:             # refused as input: the serial path's fallbacks
            serial += [row[1] for row in rows]
            continue
        for (r, i, div, st, spec), vlog in zip(rows, logs):
            ran[name][r] = True
            L = lengths.setdefault(i, np.array([lk.length for lk in spec.links]))
            for k, v in E.estimate(name, res.logs[r], vlog, L, div, st).items():
                cols[k][r] = v
    serial_ids = np.array(sorted(set(serial)), dtype=int)
    for k in cols:                        # the serial cases' columns come from there
        cols[k][np.isin(ids, serial_ids)] = np.nan
    for name in ran:
        ran[name][np.isin(ids, serial_ids)] = False
    return cols, serial_ids, ran


def _run_variant(sweep, ids: list[int], overrides: tuple[str, ...]) -> list[Any]:
    """The logs (None where diverged) of the cases ``ids`` with ``overrides`` after their own
    values, planned and run in batches.  Overrides of keys the sweep does not vary (none a
    prefix of another) go into the base scenario, so that the cases vary the sweep's own keys
    only and plan as the sweep does (``plan_cases``' array path: no validation per case);
    the same scenarios either way (a key set once, before or after the others)."""
    import copy

    from flexsim.scenario import apply_override, parse_override

    pairs = [parse_override(o) for o in overrides]
    keys = tuple(sweep.keys)

    def related(a: str, b: str) -> bool:
        return a == b or a.startswith(b + ".") or b.startswith(a + ".")

    if not any(related(k, o) for k in keys for o, _ in pairs):
        base = copy.deepcopy(sweep.base)
        for k, v in pairs:
            apply_override(base, k, copy.deepcopy(v))
        var = _Variants(base, sweep.base_dir, sweep.name, keys,
                        tuple(tuple(sweep.cases[i]) for i in ids), sweep.allow_outside)
    else:
        var = _Variants(sweep.base, sweep.base_dir, sweep.name,
                        keys + tuple(k for k, _ in pairs),
                        tuple(tuple(sweep.cases[i]) + tuple(v for _, v in pairs) for i in ids),
                        sweep.allow_outside)
    cases = plan_cases(var)
    out: list[Any] = [None] * len(ids)
    for b in make_batches(cases, min(DEFAULT_BATCH, ESTIMATE_BATCH), keep_histories=True):
        if isinstance(b, Batch):     # a single-link batch: whether a case diverged is the
            b = replace(b, monitors=False)   # kernel's (below); the logs' datasets suffice
        elif isinstance(b, GroupBatch):      # closed loops: the logs and whether each
            b = replace(b, metrics=False)    # diverged, no summary columns
        rb = run_batch_task(b)
        for cid, lg, bad in zip(rb.case_ids, rb.logs, rb.metrics["diverged"]):
            out[int(cid)] = None if bad else lg
    return out


def estimate_warnings(metrics: dict[str, np.ndarray], done: np.ndarray,
                      lost: dict[str, int] | None = None, loop: bool = False) -> list[str]:
    """The sweep's warnings of its rows' estimates, as ``flexsim run`` warns of each case's:
    one per estimate that exceeds its threshold (``results.estimates.WARN_SCALED``; the time
    step ``DT_WARN_SCALED``) in some case (how many cases, and the largest with its encoder
    and tip errors), and one per estimate whose variant did not run to its end in some
    estimated case: ``lost`` (estimate name → cases), counted where the variants ran
    (``estimate_rows``' ``ran``: NaN where an estimate does not apply is no loss); without
    it, where the column is NaN while another of the case's estimates is finite (a case that
    needs no variant of modes or step holds 0).  ``loop``: a sweep of closed loops, whose
    modes variant has one mode more (``flexsim run``'s advice for loops, ``warning``)."""
    from flexsim.results import estimates as E

    cols = {name: [np.asarray(metrics[k], float)[done] for k in E.estimate_names(name)]
            for name in E.LABELS if E.estimate_names(name)[2] in metrics}
    if not cols:
        return []
    estimated = np.any([np.isfinite(c[2]) for c in cols.values()], axis=0)
    out = []
    for name, (ang, tip, sc) in cols.items():
        label, limit = E.LABELS[name], E.warn_limit(name)
        advice = E.LOOP_MODES_ADVICE if loop and name == "modes" else E.ADVICE[name]
        over = np.flatnonzero(sc > limit)
        if over.size:
            j = over[np.argmax(sc[over])]
            out.append(f"{label} exceeds {100 * limit:g} % of the scale flexsim verify uses "
                       f"in {over.size} of {int(estimated.sum())} estimated cases (largest "
                       f"{100 * sc[j]:.3g} %: {ang[j]:.3g} rad on the encoders, {tip[j]:.3g} "
                       f"m at the tip; column error_estimate_{name}_scaled): {advice}")
        n_lost = (int((estimated & np.isnan(sc)).sum()) if lost is None
                  else int(lost.get(name, 0)))
        if n_lost:
            what = {"modes": "the run with other modes", "dt": "the run at another step",
                    "model": "the same run on flexsim's defaults"}[name]
            out.append(f"{label.split(':')[0]}: {what} does not run to its end in {n_lost} of "
                       f"{int(estimated.sum())} estimated cases: no estimate there (NaN in "
                       f"error_estimate_{name}_*)")
    return out
