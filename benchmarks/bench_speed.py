"""Speed end to end (issue 12): every figure and ratio measured in this one run (medians).

* seed link, one run (scenarios/seed_open_loop.yaml: 3 modes, 3 s at dt = 1 ms):
  - the whole ``flexsim run ... --no-plots`` command;
  - the integration alone (``flexsim.drivers.simulate.run_batch``, 3000 RK4 steps, every step
    recorded), compiled and numpy, in RK4 steps/s;
  - the compiled scalar RK4 proxy of the same equations: the serial kernel with one case and no
    records over 200,000 steps (``single_link_numba.integrate``);
* the 10,000-case seed sweep (maneuver time 0.8..1.5 s x theta_f 0.5..2.5 rad, 100 x 100, 1 s
  each: 1e7 case-steps):
  - integration alone in process (the batches of ``flexsim sweep``, metrics included): the
    serial kernel on one core, the parallel kernel on numba's threads;
  - the whole ``flexsim sweep --no-plots`` command: --workers 1 (one core), --workers 2 with
    one batch (numba's threads in process), --workers 2 (two processes);
  - a scipy ``solve_ivp`` (RK45, rtol 1e-8) loop over a few cases of the grid, extrapolated to
    the 10,000 cases;
* one seed run with a busy loop pinned to another core, against the quiet time above.

The machine's load average is printed at the start and the end: on a shared machine "quiet"
means "without our own busy loop".

    python benchmarks/bench_speed.py [--repeats 5] [--ivp-cases 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "scenarios" / "seed_open_loop.yaml"
GRID = ["--vary", "input.maneuver_time=0.8:1.5:100", "--vary", "input.theta_final=0.5:2.5:100",
        "--set", "simulation.duration=1.0"]


def median_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def command(args: list[str], env: dict | None = None) -> tuple[float, str, float]:
    """One flexsim command in a fresh process: wall time, stdout, CPU time (user + system)."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "flexsim.cli", *args], capture_output=True,
                       text=True, env={**os.environ, **(env or {})}, cwd=ROOT)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode:
        raise SystemExit(f"flexsim {' '.join(args[:2])} failed ({r.returncode}): "
                         f"{r.stderr[-2000:]}")
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return wall, r.stdout, cpu


def seed_commands(tmp: str, repeats: int, variants: dict[str, dict]) -> dict[str, tuple]:
    """Median wall and CPU time of ``flexsim run seed --no-plots`` per environment variant,
    the variants interleaved (A B A B ...) so that a change of the machine's load hits all."""
    out = f"{tmp}/seed.h5"
    args = ["run", str(SEED), "--no-plots", "--out", out]
    for env in variants.values():
        command(args, env)                                   # caches warm
    walls: dict[str, list] = {k: [] for k in variants}
    cpus: dict[str, list] = {k: [] for k in variants}
    for _ in range(repeats):
        for k, env in variants.items():
            w, _, c = command(args, env)
            walls[k].append(w)
            cpus[k].append(c)
    return {k: (statistics.median(walls[k]), statistics.median(cpus[k])) for k in variants}


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def spin() -> None:  # pragma: no cover - the busy loop
    while True:
        pass


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ivp-cases", type=int, default=3)
    a = ap.parse_args()
    R = a.repeats

    import numba

    from flexsim.build import build
    from flexsim.drivers.simulate import run_batch
    from flexsim.model import single_link_numba as K
    from flexsim.scenario import load_scenario
    from flexsim.sweep import DEFAULT_BATCH, load_sweep, make_batches, plan_cases, run_single_task

    print(f"machine: {os.cpu_count()} CPUs, numba {numba.__version__} with "
          f"{numba.get_num_threads()} threads; load average at start {load()}")
    res: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        # ---------------------------------------------------------------- seed, one run
        sc = seed_commands(tmp, R, {"compiled": {}})
        res["seed_cmd"], cpu_c = sc["compiled"]
        s = build(load_scenario(SEED))
        args = (s.model, s.torque, s.x0, s.dt, s.n_steps, s.record_every)
        run_batch(*args, compiled=True)
        res["seed_int"] = median_of(lambda: run_batch(*args, compiled=True), max(R, 20))
        res["seed_int_numpy"] = median_of(lambda: run_batch(*args, compiled=False), 3)
        n_proxy = 200_000
        res["proxy"] = median_of(lambda: K.integrate(s.model, s.torque, s.x0, s.dt, n_proxy,
                                                     n_proxy, isolate=True, keep=False,
                                                     parallel=False), R)
        steps = s.n_steps
        r_int, r_np = steps / res["seed_int"], steps / res["seed_int_numpy"]
        r_proxy = n_proxy / res["proxy"]
        print(f"\nseed link, one run ({steps} RK4 steps, every step recorded, + the rigid "
              "comparison in the command)")
        print(f"  whole command  {res['seed_cmd']:.3f} s (CPU {cpu_c:.3f} s)")
        print(f"  integration    compiled {res['seed_int'] * 1e3:.2f} ms = {r_int:.3g} steps/s   "
              f"numpy {res['seed_int_numpy'] * 1e3:.0f} ms = {r_np:.3g} steps/s   ratio "
              f"{r_int / r_np:.0f}x")
        print(f"  compiled scalar RK4 proxy (serial kernel, 1 case, {n_proxy} steps, no "
              f"records): {r_proxy:.3g} steps/s")

        # ---------------------------------------------------------------- sweep
        t0 = time.perf_counter()
        vary = [GRID[1], GRID[3]]
        sw = load_sweep(SEED, vary, [GRID[5]])
        batches = make_batches(plan_cases(sw), DEFAULT_BATCH)
        t_plan = time.perf_counter() - t0
        n_cs = sum(b.size * b.n_steps for b in batches)

        n_threads = numba.get_num_threads()

        def integrate_all(threads: int) -> None:     # what each batch of the sweep runs
            numba.set_num_threads(threads)
            try:
                for b in batches:
                    run_single_task(b)
            finally:
                numba.set_num_threads(n_threads)

        integrate_all(1)
        integrate_all(n_threads)
        res["sw_serial"] = median_of(lambda: integrate_all(1), max(3, R // 2))
        res["sw_parallel"] = median_of(lambda: integrate_all(n_threads), max(3, R // 2))
        r1, r2 = n_cs / res["sw_serial"], n_cs / res["sw_parallel"]
        print(f"\n10,000-case seed sweep: {len(sw.cases)} cases, {n_cs:.3g} case-steps, "
              f"{len(batches)} batches (planning {t_plan:.2f} s in process)")
        print(f"  integration alone (run_single_task per batch), 1 thread:  {r1:.3g} case-steps/s "
              f"= {r1 / r_proxy:.2f} x the scalar proxy")
        print(f"  integration alone (run_single_task per batch), {n_threads} threads: "
              f"{r2:.3g} case-steps/s = {r2 / r_proxy:.2f} x the scalar proxy "
              f"(target 1.6e7 and 0.8 x 2 = 1.6 x the proxy)")

        def sweep_cmd(workers: int, env: dict | None = None,
                      extra: tuple[str, ...] = ()) -> tuple[float, dict]:
            out = f"{tmp}/sw{workers}_{len(os.listdir(tmp))}"
            wall, so, _ = command(["sweep", str(SEED), *GRID, "--out", out, "--workers",
                                   str(workers), "--no-plots", "--json", *extra], env)
            return wall, json.loads(so.strip().splitlines()[-1])

        rows = []
        # --workers N: N processes, or, in process (one worker or one batch), at most N of
        # numba's threads
        one_batch = ("--batch-size", str(len(sw.cases)))
        for label, w, env, extra in (
                ("--workers 1 (one core)", 1, None, ()),
                ("--workers 2, one batch (threads in process)", 2, None, one_batch),
                ("--workers 2 (processes)", 2, None, ())):
            walls, reps = [], []
            for _ in range(max(2, R // 2)):
                wall, rep = sweep_cmd(w, env, extra)
                walls.append(wall)
                reps.append(rep)
            rep = reps[walls.index(statistics.median_low(walls))]
            rows.append((label, statistics.median(walls), rep))
        print("  whole `flexsim sweep --no-plots` command (fresh process each):")
        for label, wall, rep in rows:
            print(f"    {label:<46} {wall:6.2f} s   run phase {rep['run_s']:.2f} s = "
                  f"{rep['case_steps'] / rep['run_s']:.3g} case-steps/s   "
                  f"plan {rep['plan_s']:.2f} s")
        best = min(w for _, w, _ in rows[:3])

        from scipy.integrate import solve_ivp

        from flexsim.model.single_link import rhs

        Ts, ths = np.linspace(0.8, 1.5, 100), np.linspace(0.5, 2.5, 100)
        rng = np.random.default_rng(0)
        ivp = []
        for _ in range(a.ivp_cases):
            c = build(load_scenario(SEED, [f"input.maneuver_time={Ts[rng.integers(100)]}",
                                           f"input.theta_final={ths[rng.integers(100)]}",
                                           GRID[5]]))
            f = rhs(c.model, c.torque)
            t0 = time.perf_counter()
            sol = solve_ivp(lambda t, y: f(t, y[:, None], t)[:, 0], (0.0, c.n_steps * c.dt),
                            c.x0[0], method="RK45", rtol=1e-8)
            ivp.append(time.perf_counter() - t0)
            assert sol.success
        per_case = statistics.median(ivp)
        ivp_total = per_case * len(sw.cases)
        print(f"  solve_ivp RK45 rtol 1e-8 loop: {per_case:.2f} s per case (median of "
              f"{a.ivp_cases}), extrapolated to {len(sw.cases)} cases: {ivp_total:.0f} s -> "
              f"fastest whole command {ivp_total / best:.0f}x faster (target 1000x)")

        # ---------------------------------------------------------------- busy core
        busy = None
        if (os.cpu_count() or 1) >= 2 and hasattr(os, "sched_setaffinity"):
            import multiprocessing as mp

            cpu = sorted(os.sched_getaffinity(0))[-1]
            args = ["run", str(SEED), "--no-plots", "--out", f"{tmp}/seed.h5"]
            quiet_w, busy_w = [], []
            for _ in range(R):                     # quiet and busy interleaved
                quiet_w.append(command(args)[0])
                p = mp.get_context("spawn").Process(target=spin, daemon=True)
                p.start()
                try:
                    os.sched_setaffinity(p.pid, {cpu})
                    time.sleep(0.2)
                    busy_w.append(command(args)[0])
                finally:
                    p.terminate()
                    p.join()
            quiet, busy = statistics.median(quiet_w), statistics.median(busy_w)
            print(f"\nseed run with a busy loop pinned to CPU {cpu}: {busy:.3f} s against "
                  f"{quiet:.3f} s without it (interleaved): {busy / quiet:.2f}x (target <= 1.5x)")

    print(f"\nload average at the end {load()}")
    print("\ntargets (issue 12):")
    checks = [
        ("seed integration >= 1e6 RK4 steps/s", r_int >= 1e6, f"{r_int:.3g}"),
        ("seed whole command < 1 s", res["seed_cmd"] < 1.0, f"{res['seed_cmd']:.3f} s"),
        ("sweep integration >= 1.6e7 case-steps/s on 2 cores", r2 >= 1.6e7, f"{r2:.3g}"),
        ("sweep integration >= 0.8 x 2 x scalar proxy", r2 >= 1.6 * r_proxy,
         f"{r2 / r_proxy:.2f} x proxy"),
        ("sweep whole command >= 1000 x solve_ivp loop", ivp_total / best >= 1000,
         f"{ivp_total / best:.0f}x"),
    ]
    if busy is not None:
        checks.append(("busy other core <= 1.5 x quiet", busy / quiet <= 1.5,
                       f"{busy / quiet:.2f}x"))
    for what, ok, val in checks:
        print(f"  {'met ' if ok else 'MISS'}  {what}: {val}")


if __name__ == "__main__":
    main()
