"""Benchmark of issue 26 item 1 for the general chain: the lanes of the nonlinear chain
(``flexsim.model.chain_lanes.run_lanes``) beside its one-case kernel (``chain_nl._run``), on
the Fig. 2 arm on the defaults (exact kinematics, full kinetic energy, orientation
constraints; ``bench_chain.NL_SETS``), side by side in one process, medians (the best in
brackets) and the load average before and after:

* one case: RK4 steps per second of ``chain_nl.integrate`` (the one-case kernel: a single run
  never takes the lanes);
* a batch of ``--cases`` cases x ``--steps`` steps (each its own θ_1 amplitude,
  ``bench_chain.batch_of``): case-steps per second of the one-case kernel and of the lanes,
  with threads as ``integrate`` chooses them and on one thread (the per-core ratio); the two
  kernels' records are asserted equal bit for bit;
* ``--cold``: the first call of each kernel in a fresh process with a fresh
  ``NUMBA_CACHE_DIR`` (its compile): a single run (``_run``), then a 64-case batch in lanes;
* ``--against ROOT``: this checkout's kernels beside another checkout's (ROOT's
  ``chain_nl`` and ``chain_lanes`` loaded under other names into this process; the rest of
  flexsim is this checkout's, so ROOT must differ only in those two modules): one case
  (RK4 steps/s of ``integrate``, ``--steps`` x 10 steps) and a batch of ``--cases`` in
  lanes on one thread (case-steps/s), interleaved rounds, per CPU second and wall; the
  records of the two checkouts compared (bits, the largest relative difference);
* ``--sweep N``: the whole ``flexsim sweep`` of the arm on the defaults, N cases over the
  θ_1 amplitude (``--sweep-duration`` s each, ``--no-estimates --no-plots``), this checkout
  and, with ``--before ROOT``, another checkout (``PYTHONPATH=ROOT``) alternately.

    python benchmarks/bench_chain_lanes.py [--cases 1000] [--steps 100] [--repeats 3]
        [--cold] [--against /path/to/base] [--sweep 256 [--sweep-duration 0.1]
        [--before /path/to/base]]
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
from bench_chain import FIG2, NL_SETS, batch_of
from bench_defaults import load, times_of  # (run as a script: benchmarks/ is on the path)

from flexsim.build import build
from flexsim.model import chain_lanes, chain_nl
from flexsim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def rates(args) -> None:
    s = build(load_scenario(FIG2, NL_SETS))
    m = s.nl
    print(f"Fig. 2 arm on the defaults: n = {m.n}, {m.panels * m.points} nodes per link, "
          f"{chain_lanes.LANES} lanes, dt = {s.dt}")
    steps1 = 10 * args.steps

    def one():
        chain_nl.integrate(m, s.torque, s.x0, s.dt, steps1, 1)

    one()
    med, best = times_of(one, args.repeats)
    cm, cb = times_of(one, args.repeats, time.process_time)
    print(f"  one case ({steps1} steps): {steps1 / med:,.0f} RK4 steps/s ({steps1 / best:,.0f});"
          f" per CPU second {steps1 / cm:,.0f} ({steps1 / cb:,.0f})")
    torque, x0 = batch_of(s, args.cases)
    B, steps = args.cases, args.steps
    got = {}
    for par in (None, False):
        for name in ("one-case", "lanes"):
            off = name == "one-case"

            def run(off=off, par=par, name=name):
                keep = chain_lanes.MIN_CASES
                chain_lanes.MIN_CASES = 10 ** 9 if off else keep
                try:
                    got[name] = chain_nl.integrate(m, torque, x0, s.dt, steps, 1,
                                                   parallel=par)[1]
                finally:
                    chain_lanes.MIN_CASES = keep

            chain_lanes.COMPILE_PAYS = 0              # the bench: the lanes compiled at once
            run()
            med, best = times_of(run, args.repeats)
            label = "threads as integrate chooses" if par is None else "one thread"
            cpu = ""
            if par is False:
                cm, cb = times_of(run, args.repeats, time.process_time)
                cpu = f"; per CPU second {B * steps / cm:,.0f} ({B * steps / cb:,.0f})"
            print(f"  batch {B} x {steps}, {label}, {name}: {B * steps / med:,.0f} "
                  f"case-steps/s ({B * steps / best:,.0f}){cpu}", flush=True)
        assert np.array_equal(got["one-case"], got["lanes"]), "the lanes' bits differ"
    print("  records of the two kernels equal bit for bit")


COLD = """
import time, sys
sys.path.insert(0, {bench!r})
t0 = time.perf_counter()
from bench_chain import FIG2, NL_SETS, batch_of
from flexsim.build import build
from flexsim.model import chain_lanes, chain_nl
from flexsim.scenario import load_scenario
s = build(load_scenario(FIG2, NL_SETS))
t1 = time.perf_counter()
chain_nl.integrate(s.nl, s.torque, s.x0, s.dt, 10, 1)
t2 = time.perf_counter()
torque, x0 = batch_of(s, 64)
chain_lanes.COMPILE_PAYS = 0
chain_nl.integrate(s.nl, torque, x0, s.dt, 10, 1, parallel=False)
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def cold(args) -> None:
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
            code = COLD.format(bench=str(ROOT / "benchmarks"))
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                 text=True, check=True, cwd=ROOT)
            a, b, c = (float(v) for v in out.stdout.split())
            print(f"  cold: imports and build {a:.1f} s, first single run (compiles _run) "
                  f"{b:.1f} s, then first 64-case batch in lanes (compiles run_lanes) {c:.1f} s; "
                  f"{load()}", flush=True)


def _load_as(name: str, path: Path):
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod          # (numba's cache pickles the module's name)
    spec.loader.exec_module(mod)
    return mod


def against(args) -> None:
    from flexsim.model.chain_numba import run_compiled

    root = Path(args.against)
    other = {"nl": _load_as("base_chain_nl", root / "flexsim/model/chain_nl.py"),
             "lanes": _load_as("base_chain_lanes", root / "flexsim/model/chain_lanes.py")}
    s = build(load_scenario(FIG2, NL_SETS))
    m = s.nl
    torque, x0 = batch_of(s, args.cases)
    steps1, steps = 10 * args.steps, args.steps

    def one(mod):
        return lambda: mod.integrate(m, s.torque, s.x0, s.dt, steps1, 1)

    def lanes(kern):
        return lambda: run_compiled(kern, torque, x0, m.n, m.n_joints, s.dt, steps, 1, False,
                                    chain_nl.use_parallel,
                                    lambda B: (chain_nl._scal(m), chain_nl._constants(m)),
                                    packed=True, align=chain_lanes.LANES)

    fns = {"one case, other": (one(other["nl"]), steps1), "one case, this": (one(chain_nl), steps1),
           "lanes, other": (lanes(other["lanes"].run_lanes), args.cases * steps),
           "lanes, this": (lanes(chain_lanes.run_lanes), args.cases * steps)}
    got = {k: f() for k, (f, _) in fns.items()}          # compile or load
    for a, b in (("one case, other", "one case, this"), ("lanes, other", "lanes, this")):
        xa, xb = got[a][1], got[b][1]
        rel = float(np.max(np.abs(xa - xb)) / np.max(np.abs(xa)))
        print(f"  {b} vs other: records equal bit for bit {np.array_equal(xa, xb)}, "
              f"largest difference {rel:.1e} of the largest state")
    print(f"  other = {root}; {load()}", flush=True)
    cpu = {k: [] for k in fns}
    wall = {k: [] for k in fns}
    for _ in range(args.repeats):
        for k, (f, work) in fns.items():
            t0, c0 = time.perf_counter(), time.process_time()
            f()
            wall[k].append(work / (time.perf_counter() - t0))
            cpu[k].append(work / (time.process_time() - c0))
    for k in fns:
        unit = "RK4 steps/s" if k.startswith("one") else f"case-steps/s ({args.cases} cases)"
        print(f"  {k:16s} {statistics.median(wall[k]):9,.0f} wall (best {max(wall[k]):9,.0f}),"
              f" {statistics.median(cpu[k]):9,.0f} per CPU second  {unit}")
    for k in ("one case", "lanes"):
        r = statistics.median(cpu[f"{k}, this"]) / statistics.median(cpu[f"{k}, other"])
        print(f"  {k}: this / other = {r:.2f} (per CPU second, medians)")


def sweep(args) -> None:
    sets = [f"--set={kv}" for kv in NL_SETS + [f"simulation.duration={args.sweep_duration}"]]
    roots = [("this checkout", str(ROOT))]
    if args.before:
        roots.append(("before", args.before))
    res = {name: [] for name, _ in roots}
    for r in range(args.repeats + 1):                 # the first round: warm-up (caches)
        for name, root in roots:
            with tempfile.TemporaryDirectory() as tmp:
                argv = [sys.executable, "-m", "flexsim.cli", "sweep", str(FIG2), "--vary",
                        f"input.1.amplitude=4:12:{args.sweep}", *sets, "--no-estimates",
                        "--no-plots", "--json", "--out", str(Path(tmp) / "sw"), "--workers",
                        str(args.workers)]
                env = dict(os.environ, PYTHONPATH=root)
                t0 = time.perf_counter()
                out = subprocess.run(argv, env=env, capture_output=True, text=True, check=True,
                                     cwd=root)
                wall = time.perf_counter() - t0
                info = json.loads(out.stdout)
                if r:
                    res[name].append((wall, info["run_s"]))
                print(f"  sweep {args.sweep} cases x {info['case_steps'] // args.sweep} steps, "
                      f"{name}{' (warm-up)' if not r else ''}: whole command {wall:.1f} s, "
                      f"run phase {info['run_s']:.1f} s; {load()}", flush=True)
    for name, v in res.items():
        print(f"  sweep, {name}: median whole command {statistics.median(w for w, _ in v):.1f} s,"
              f" run phase {statistics.median(r for _, r in v):.1f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cold", action="store_true")
    ap.add_argument("--sweep", type=int, default=0)
    ap.add_argument("--sweep-duration", type=float, default=0.1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--before", default="")
    ap.add_argument("--against", default="")
    ap.add_argument("--no-rates", action="store_true")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, {load()}")
    if not args.no_rates:
        rates(args)
    if args.against:
        against(args)
    if args.cold:
        cold(args)
    if args.sweep:
        sweep(args)
    print(load())


if __name__ == "__main__":
    main()
