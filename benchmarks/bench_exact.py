"""Benchmark: the exact engine (flexsim.model.exact) — cost and accuracy against N and links.

Target (issue 11): seed link, θ_f = 1 rad, T = 2 s, 4 s simulated, θ(T) converged to 1e-5 rad
in at most 1 s on this machine.  Prints (medians of repeats):

1. the target: Richardson from N and 2N, total wall time (model build + both runs + outputs);
2. θ(T), its error and the wall time against N (RK4 step dt = min(4 ms, 2.5/ω_max) on the
   2-s grid), and the Richardson pairs (N, 2N) with their true and estimated errors;
3. the cost of one right-hand side and of one RK4 step against the number of links (planar
   and 3-D), and Pinocchio's ABA alone for comparison;
4. the same run through ``flexsim.rk4.integrate`` + ``make_rhs`` (the generic driver path).

The reference θ(T) = 1.0014371 rad is the Richardson value from N = 32 and 64 (dt = 1/16 ms;
the (16, 32) pair gives 1.00143712, (32, 64) 1.00143711); ``--reference`` recomputes it
(about a minute).

    python benchmarks/bench_exact.py [--repeats 5] [--reference]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from flexsim.model import exact as ex
from flexsim.rk4 import integrate as rk4_integrate
from flexsim.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # tests.oracles
from tests.oracles.exact_rk4 import integrate, make_rhs  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "scenarios" / "seed_open_loop.yaml"
THETA_REF = 1.0014371
THETA_F, T_MAN, DURATION = 1.0, 2.0, 4.0


def median_time(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def seed_torque(spec):
    lk = spec.links[0]
    A = 2 * np.pi * (lk.mass_per_length * lk.length**3 / 3) * THETA_F / T_MAN**2
    w = 2 * np.pi / T_MAN

    def torque(t, t_mid):
        return (A * math.sin(w * t),) if t_mid < T_MAN else (0.0,)

    return torque


def step_for(model, cap: float = 4e-3, limit: float = 2.5) -> float:
    """Largest dt ≤ cap with dt·ω_max ≤ limit and T a whole number of steps."""
    n = max(math.ceil(T_MAN / cap - 1e-9), math.ceil(T_MAN * ex.max_frequency(model) / limit))
    return T_MAN / n


def theta_T(spec, N: int, dt: float | None = None) -> tuple[float, float, int]:
    """Build, run 4 s, return θ(T), dt and the number of steps."""
    mo = ex.exact_model(spec, segments=N)
    dt = step_for(mo) if dt is None else dt
    n = round(DURATION / dt)
    every = round(T_MAN / dt)
    _, X = integrate(mo, seed_torque(spec), ex.initial_state(mo, spec), dt, n,
                        record_every=every)
    return float(ex.frame_angles(mo, X[1:2, :mo.nv])[0][0, 0]), dt, n


def chain_spec(n_links: int, out_of_plane: bool):
    """n_links copies of the seed link cut to 3.657/n_links m (same total length)."""
    spec = load_scenario(SEED).spec
    lk = spec.links[0].model_copy(update={"length": spec.links[0].length / n_links})
    if out_of_plane:
        lk = lk.model_copy(update={"EI_out": lk.EI})
    ini = spec.initial.model_copy(update={"theta": [0.0] * n_links,
                                          "theta_dot": [0.0] * n_links})
    return spec.model_copy(update={"links": [lk] * n_links, "initial": ini})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--reference", action="store_true", help="recompute θ_ref (N = 32, 64)")
    args = ap.parse_args()
    spec = load_scenario(SEED).spec
    ref = THETA_REF
    if args.reference:
        a = theta_T(spec, 32, T_MAN / 32000)[0]
        b = theta_T(spec, 64, T_MAN / 32000)[0]
        ref = float(ex.richardson(a, b))
        print(f"reference: N=32 {a:.9f}  N=64 {b:.9f}  Richardson {ref:.9f}")

    print("1. target: seed link, θ_f = 1 rad, T = 2 s, 4 s simulated, θ(T) to 1e-5 rad")
    for N in (4, 6, 8):
        def both(N=N):
            return theta_T(spec, N), theta_T(spec, 2 * N)
        t, ((a, dta, na), (b, dtb, nb)) = median_time(both, args.repeats)
        r = float(ex.richardson(a, b))
        print(f"   Richardson N={N:2d},{2 * N:2d} (dt {dta * 1e3:.2f}/{dtb * 1e3:.2f} ms, "
              f"{na}+{nb} steps): θ(T) = {r:.7f}, error {r - ref:+.1e} "
              f"(estimate {float(ex.richardson_error(a, b)):.1e}), wall {t:.3f} s")

    print("2. against N (one run each; dt = min(4 ms, 2.5/ω_max) on the 2-s grid)")
    print("    N   nv  ω_max[rad/s]  dt[ms]  steps  wall[s]  µs/step  θ(T)         error")
    vals = {}
    for N in (4, 8, 16, 32, 64):
        reps = args.repeats if N <= 16 else 1
        t, (th, dt, n) = median_time(lambda N=N: theta_T(spec, N), reps)
        mo = ex.exact_model(spec, segments=N)
        vals[N] = (th, t)
        print(f"   {N:3d} {mo.nv:4d} {ex.max_frequency(mo):12.0f} {dt * 1e3:7.3f} {n:6d} "
              f"{t:8.3f} {t / n * 1e6:8.1f}  {th:.9f} {th - ref:+.2e}")
    print("   pairs (N, 2N): Richardson value, true error, estimated error of 2N, wall (sum)")
    Ns = sorted(vals)
    for a, b in zip(Ns, Ns[1:]):
        r = float(ex.richardson(vals[a][0], vals[b][0]))
        est = float(ex.richardson_error(vals[a][0], vals[b][0]))
        print(f"   ({a:2d},{b:2d}) {r:.9f} {r - ref:+.2e}  est {est:.2e}  "
              f"{vals[a][1] + vals[b][1]:.3f} s")
    orders = [math.log2(abs(vals[a][0] - vals[b][0]) / abs(vals[b][0] - vals[c][0]))
              for a, b, c in zip(Ns, Ns[1:], Ns[2:])]
    print("   observed order:", ", ".join(f"{o:.2f}" for o in orders))

    print("3. cost against the number of links (N = 8 per link; seed link cut in l pieces)")
    print("   links  3-D   nv  rhs[µs]  aba[µs]  RK4 step[µs]")
    for out_of_plane in (False, True):
        for nl in (1, 2, 3, 4, 6):
            sp = chain_spec(nl, out_of_plane)
            mo = ex.exact_model(sp, segments=8)
            x = ex.initial_state(mo, sp)
            x[mo.nv:] = 0.1
            tau = np.zeros(ex.n_joints(mo))
            w = ex.workspace(mo)
            reps = 2000
            t_rhs, _ = median_time(lambda mo=mo, x=x, tau=tau, w=w: [
                ex.rhs(mo, 0.0, x, tau, w) for _ in range(reps)], 3)
            q, v = x[:mo.nv].copy(), x[mo.nv:].copy()
            t_aba, _ = median_time(lambda mo=mo, w=w, q=q, v=v: [
                pin.aba(mo.pin_model, w.data, q, v, w.f, pin.Convention.WORLD)
                for _ in range(reps)], 3)
            zero = tuple(tau)
            t_rk, _ = median_time(lambda mo=mo, x=x, zero=zero: integrate(
                mo, lambda t, tm: zero, x, 1e-5, 500), 3)
            print(f"   {nl:5d} {'yes' if out_of_plane else ' no'} {mo.nv:4d} "
                  f"{t_rhs / reps * 1e6:8.1f} {t_aba / reps * 1e6:8.1f} {t_rk / 500 * 1e6:10.1f}")

    print("4. generic driver path: flexsim.rk4.integrate + make_rhs (N = 8, dt = 4 ms)")
    mo = ex.exact_model(spec, segments=8)
    x0 = ex.initial_state(mo, spec)[:, None].copy()
    tq = seed_torque(spec)
    f = make_rhs(mo, lambda t, tm: np.array(tq(t, tm)))
    t_gen, (_, X, _) = median_time(lambda: rk4_integrate(f, x0, 4e-3, 1000, 500), args.repeats)
    t_lean, _ = median_time(lambda: integrate(mo, tq, x0[:, 0], 4e-3, 1000, record_every=500),
                            args.repeats)
    th = ex.frame_angles(mo, X[1:2, :mo.nv, 0])[0][0, 0]
    print(f"   flexsim.rk4: {t_gen:.3f} s, integrate_stages: {t_lean:.3f} s (θ(T) = {th:.9f})")


if __name__ == "__main__":
    main()
