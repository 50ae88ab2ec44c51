"""Convergence of the modal engine's model options with the number of modes (issue 15).

Prints the two tables of the README section "Beyond the paper's model":

A. The straight Fig. 2 arm at rest (no gravity): the first three frequencies of each family
   (joints locked / free, in / out of plane) against an Euler-Bernoulli finite-element model
   (the one of ``tests/test_chain_nl.py``), worst relative error, for the paper's model
   (pinned-free / free-free functions, no orientation constraints) and flexsim's defaults
   (clamped-loaded functions in joint-tangent frames, orientation constraints).
B. ``scenarios/two_link_large_motion.yaml`` (planar two-link arm, ~3 % tip deflection in the
   paper's frames) against the exact engine: max |Δ tip position|, max |Δ encoder|, the work
   at the end, for the paper's model, the second-order field with the full energy, and the
   defaults, at 1 ... N modes per link.

    python benchmarks/model_convergence.py [--quick]

Physics, not speed: the timings are not the point (they are printed anyway).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

PAPER = ["model.kinematics=second-order", "model.kinetic_energy=quadratic",
         "model.orientation_constraints=false"]
DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true"]
SECOND_FULL = ["model.kinematics=second-order", "model.kinetic_energy=full",
               "model.orientation_constraints=true"]


def frequency_table(modes: list[int]) -> None:
    from test_chain_nl import _nl_frequencies, fe_references

    from flexsim.build_chain import link_data, nonlinear_chain
    from flexsim.scenario import load_scenario

    fig2 = ROOT / "scenarios" / "fig2_arm.yaml"
    spec = load_scenario(fig2).spec
    li = [(L.length, L.mass_per_length, L.EI) for L in spec.links]
    lo = [(L.length, L.mass_per_length, L.EI_out) for L in spec.links]
    mp, Jp = spec.payload.mass, spec.payload.inertia
    ref = fe_references(li, lo, mp, Jp)
    print("A. Fig. 2 arm, straight, at rest: worst error of the first three frequencies [%]")
    print("   FE [rad/s]: locked in " + ", ".join(f"{w:.2f}" for w in ref[0])
          + "; locked out " + ", ".join(f"{w:.2f}" for w in ref[1])
          + "; free in " + ", ".join(f"{w:.2f}" for w in ref[2])
          + "; free out " + ", ".join(f"{w:.2f}" for w in ref[3]))
    print(f"   {'modes':>5} | {'paper: locked in':>16} {'locked out':>10} {'free in':>8} "
          f"{'free out':>8} | {'defaults: locked in':>19} {'locked out':>10} {'free in':>8} "
          f"{'free out':>8}")
    for n in modes:
        row = []
        for options, shapes in ((["model.kinetic_energy=full",
                                  "model.kinematics=second-order"], None),
                                (DEFAULTS, "clamped-loaded")):
            over = options + ["gravity=0", "initial.theta=[0.0, 0.0]"] + [
                f"links.{j}.{k}={n}" for j in (0, 1) for k in ("modes", "modes_out")]
            if shapes:
                over += [f"links.{j}.shape={shapes}" for j in (0, 1)]
            sp = load_scenario(fig2, over).spec
            md, ints = link_data(sp)
            got = _nl_frequencies(nonlinear_chain(sp, md, ints))
            for g, r in zip(got, ref):
                k = min(len(g), len(r))
                row.append(100 * np.max(np.abs(g[:k] / r[:k] - 1)) if k else np.nan)
        print(f"   {n:>5} | {row[0]:>16.3g} {row[1]:>10.3g} {row[2]:>8.3g} {row[3]:>8.3g} | "
              f"{row[4]:>19.3g} {row[5]:>10.3g} {row[6]:>8.3g} {row[7]:>8.3g}")


def maneuver_table(modes: list[int], segments: int) -> None:
    import flexsim
    from flexsim.analysis.verify import compare

    path = ROOT / "scenarios" / "two_link_large_motion.yaml"
    t0 = time.perf_counter()
    common = ["simulation.dt=0.0002", "simulation.log_every=5"]   # stable to 10 modes
    ex = flexsim.run(path, ["model.engine=exact", f"model.segments={segments}", *common])
    print(f"\nB. {path.name} against the exact engine ({segments} segments per link, "
          f"{time.perf_counter() - t0:.0f} s; its own error estimate: θ "
          f"{ex.summary.get('exact_error_estimate_theta_rad', float('nan')):.2g} rad, tip "
          f"{ex.summary.get('exact_error_estimate_tip_deflection_m', float('nan')):.2g} m)")
    W_ex = float(ex.log["energy/work"][-1])
    L = np.array([1.8, 1.8])
    print(f"   work at the end (exact) {W_ex:.5g} J")
    print(f"   {'model':<34} {'modes':>5} {'max|Δtip| [mm]':>14} {'max|Δq| [mrad]':>14} "
          f"{'work end [%]':>12} {'run [s]':>7}")
    for name, options in (("paper (second-order, quadratic)", PAPER),
                          ("second-order field, full energy", SECOND_FULL),
                          ("defaults (exact kinematics)", DEFAULTS)):
        for n in modes:
            t0 = time.perf_counter()
            r = flexsim.run(path, options + common + [f"links.0.modes={n}",
                                                      f"links.1.modes={n}"])
            dt_run = time.perf_counter() - t0
            if r.diverged:
                print(f"   {name:<34} {n:>5}   diverged: {r.diverged}")
                continue
            dev = {d.quantity: d for d in compare(r.log, ex.log, L)}
            dq = max(d.max for k, d in dev.items() if k.startswith("q["))
            W = float(r.log["energy/work"][-1])
            print(f"   {name:<34} {n:>5} {1e3 * dev['tip_position'].max:>14.3g} "
                  f"{1e3 * dq:>14.3g} {100 * (W / W_ex - 1):>+12.3g} {dt_run:>7.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer rows")
    a = ap.parse_args()
    frequency_table([1, 2, 3, 6] if a.quick else [1, 2, 3, 4, 6, 8, 12, 16, 20])
    maneuver_table([1, 3, 5] if a.quick else [1, 2, 3, 5, 8], 16 if a.quick else 32)


if __name__ == "__main__":
    main()
