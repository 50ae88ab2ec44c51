"""Benchmark: the exact engine at its defaults, the judge (issue 23).

Target: the seed maneuver θ_f = 2 rad, T = 1 s over 3 s on ``model.engine: exact`` at default
settings within 2 mrad on the encoder and 1 % of the peak tip deflection of the truth, in at
most 15 s on this machine.  Prints (medians of ``--repeats``; wall and CPU seconds, since the
machine may be shared; the load average beside them):

1. the default run (``flexsim.run``): its segment levels, its own estimate, wall and CPU time;
2. with ``--reference``: the truth, Richardson of Richardson over 32, 64 and 128 segments
   (about 2 minutes), and the default answer's true errors against it; and the raw runs at
   16 and 32 segments (the old default and its double) for comparison.

    python benchmarks/bench_judge.py [--repeats 3] [--reference]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np

import flexsim
from flexsim.drivers.exact_run import build_exact_plant, run_exact
from flexsim.model.exact import richardson

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "scenarios" / "seed_open_loop.yaml"
EXACT = ["model.engine=exact"]


def timed(fn):
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def errors(log, ref) -> tuple[float, float, float]:
    """max |Δq| [rad], max |Δ tip position| [m], and the latter over the peak tip deflection."""
    dq = float(np.max(np.abs(log["q"] - ref["q"])))
    dp = float(np.max(np.linalg.norm(log["tip_position"] - ref["tip_position"], axis=-1)))
    return dq, dp, dp / float(np.max(np.abs(ref["tip_deflection"])))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--reference", action="store_true")
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f} (2 cores)")
    runs = [timed(lambda: flexsim.run(SEED, EXACT)) for _ in range(args.repeats)]
    res = runs[-1][0]
    s = res.summary
    print(f"default exact run: levels {res.log.attrs['segment_levels']}, extrapolated "
          f"{bool(res.log.attrs['extrapolated'])}, wall {statistics.median(r[1] for r in runs):.2f}"
          f" s, CPU {statistics.median(r[2] for r in runs):.2f} s (median of {args.repeats})")
    rel = 100 * s["exact_error_estimate_tip_relative"]
    print(f"  own estimate: {s['exact_error_estimate_angle_rad']:.3g} rad, "
          f"{s['exact_error_estimate_tip_m']:.3g} m ({rel:.3g} % of the peak tip deflection); "
          f"tolerance met: {bool(s['exact_tolerance_met'])}")
    if not args.reference:
        return
    sc = flexsim.load_scenario(SEED, EXACT)
    f = {n: run_exact(build_exact_plant(sc, [n])) for n in (16, 32, 64, 128)}
    r1 = {k: richardson(f[32][k], f[64][k]) for k in ("q", "tip_position", "tip_deflection")}
    r2 = {k: richardson(f[64][k], f[128][k]) for k in r1}
    truth = {k: richardson(r1[k], r2[k], 3.5) for k in r1}   # (orders ~3-4 after one step)
    dq, dp, rel = errors(res.log, truth)
    print(f"  true error: {dq:.3g} rad on the encoder, {dp:.3g} m at the tip ({100 * rel:.3g} % "
          f"of the peak tip deflection {np.max(np.abs(truth['tip_deflection'])):.4g} m)")
    for n in (16, 32):
        dq, dp, rel = errors(f[n], truth)
        print(f"  raw {n} segments: {dq:.3g} rad, {dp:.3g} m ({100 * rel:.3g} %)")


if __name__ == "__main__":
    main()
