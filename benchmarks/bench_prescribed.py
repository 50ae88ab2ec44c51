"""Prescribed motion (issue 22): does the compiled single-link path pay?

One prescribed single link runs in one compiled call (``flexsim.model.prescribed_numba``: a
spin-up or one rest-to-rest law) or by the numpy loop on ``Plant.terms``
(``flexsim.drivers.prescribed_engines.prescribed_rhs``: ``plant_constrained``, the path of a
table of angles, of a batch and of the nonlinear chain).  Both integrate the same equations;
this prints the CPU time of each (best of ``--repeats``, warm) and the largest difference of
their records relative to the record's scale.  The exact engine's prescribed joint is timed
beside them: its run (``integrate_stages``: two ABA passes per stage) against RK4 on
``plant_constrained`` on its ``terms``, and, per state, its reduced solve where gravity acts
(``ExactPrescribedPlant.accelerations``) against ``plant_constrained``.

    python benchmarks/bench_prescribed.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
CASES = {
    "spin-up 4 rad/s, 4 modes, 20 s (4000 steps)": ("spinup_4_stiffening.yaml", []),
    "rest-to-rest versine, seed link, 3 s (3000 steps)": (
        "seed_open_loop.yaml", ["input={prescribe: rest-to-rest, profile: versine, "
                                "theta_final: 1.0, maneuver_time: 1.0}"]),
}


def best(f, repeats: int) -> tuple[float, object]:
    out, ts = f(), []
    for _ in range(repeats):
        t0 = time.process_time()
        out = f()
        ts.append(time.process_time() - t0)
    return min(ts), out


def link_paths(repeats: int) -> None:
    from flexsim.drivers.prescribed import build_prescribed, run_prescribed
    from flexsim.scenario import load_scenario

    for label, (name, sets) in CASES.items():
        ps = build_prescribed(load_scenario(SCEN / name, sets))
        s = ps.system

        def run(compiled):
            return lambda: run_prescribed(s.model, ps.motion, s.x0, s.dt, s.n_steps,
                                          s.record_every, compiled=compiled)

        tc, (a, _, _) = best(run(True), repeats)
        tn, (b, _, _) = best(run(False), max(1, repeats // 2))
        scale = np.maximum(np.abs(b.X).max(axis=0), 1e-300)
        diff = float((np.abs(a.X - b.X) / scale).max())
        print(f"{label}\n  compiled {tc * 1e3:8.2f} ms   numpy on Plant.terms {tn * 1e3:8.1f} ms"
              f"   ratio {tn / tc:6.0f}   max |diff| / scale {diff:.2g}", flush=True)


def exact_joint(repeats: int) -> None:
    from flexsim.build import build
    from flexsim.drivers.exact_run import ExactPrescribedPlant
    from flexsim.drivers.prescribed import plant_constrained
    from flexsim.drivers.simulate_chain import run_plant_batch
    from flexsim.inputs import eval_time
    from flexsim.rk4 import integrate
    from flexsim.scenario import load_scenario

    sc = load_scenario(SCEN / "spinup_4_stiffening.yaml",
                       ["model.engine=exact", "model.segments=8", "simulation.duration=1.0"])
    system = build(sc)
    plant = system.plant
    assert isinstance(plant, ExactPrescribedPlant)
    nv, motion = plant.model.nv, plant.motion

    def own():                      # production: ExactPlant.integrate -> integrate_stages
        return run_plant_batch(plant, system.torque, system.x0, system.dt, system.n_steps,
                               system.record_every).X[:, 0, :]

    def f(t, x, t_mid):             # the one constrained solve on Plant.terms, x (n, 1)
        qdd = np.ravel(motion(eval_time(t, t_mid))[2])[:1]
        ydd, T = plant_constrained(plant, x[:nv].T, x[nv:2 * nv].T, None, qdd)
        out = np.empty_like(x)
        out[:nv] = x[nv:2 * nv]
        out[nv:2 * nv] = ydd.T
        out[2 * nv] = T * x[nv + int(plant.model.actuated[0])]
        return out

    def on_terms():
        _, X, _ = integrate(f, np.ascontiguousarray(system.x0.T), system.dt, system.n_steps,
                            system.record_every)
        return X[:, :, 0]

    to, a = best(own, repeats)
    tt, b = best(on_terms, max(1, repeats // 2))
    scale = np.maximum(np.abs(a).max(axis=0), 1e-300)
    diff = float((np.abs(a - b) / scale).max())
    print(f"exact engine, spin-up, 8 segments ({nv} coordinates), 1 s ({system.n_steps} steps)\n"
          f"  own (integrate_stages, ABA) {to * 1e3:8.1f} ms   plant_constrained on terms "
          f"{tt * 1e3:8.1f} ms   ratio {tt / to:5.1f}   max |diff| / scale {diff:.2g}",
          flush=True)
    # the path where gravity acts (``ExactPrescribedPlant.dynamics``): its reduced solve per
    # state against plant_constrained on terms, at 64 states of the run
    from flexsim.model import exact

    idx = np.random.default_rng(0).choice(a.shape[0], size=min(64, a.shape[0]), replace=False)
    t = system.dt * system.record_every * idx
    qdd = np.ravel(motion(t)[2]) * np.ones(idx.size)
    work = exact.workspace(plant.model)

    def reduced():
        return [plant.accelerations(a[i, :nv], a[i, nv:2 * nv], float(q), work)
                for i, q in zip(idx, qdd)]

    tr, ra = best(reduced, repeats)
    tg, (A, T) = best(lambda: plant_constrained(plant, a[idx, :nv], a[idx, nv:2 * nv], None,
                                                qdd), repeats)
    Ar, Tr = np.array([x for x, _ in ra]), np.array([x for _, x in ra])
    print(f"  per state (the gravity path): own reduced solve {tr / idx.size * 1e6:6.1f} us, "
          f"plant_constrained {tg / idx.size * 1e6:6.1f} us; max rel. diff accelerations "
          f"{np.abs(Ar - A).max() / np.abs(Ar).max():.2g}, drive torque "
          f"{np.abs(Tr - T).max() / np.abs(Tr).max():.2g}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"load {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores; CPU time, best of "
          f"{args.repeats}")
    link_paths(args.repeats)
    exact_joint(args.repeats)


if __name__ == "__main__":
    main()
