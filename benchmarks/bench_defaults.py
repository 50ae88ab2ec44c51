"""Benchmark of issue 26: the modal defaults (the nonlinear chain) beside the paper's model.

Prints, medians of repeats (best in brackets), every ratio measured in the same run, and the
load average before and after:

* the seed link (3 modes, sine 2 rad in 1 s, dt = 1 ms), one case, RK4 steps per second of the
  compiled whole integration: the defaults on the planar single link's kernel
  (``flexsim.model.single_link_nl``), the same on the general nonlinear-chain kernel
  (``chain_nl.general_kernel``: what the defaults ran before), and the paper's model
  (``flexsim.model.single_link_numba``); one kernel evaluation [µs] of each nonlinear kernel;
* a seed sweep on the defaults and on the paper's model, ``--cases`` cases (θ_f × T grid) of
  ``--steps`` steps, the whole ``flexsim sweep`` command with 2 workers, with
  ``--no-estimates`` and as it runs by default (each case's own error estimates; skipped
  with ``--no-estimates`` here), and a scipy
  ``solve_ivp`` loop (RK45, rtol 1e-8) over ``--ivp-cases`` of the same cases on the
  defaults' equations (``NLChainPlant.dynamics``), extrapolated per case, and the ratios;
* with ``--cold``: the first ``flexsim run`` of each shipped scenario kind with an empty numba
  cache (``NUMBA_CACHE_DIR`` a fresh folder), wall and CPU seconds; ``--cold-against ROOT``
  runs another checkout's beside it, alternately, ``--cold-rounds`` times.

    python benchmarks/bench_defaults.py [--cases 2000] [--steps 1000] [--repeats 5]
                                        [--ivp-cases 3] [--cold [--cold-against ROOT]
                                        [--cold-rounds 2]] [--no-sweep]
                                        [--no-estimates]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from flexsim.build import build
from flexsim.model import chain_nl
from flexsim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "scenarios" / "seed_open_loop.yaml"
DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true"]
COLD = [("seed_open_loop.yaml", []), ("seed_open_loop.yaml", DEFAULTS),
        ("fig2_arm.yaml", []), ("fig2_arm.yaml", DEFAULTS),
        ("closed_loop_fig11_modal3.yaml", []), ("control/exact_single.yaml",
                                                ["model.segments=8"])]


def times_of(fn, repeats: int, clock=time.perf_counter) -> tuple[float, float]:
    """(median, best) time of ``repeats`` calls: wall time, or with ``clock`` =
    ``time.process_time`` this process's CPU time (one thread: less sensitive to the other
    processes of a loaded machine)."""
    ts = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        ts.append(clock() - t0)
    return statistics.median(ts), min(ts)


def load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.2f} {b:.2f} {c:.2f}"


def one_run(args) -> None:
    steps = args.steps * 3
    paper = build(load_scenario(SEED, ["simulation.duration=3.0"]))
    dflt = build(load_scenario(SEED, DEFAULTS + ["simulation.duration=3.0"]))
    m = dflt.nl
    general = chain_nl.general_kernel(m)
    rates = {}
    for name, fn in (
            ("defaults, planar kernel", lambda: chain_nl.integrate(m, dflt.torque, dflt.x0,
                                                                   dflt.dt, steps)),
            ("defaults, general kernel (before)",
             lambda: chain_nl.integrate(general, dflt.torque, dflt.x0, dflt.dt, steps)),
            ("paper's model", lambda: paper.plant.integrate(paper.torque, paper.x0, paper.dt,
                                                            steps))):
        assert fn() is not None
        med, best = times_of(fn, args.repeats)
        rates[name] = (steps / med, steps / best)
    print(f"seed link, one case, {steps} RK4 steps at dt = 1 ms (compiled whole integration):")
    for name, (r, b) in rates.items():
        print(f"  {name:36s} {r:10.3g} steps/s  ({b:.3g})")
    p, q, g = (rates[k][0] for k in ("paper's model", "defaults, planar kernel",
                                     "defaults, general kernel (before)"))
    print(f"  planar / general: {q / g:.2f}x;  paper / planar: {p / q:.1f}x  (target <= 15x, "
          f">= 2.5e5 steps/s)")
    rng = np.random.default_rng(0)
    B = 2000
    y = rng.normal(size=(B, m.n)) * 0.01
    yd = rng.normal(size=(B, m.n))
    T = np.zeros((B, 1))
    for name, mm in (("planar", m), ("general", general)):
        chain_nl.accelerations(mm, y, yd, T)
        med, best = times_of(lambda mm=mm: chain_nl.accelerations(mm, y, yd, T), args.repeats)
        print(f"  one evaluation + solve, {name} kernel: {med / B * 1e6:.2f} µs "
              f"({best / B * 1e6:.2f})")


def sweep_command(tmp: str, sets: list[str], cases: int, steps: int,
                  flags: tuple[str, ...] = ()) -> tuple[float, dict]:
    import json

    k = int(round(cases ** 0.5))
    args = [sys.executable, "-m", "flexsim.cli", "sweep", str(SEED), "--workers", "2",
            "--vary", f"input.theta_final=0.5:2.5:{k}",
            "--vary", f"input.maneuver_time=0.8:1.5:{cases // k}",
            "--set", f"simulation.duration={steps / 1000:g}", "--no-plots", "--json",
            "--out", tmp, "--overwrite", *flags]
    for s in sets:
        args += ["--set", s]
    t0 = time.perf_counter()
    out = subprocess.run(args, capture_output=True, text=True, check=True).stdout
    return time.perf_counter() - t0, json.loads(out.strip().splitlines()[-1])


def ivp_per_case(n_cases: int, steps: int) -> float:
    from scipy.integrate import solve_ivp

    s = build(load_scenario(SEED, DEFAULTS + [f"simulation.duration={steps / 1000:g}"]))
    f = s.plant.dynamics(s.torque)
    f(0.0, s.x0[0][:, None], 0.0)   # untimed: the first call loads (or compiles) the kernels
    t0 = time.perf_counter()
    for _ in range(n_cases):
        solve_ivp(lambda t, x: f(t, x[:, None], t)[:, 0], (0.0, steps / 1000), s.x0[0],
                  rtol=1e-8, atol=1e-10)
    return (time.perf_counter() - t0) / n_cases


def sweeps(args) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        print(f"seed sweep, {args.cases} cases x {args.steps} steps, whole command, 2 workers:")
        res = {}
        for name, sets, flags in (("defaults", DEFAULTS, ("--no-estimates",)),
                                  ("paper's model", [], ("--no-estimates",)),
                                  ("defaults, estimates", DEFAULTS, ()),
                                  ("paper, estimates", [], ())):
            if flags == () and args.no_estimates:
                continue
            wall, rep = sweep_command(f"{tmp}/{len(res)}", sets, args.cases, args.steps, flags)
            res[name] = wall
            print(f"  {name:20s} {wall:7.2f} s  (plan {rep['plan_s']:.2f} s, run "
                  f"{rep['run_s']:.2f} s, {rep['case_steps_per_s']:.3g} case-steps/s in the run "
                  f"phase, {rep['cases']} cases)")
        per = ivp_per_case(args.ivp_cases, args.steps)
        total = per * args.cases
        print(f"  solve_ivp RK45 rtol 1e-8 on the defaults: {per:.2f} s per case "
              f"({args.ivp_cases} cases), {total:.0f} s for {args.cases} extrapolated")
        for name, wall in res.items():
            print(f"  {name}: {total / wall:.0f}x the solve_ivp loop")


def cold(args) -> None:
    """Each COLD scenario's first run on a fresh numba cache, from a fresh folder (``python
    -m`` from a checkout would import that checkout's flexsim), this checkout and, with
    ``--cold-against ROOT``, ROOT's beside it, alternately, ``--cold-rounds`` times."""
    roots = [("this", ROOT)] + ([("other", Path(args.cold_against))] if args.cold_against
                                else [])
    print("cold first `flexsim run` (fresh numba cache; wall / CPU seconds):")
    for name, sets in COLD:
        label = name + (" (defaults)" if sets == DEFAULTS else "")
        for _ in range(args.cold_rounds):
            for who, root in roots:
                with tempfile.TemporaryDirectory() as tmp:
                    env = dict(os.environ, NUMBA_CACHE_DIR=f"{tmp}/cache", PYTHONPATH=str(root))
                    cmd = [sys.executable, "-m", "flexsim.cli", "run",
                           str(root / "scenarios" / name), "--no-plots", "--out", f"{tmp}/a.h5"]
                    for x in sets:
                        cmd += ["--set", x]
                    before = resource.getrusage(resource.RUSAGE_CHILDREN)
                    t0 = time.perf_counter()
                    subprocess.run(cmd, env=env, cwd=tmp, capture_output=True, check=False)
                    wall = time.perf_counter() - t0
                    after = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
                print(f"  {label:44s} {who:5s} {wall:6.1f} s wall  {cpu:6.1f} s CPU", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ivp-cases", type=int, default=3)
    ap.add_argument("--cold", action="store_true")
    ap.add_argument("--cold-against", default="", help="another checkout's root, run beside")
    ap.add_argument("--cold-rounds", type=int, default=1)
    ap.add_argument("--no-sweep", action="store_true")
    ap.add_argument("--no-estimates", action="store_true",
                    help="time the sweeps without their estimates only (by default a sweep "
                         "estimates every case: issue 23)")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores; {load()}")
    one_run(args)
    if not args.no_sweep:
        sweeps(args)
    if args.cold:
        cold(args)
    print(load())


if __name__ == "__main__":
    main()
