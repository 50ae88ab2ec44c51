"""Benchmark: the Fig. 2 arm through the chain engine (issues #3, #12).

Prints, each a median of repeats (the best in brackets) and every ratio measured in the same
run:

* one case, RK4 steps per second: the compiled whole integration
  (``flexsim.model.chain_numba.integrate``, what ``run_plant_batch`` runs) and the numpy path
  (``chain.rhs`` stepped by ``flexsim.rk4.integrate``, the fallback), at dt = 1 ms;
* the whole command ``flexsim run scenarios/fig2_arm.yaml --no-plots`` (15,000 steps at
  dt = 0.1 ms plus the rigid arm beside it, the log and the monitors), wall time, median of 3
  after one untimed warm-up run (the compiled kernels are then in numba's disk cache);
* a batch of 1000 cases (each its own θ_1 amplitude), case-steps per second, both paths;
* the cost per step against the number of modes per link (in-plane = out-of-plane = 1..10;
  the Fig. 2 arm with 3 + 3 modes per link has 15 coordinates), compiled path;
* the nonlinear chain (``flexsim.model.chain_nl``) on the Fig. 2 arm with the engine's
  defaults (clamped-loaded functions, exact kinematics, full kinetic energy, orientation
  constraints: the ``NL_SETS`` overrides), at the scenario's dt = 0.1 ms: one kernel
  evaluation [µs], one case RK4 steps per second (compiled ``chain_nl.integrate`` and
  ``NLChainPlant.dynamics`` stepped by ``rk4.integrate``), a batch of 1000 cases
  case-steps per second, and the whole ``flexsim run ... --no-plots`` command with those
  overrides;

and the machine's load average (``os.getloadavg``) before and after.

    python benchmarks/bench_chain.py [--batch 1000] [--steps 2000] [--repeats 5]
                                     [--no-nl] [--nl-only]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from flexsim.build import build
from flexsim.build_chain import JointInputs
from flexsim.controllers.profiles import Profile
from flexsim.model import chain_nl, chain_numba
from flexsim.model.chain import rhs
from flexsim.model.plant import NLChainPlant
from flexsim.rk4 import integrate
from flexsim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
FIG2 = ROOT / "scenarios" / "fig2_arm.yaml"
#: the nonlinear chain's defaults on the Fig. 2 arm (whatever the scenario file spells out)
NL_SETS = ["links.0.shape=clamped-loaded", "links.1.shape=clamped-loaded",
           "model.kinematics=exact", "model.kinetic_energy=full",
           "model.orientation_constraints=true"]


def times_of(fn, repeats: int) -> tuple[float, float]:
    """(median, best) wall time of ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times)


def batch_of(system, B: int):
    """B cases of the arm, case b with the θ_1 amplitude scaled by 0.5 .. 1.5."""
    x0 = np.repeat(system.x0, B, axis=0)
    scale = np.linspace(0.5, 1.5, B)
    profiles = []
    for j, p in enumerate(system.torque.profiles):
        A = np.repeat(p.A, B) * (scale if j == 1 else 1.0)
        profiles.append(Profile(p.kind, A, np.repeat(p.T, B)))
    return JointInputs(tuple(profiles)), x0


def kernel_rate(system, torque, x0, steps: int, repeats: int) -> tuple[float, float]:
    """RK4 steps per second (median, best) of the compiled whole integration (records every
    step)."""
    def run():
        chain_numba.integrate(system.model, torque, x0, system.dt, steps, 1)

    run()                                           # compile or load from the disk cache
    med, best = times_of(run, repeats)
    return steps / med, steps / best


def numpy_rate(system, torque, x0, steps: int, repeats: int) -> tuple[float, float]:
    """RK4 steps per second (median, best) of ``rhs`` stepped by ``rk4.integrate`` (the
    fallback path)."""
    f = rhs(system.model, torque)
    xT = np.ascontiguousarray(x0.T)

    def run():
        integrate(f, xT, system.dt, steps, 1)

    run()
    med, best = times_of(run, repeats)
    return steps / med, steps / best


def command_time(repeats: int, sets: tuple[str, ...] = ()) -> float:
    exe = shutil.which("flexsim")
    cmd = [exe] if exe else [sys.executable, "-m", "flexsim.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        argv = cmd + ["run", str(FIG2), "--no-plots", "--out", str(Path(tmp) / "fig2.h5")]
        for kv in sets:
            argv += ["--set", kv]

        def run():
            subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)

        run()                                       # warm-up: numba's cache, the OS's files
        return times_of(run, repeats)


def nl_section(args) -> None:
    """The nonlinear chain on the Fig. 2 arm (module docstring)."""
    s = build(load_scenario(FIG2, NL_SETS))
    m = s.nl
    plant = NLChainPlant(m)
    print(f"Fig. 2 arm, nonlinear chain (clamped-loaded, exact kinematics, orientation "
          f"constraints): {m.n} coordinates, {m.panels * m.points} nodes per link, "
          f"dt = {s.dt * 1e3:g} ms")
    rng = np.random.default_rng(0)
    Bk = 200
    y = np.ascontiguousarray(s.x0[:, :m.n] + 0.01 * rng.normal(size=(Bk, m.n)))
    yd = rng.normal(size=(Bk, m.n))
    T = np.zeros((Bk, m.n_joints))
    chain_nl.accelerations(m, y, yd, T)
    med, best = times_of(lambda: chain_nl.accelerations(m, y, yd, T), 5 * args.repeats)
    print(f"  one kernel evaluation (M, G, B and the solve; serial batch of {Bk}): "
          f"{med / Bk * 1e6:.2f} µs  ({best / Bk * 1e6:.2f})")
    one = s.x0[:1]

    def compiled(torque, x0, steps):
        def run():
            assert plant.integrate(torque, x0, s.dt, steps, 1) is not None
        return run

    def stepped(torque, x0, steps):
        f = plant.dynamics(torque)
        xT = np.ascontiguousarray(x0.T)
        return lambda: integrate(f, xT, s.dt, steps, 1)

    steps = args.steps
    rates = {}
    for name, mk, k in (("compiled", compiled, steps), ("python-stepped", stepped,
                                                         max(50, steps // 10))):
        fn = mk(s.torque, one, k)
        fn()                                        # compile or load from the disk cache
        med, best = times_of(fn, args.repeats)
        rates[name] = (k / med, k / best)
    print(f"  one case, compiled:        {rates['compiled'][0]:10.0f} RK4 steps/s  "
          f"({rates['compiled'][1]:.0f})   target 2000")
    print(f"  one case, python-stepped:  {rates['python-stepped'][0]:10.0f} RK4 steps/s  "
          f"({rates['python-stepped'][1]:.0f})   compiled / python "
          f"{rates['compiled'][0] / rates['python-stepped'][0]:.1f}x")
    B = args.batch
    torque, x0 = batch_of(s, B)
    nb = max(10, steps // 100)
    fn = compiled(torque, x0, nb)
    fn()
    med, best = times_of(fn, 3)
    par = "threads" if chain_nl.use_parallel(B) else "serial"
    print(f"  batch of {B} x {nb} steps, compiled ({par}): {nb * B / med:10.0f} case-steps/s  "
          f"({nb * B / best:.0f})   target 1e5")
    fn = stepped(torque, x0, max(2, nb // 5))
    fn()
    med_s, best_s = times_of(fn, 3)
    k = max(2, nb // 5)
    print(f"  batch of {B}, python-stepped:  {k * B / med_s:10.0f} case-steps/s  "
          f"({k * B / best_s:.0f})   ratio {nb * med_s / (k * med):.1f}x")
    if not args.no_command:
        tc = command_time(3, tuple(NL_SETS))
        sets = " ".join("--set " + v for v in NL_SETS)
        print(f"  flexsim run scenarios/fig2_arm.yaml --no-plots {sets}:\n"
              f"    {tc[0]:.2f} s wall (median of 3 after a warm-up; best {tc[1]:.2f} s)")


def load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.2f} {b:.2f} {c:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=2000, help="steps of the one-case kernel run")
    ap.add_argument("--repeats", type=int, default=11)
    ap.add_argument("--no-command", action="store_true", help="skip the whole-command timing")
    ap.add_argument("--no-modes", action="store_true", help="skip the modes-per-link table")
    ap.add_argument("--no-nl", action="store_true", help="skip the nonlinear-chain section")
    ap.add_argument("--nl-only", action="store_true", help="only the nonlinear-chain section")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, numba threads {numba.get_num_threads()}"
          f", {load()}")
    if args.nl_only:
        nl_section(args)
        print(f"  {load()}")
        return
    s = build(load_scenario(FIG2, ["simulation.dt=0.001"]))
    print(f"Fig. 2 arm, {s.model.n} coordinates, dt = 1 ms")
    one_k = kernel_rate(s, s.torque, s.x0, args.steps, args.repeats)
    one_n = numpy_rate(s, s.torque, s.x0, max(50, args.steps // 10), args.repeats)
    print("  (rates: median of repeats, best in brackets)")
    print(f"  one case, compiled:     {one_k[0]:10.0f} RK4 steps/s  ({one_k[1]:.0f})")
    print(f"  one case, numpy path:   {one_n[0]:10.0f} RK4 steps/s  ({one_n[1]:.0f})   "
          f"compiled / numpy {one_k[0] / one_n[0]:.1f}x")
    if not args.no_command:
        tc = command_time(3)
        print(f"  flexsim run scenarios/fig2_arm.yaml --no-plots: {tc[0]:.2f} s wall "
              f"(median of 3 after a warm-up; best {tc[1]:.2f} s)")
    B = args.batch
    torque, x0 = batch_of(s, B)
    nb = max(10, args.steps // 100)
    many_k = kernel_rate(s, torque, x0, nb, 3)
    many_n = numpy_rate(s, torque, x0, nb, 3)
    par = "threads" if chain_numba.use_parallel(B) else "serial"
    print(f"  batch of {B} x {nb} steps, compiled ({par}): {many_k[0] * B:10.0f} case-steps/s  "
          f"({many_k[1] * B:.0f})")
    print(f"  batch of {B}, numpy path:      {many_n[0] * B:10.0f} case-steps/s  "
          f"({many_n[1] * B:.0f})   ratio {many_k[0] / many_n[0]:.1f}x")
    if not args.no_modes:
        print("  cost per step vs modes per link (in-plane = out-of-plane), compiled:")
        print("    modes  coords   one case [ms/step]")
        for nm in (1, 2, 3, 4, 6, 8, 10):
            sets = [f"links.{j}.{k}={nm}" for j in (0, 1) for k in ("modes", "modes_out")]
            sm = build(load_scenario(FIG2, sets + ["simulation.dt=0.00001"]))
            r = kernel_rate(sm, sm.torque, sm.x0, max(50, args.steps // 4), args.repeats)[0]
            print(f"    {nm:5d}  {sm.model.n:6d}   {1e3 / r:8.4f}")
    if not args.no_nl:
        nl_section(args)
    print(f"  {load()}")


if __name__ == "__main__":
    main()
