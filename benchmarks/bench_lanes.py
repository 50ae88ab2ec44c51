"""Benchmark of issue 26, item 1: lanes for the planar single link on the modal defaults.

One core (``parallel=False``), medians of repeats (best in brackets), every ratio measured
side by side in one run, the load average before and after: a batch of ``--cases`` seed-link
cases (sine inputs, θ_f and T varied as a sweep varies them, ``--steps`` RK4 steps at dt =
1 ms, the log values recorded every step as a sweep records them) on the one-case kernel
(``single_link_nl.run``, the path of a single run) and in lanes
(``single_link_lanes.run_lanes``, the path of a batch), and the same for the rigid arm that
every run on the defaults integrates beside it (no modes).

    python benchmarks/bench_lanes.py [--cases 256] [--steps 1000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
from bench_defaults import times_of  # (run as a script: benchmarks/ is on the path)

from flexsim.build import build
from flexsim.controllers.profiles import JointInputs, Profile
from flexsim.model import chain_nl
from flexsim.model.chain_numba import run_compiled
from flexsim.model.single_link_lanes import LANES, per_case, run_lanes
from flexsim.model.single_link_nl import N_RECORD, run
from flexsim.scenario import load_scenario

SEED = Path(__file__).resolve().parents[1] / "scenarios" / "seed_open_loop.yaml"
DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true"]


def load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.2f} {b:.2f} {c:.2f}"


def batch(sets: list[str], cases: int, steps: int):
    """The kernel call of ``chain_nl.integrate(..., records=True)`` for a batch, by kernel."""
    s = build(load_scenario(SEED, DEFAULTS + sets + [f"simulation.duration={steps / 1000:g}"]))
    m = s.nl
    prof = s.torque.profiles[0]
    A = prof.A[0] * np.linspace(0.25, 1.25, cases)          # θ_f 0.5 .. 2.5 rad
    T = np.linspace(0.8, 1.5, cases)
    torque = JointInputs((Profile(prof.kind, A * (prof.T[0] / T) ** 2, T),))
    x0 = np.repeat(s.x0, cases, axis=0)
    one = chain_nl._planar(m)
    n_rec = steps + 1

    def go(kernel):
        O = np.empty((n_rec, cases, N_RECORD))
        args = (*one, per_case([one]), O) if kernel is run_lanes else (*one, O)
        res = run_compiled(kernel, torque, x0, m.n, m.n_joints, s.dt, steps, 1, False, None,
                           lambda _: args, packed=True)
        assert res is not None and res[3] == steps
        return res[1], O
    return go


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=256)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores; {load()}; LANES = {LANES}")
    work = args.cases * args.steps
    for label, sets in (("seed link, 3 modes", []), ("rigid arm", ["links.0.modes=0"])):
        go = batch(sets, args.cases, args.steps)
        a, b = go(run), go(run_lanes)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])  # the same bits
        rates = {}
        for name, kernel in (("one-case kernel (run)", run), ("lanes (run_lanes)", run_lanes)):
            med, best = times_of(lambda k=kernel: go(k), args.repeats)
            rates[name] = (work / med, work / best)
        print(f"{label}, {args.cases} cases x {args.steps} steps, one core:")
        for name, (r, q) in rates.items():
            print(f"  {name:24s} {r:10.3g} case-steps/s  ({q:.3g})")
        r1, r2 = (v[0] for v in rates.values())
        print(f"  lanes / one-case: {r2 / r1:.2f}x")
    print(load())


if __name__ == "__main__":
    main()
