"""Benchmark of the compiled closed loop of sweeps (issue 26, item 6).

The Fig. 11 loop (``scenarios/closed_loop_fig11_modal3.yaml``: the paper's modal link, three
slope sensors, the pointwise-optimal law with its delay predicted) over its position weight.

* **The loop alone**, one process: a batch of ``--cases`` cases (gains along the batch axis, as
  a gain sweep batches them) integrated 1 s (1,000 RK4 steps, 500 samples) by the numpy driver
  (``run_chain_closed_loop``) and by the compiled loop (``flexsim.drivers.loop_compiled``),
  medians of ``--repeats`` (CPU time of this process: less sensitive to a loaded machine), and
  whether their records are bit-equal.
* **The whole command** (``--command``): ``flexsim sweep ... --vary
  controller.weights.position=log:1e4:1e6:N --no-plots`` with and without ``--no-estimates``,
  wall time and CPU time (the command and its worker processes: less sensitive to the
  load); the numpy driver's numbers come from the same command on a checkout without the
  compiled loop (``--before PATH``: its root, run with ``PYTHONPATH=PATH``), alternated with
  this one so that both see the same load.

Run:  python benchmarks/bench_loops.py [--cases 200] [--repeats 5]
      [--command 1000 --workers 2 --before /path/to/old/checkout]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIG11 = ROOT / "scenarios" / "closed_loop_fig11_modal3.yaml"


def load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.2f} {b:.2f} {c:.2f}"


def loop_alone(n: int, repeats: int) -> None:
    from flexsim.drivers import loop_compiled as LC
    from flexsim.drivers.closed_loop_chain import run_chain_closed_loop
    from flexsim.scenario import load_scenario
    from flexsim.sweep.kernel import _stacked_gains
    from flexsim.system import build_system

    loops = tuple(build_system(load_scenario(FIG11, [f"controller.weights.position={float(w)!r}"]))
                  .system for w in np.geomspace(1e4, 1e6, n))
    cl = _stacked_gains(loops)
    x0 = np.concatenate([c.plant_system.x0 for c in loops])
    t0 = time.perf_counter()
    got = LC.run_compiled_loop(cl, x0, cl.n_steps, cl.record_every)   # loads (or compiles)
    print(f"compiled loop: first call {time.perf_counter() - t0:.2f} s (numba's cache load)")
    out = {}
    for name, fn in (("numpy driver", run_chain_closed_loop), ("compiled", LC.run_compiled_loop)):
        ts = []
        for _ in range(repeats):
            c0 = time.process_time()
            res = fn(cl, x0, cl.n_steps, cl.record_every)
            ts.append(time.process_time() - c0)
        out[name] = res
        med = statistics.median(ts)
        print(f"{name:13s} {n} cases x {cl.n_steps} steps: {med:.3f} s median CPU "
              f"({n * cl.n_steps / med:.3g} case-steps/s, {1e6 * med / n:.0f} us per case)")
    same = all(np.array_equal(getattr(out["numpy driver"].traj, k), getattr(got.traj, k))
               for k in ("X", "torque"))
    print(f"records bit-equal: {same} (numpy's sums reproduced: {LC.sums_match_numpy()})")


def command(n: int, workers: int, before: str | None, repeats: int) -> None:
    trees = [("after", str(ROOT))] + ([("before", before)] if before else [])
    for r in range(repeats):
        for extra in ([], ["--no-estimates"]):
            for tag, root in (trees if r % 2 == 0 else trees[::-1]):
                with tempfile.TemporaryDirectory() as tmp:
                    args = ["python", "-m", "flexsim.cli", "sweep", str(FIG11), "--vary",
                            f"controller.weights.position=log:1e4:1e6:{n}", "--no-plots",
                            "--out", f"{tmp}/o", "--workers", str(workers), *extra]
                    env = dict(os.environ, PYTHONPATH=root)
                    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                    t0 = time.perf_counter()
                    subprocess.run(args, cwd=root, env=env, check=True,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                    wall = time.perf_counter() - t0
                    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
                what = " ".join(extra) or "(estimates)"
                print(f"{tag:6s} {n} cases, {workers} workers {what:16s} {wall:6.2f} s wall "
                      f"{cpu:6.2f} s CPU (the command and its workers)  ({load()})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--command", type=int, default=0, help="cases of the whole command")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--before", default=None, help="root of a checkout without the kernel")
    args = ap.parse_args()
    print(load())
    loop_alone(args.cases, args.repeats)
    if args.command:
        command(args.command, args.workers, args.before, max(1, args.repeats // 2))


if __name__ == "__main__":
    main()
