"""Benchmark: the seed link (3 modes, 1-s sine maneuver, dt = 1 ms, 1000 RK4 steps).

Times (median of repeats) one case, a batch of 10,000 cases in one call (θ_f varied, so each
case has its own torque amplitude), and a loop of scipy ``solve_ivp`` (RK45, rtol 1e-8,
atol 1e-10) on the same equations over a subset of the cases, extrapolated per case.
Throughput is in case-steps per second, a case-step being one 1-ms step of one case (for
solve_ivp: the same 1000 steps per case it replaces, whatever steps it takes inside).

    python benchmarks/bench_seed.py [--batch 10000] [--ivp-cases 20] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from flexsim.build import build
from flexsim.controllers.profiles import Profile
from flexsim.drivers.simulate import run_batch
from flexsim.model.single_link import rhs
from flexsim.scenario import load_scenario

SEED = Path(__file__).resolve().parents[1] / "scenarios" / "seed_open_loop.yaml"


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=10_000)
    ap.add_argument("--ivp-cases", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    system = build(load_scenario(SEED, ["simulation.duration=1.0"]))
    n_steps, dt = system.n_steps, system.dt
    model = system.model
    B = args.batch
    theta_f = np.linspace(0.5, 2.0, B)
    A = system.torque.A[0] * theta_f / 2.0
    batch_profile = Profile("sine", A, np.full(B, 1.0))
    x0 = np.repeat(system.x0, B, axis=0)

    t1 = median_time(lambda: run_batch(model, system.torque, system.x0, dt, n_steps, n_steps),
                     args.repeats)
    tb = median_time(lambda: run_batch(model, batch_profile, x0, dt, n_steps, n_steps),
                     max(1, args.repeats - 2))

    f = rhs(model, system.torque)
    n = model.n_dof

    def ivp_case(k: int):
        prof = Profile("sine", A[k:k + 1], np.array([1.0]))
        g = rhs(model, prof)
        return solve_ivp(lambda t, y: g(t, y[:, None], t)[:, 0], (0.0, 1.0), x0[k], method="RK45",
                         rtol=1e-8, atol=1e-10, t_eval=[1.0])

    ks = np.linspace(0, B - 1, args.ivp_cases).astype(int)
    t0 = time.perf_counter()
    sols = [ivp_case(k) for k in ks]
    t_ivp = (time.perf_counter() - t0) / len(ks)
    # agreement of the two methods at t = 1 s (θ, first case of the subset)
    fixed = run_batch(model, Profile("sine", A[ks], np.ones(len(ks))), x0[ks], dt, n_steps,
                      n_steps)
    dtheta = np.abs(fixed.X[-1, :, 0] - np.array([s.y[0, -1] for s in sols])).max()
    del f, n

    rate1 = n_steps / t1
    rateb = B * n_steps / tb
    rate_ivp = n_steps / t_ivp
    print(f"seed link, 3 modes, {n_steps} steps of dt = {dt * 1e3:g} ms")
    print(f"  one case (flexsim RK4):        {t1 * 1e3:9.1f} ms   {rate1:12.3e} case-steps/s")
    print(f"  batch of {B} (one call):    {tb:9.2f} s    {rateb:12.3e} case-steps/s")
    print(f"  solve_ivp RK45 rtol 1e-8 loop: {t_ivp * 1e3:9.1f} ms/case "
          f"{rate_ivp:10.3e} case-steps/s ({len(ks)} cases, extrapolated per case)")
    print(f"  ratio batch / one case:        {rateb / rate1:9.1f}")
    print(f"  ratio batch / solve_ivp loop:  {rateb / rate_ivp:9.1f}")
    print(f"  ratio one case / solve_ivp:    {rate1 / rate_ivp:9.2f}")
    print(f"  max |θ_RK4 - θ_RK45| at 1 s:    {dtheta:.2e} rad")


if __name__ == "__main__":
    main()
