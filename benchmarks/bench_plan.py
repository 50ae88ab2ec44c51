"""Benchmark of sweep planning (issue 26, item 5): microseconds per case of the planning part
of ``flexsim sweep`` (everything before the first kernel call: validation, builds, warnings,
batches), the old per-case validation (``plan_cases(..., fast=False)`` + ``make_batches``)
and the new (``flexsim.sweep.plan.plan_batches``) side by side, medians over repeats,
interleaved so that a busy machine slows both alike.

Sweeps:
  inputs-paper     seed link, paper's model: maneuver_time x theta_final (100 x 100)
  inputs-defaults  the same on the defaults (one-link nonlinear chain)
  link-paper       seed link: EI x mass_per_length x length (10 x 10 x 10, every case an arm)
  link-defaults    the same on the defaults
  gains-fig11      Fig. 11 loop: weights position x velocity (30 x 30)
  mixed-paper      seed link: EI (10 arms) x maneuver_time (40) x theta_final (25)
  mixed-defaults   the same on the defaults
  inputs-paper-keep  inputs-paper with every case's system kept in its batch (what
                   ``--keep-histories`` and the error estimates need)

Run:  python benchmarks/bench_plan.py [--repeats 5] [--only inputs-paper ...]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "scenarios" / "seed_open_loop.yaml"
FIG11 = ROOT / "scenarios" / "closed_loop_fig11_modal3.yaml"
DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true"]
INPUTS = ["input.maneuver_time=0.8:1.5:100", "input.theta_final=0.5:2.5:100"]
LINK = ["links.0.EI=700:800:10", "links.0.mass_per_length=3.9:4.1:10",
        "links.0.length=3.5:3.7:10"]
MIXED = ["links.0.EI=700:800:10", "input.maneuver_time=0.8:1.5:40",
         "input.theta_final=0.5:2.5:25"]
SWEEPS = {
    "inputs-paper": (SEED, INPUTS, []),
    "inputs-defaults": (SEED, INPUTS, DEFAULTS),
    "link-paper": (SEED, LINK, []),
    "link-defaults": (SEED, LINK, DEFAULTS),
    "inputs-paper-keep": (SEED, INPUTS, []),
    "mixed-paper": (SEED, MIXED, []),
    "mixed-defaults": (SEED, MIXED, DEFAULTS),
    "gains-fig11": (FIG11, ["controller.weights.position=1e5:5e5:30",
                            "controller.weights.velocity=0.5:2:30"], []),
}


def main() -> None:
    from flexsim.sweep import load_sweep, make_batches, plan_cases
    from flexsim.sweep.plan import DEFAULT_BATCH, _gc_paused, plan_batches

    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--only", nargs="*", default=list(SWEEPS))
    args = ap.parse_args()
    print(f"load {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores; CPU us per case, median "
          f"of {args.repeats} (min)")
    print(f"{'sweep':18s} {'cases':>6s} {'old':>16s} {'new':>16s} {'ratio':>6s}")
    for name in args.only:
        path, vary, ov = SWEEPS[name]
        sw = load_sweep(path, vary, ov)
        todo = list(range(len(sw.cases)))
        keep = name.endswith("-keep")

        def old() -> None:
            with _gc_paused():      # (plan_cases pauses the collector; make_batches too here)
                make_batches(plan_cases(sw, todo, fast=False), DEFAULT_BATCH, keep)

        def new() -> None:
            with _gc_paused():
                plan_batches(sw, todo, DEFAULT_BATCH, keep)

        new()                       # warm: imports, compiled kernels of the builders
        t_old, t_new = [], []
        for _ in range(args.repeats):
            for f, ts in ((old, t_old), (new, t_new)):
                t0 = time.process_time()      # CPU time: the 2-core VM is shared
                f()
                ts.append((time.process_time() - t0) / len(todo) * 1e6)
        mo, mn = statistics.median(t_old), statistics.median(t_new)
        print(f"{name:18s} {len(todo):6d} {mo:8.1f} ({min(t_old):5.1f}) {mn:8.1f} "
              f"({min(t_new):5.1f}) {mo / mn:6.1f}", flush=True)


if __name__ == "__main__":
    main()
