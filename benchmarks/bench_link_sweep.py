"""Benchmark of issue 26, item 5 on the whole command: a seed sweep over link data on the
defaults (the one-link nonlinear chain), every case its own arm: ``--cases`` values of
``links.0.EI`` (700-800 N m²) times ``--lengths`` values of ``links.0.length`` (3.5-3.7 m), 1 s
each (1,000 RK4 steps), ``flexsim sweep`` with 2 workers, without (``--no-estimates``) and
with the error estimates (the default command).  Prints wall seconds and the command's own
plan and run phases (``--json``); with ``--against ROOT`` another checkout's beside it,
alternately, ``--rounds`` times (compare only what ran side by side: the host's speed
drifts).  The planning part alone, per case: ``benchmarks/bench_plan.py`` (link-defaults).

    python benchmarks/bench_link_sweep.py [--cases 5000] [--lengths 1] [--rounds 2]
                                          [--against /path/to/other/checkout]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULTS = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true"]


def sweep(root: Path, cases: int, lengths: int, estimates: bool) -> tuple[float, dict]:
    """(wall s, the command's --json report) of one sweep from a fresh folder, ``root``'s
    flexsim on PYTHONPATH."""
    with tempfile.TemporaryDirectory() as tmp:
        args = [sys.executable, "-m", "flexsim.cli", "sweep",
                str(root / "scenarios" / "seed_open_loop.yaml"), "--workers", "2",
                "--vary", f"links.0.EI=700:800:{cases // lengths}",
                "--set", "simulation.duration=1", "--no-plots", "--json", "--out",
                f"{tmp}/out", "--overwrite"]
        if lengths > 1:
            args += ["--vary", f"links.0.length=3.5:3.7:{lengths}"]
        for s in DEFAULTS:
            args += ["--set", s]
        if not estimates:
            args.append("--no-estimates")
        env = dict(os.environ, PYTHONPATH=str(root))
        t0 = time.perf_counter()
        out = subprocess.run(args, capture_output=True, text=True, check=True, cwd=tmp,
                             env=env).stdout
        return time.perf_counter() - t0, json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=5000)
    ap.add_argument("--lengths", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--against", default="", help="another checkout's root, run beside")
    args = ap.parse_args()
    roots = [("this", ROOT)] + ([("other", Path(args.against))] if args.against else [])
    print(f"load {os.getloadavg()[0]:.2f}; {args.cases} cases, EI x {args.lengths} lengths, "
          "1,000 steps each, 2 workers")
    for _, root in roots:            # untimed: each checkout's kernels in its numba cache
        sweep(root, 640, 1, False)
    for _ in range(args.rounds):
        for estimates in (False, True):
            for who, root in roots:
                wall, rep = sweep(root, args.cases, args.lengths, estimates)
                print(f"  {who:5s} {'with' if estimates else 'no':4s} estimates: {wall:6.2f} s "
                      f"(plan {rep['plan_s']:.2f} s, run {rep['run_s']:.2f} s)", flush=True)
    print(f"load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
