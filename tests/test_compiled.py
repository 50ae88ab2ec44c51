"""The compiled single-link integration (flexsim.model.single_link_numba) against the numpy path
(single_link.rhs stepped by flexsim.rk4): the same records and metrics to 1e-12 relative on
every kind of input, the same bits per case whatever its batch or kernel, the same divergence
handling, the environment switch, the on-disk cache, and a start-up that imports only what a
command uses."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from flexsim.build import build  # noqa: E402
from flexsim.controllers.profiles import NoInput, Profile, TableProfile  # noqa: E402
from flexsim.drivers.simulate import run_batch  # noqa: E402
from flexsim.model import single_link_numba as K  # noqa: E402
from flexsim.model.single_link import single_link_model  # noqa: E402
from flexsim.scenario import load_scenario  # noqa: E402
from flexsim.sweep import load_sweep, make_batches, plan_cases, run_single_task  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "scenarios" / "seed_open_loop.yaml"
RTOL = 1e-12


def system(*sets: str, path: Path = SEED):
    return build(load_scenario(path, ["simulation.duration=0.6", "input.maneuver_time=0.5",
                                      *sets]))


def rel_dev(a: np.ndarray, b: np.ndarray) -> float:
    """max |a − b| per state component over its largest |b| (records (R, B, n) or (R, B))."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axes = tuple(range(b.ndim - 1)) if b.ndim == 3 else None
    scale = np.maximum(np.max(np.abs(b), axis=axes), 1e-300)
    return float(np.max(np.abs(a - b) / scale))


def both(model, torque, x0, dt, n_steps, re=1):
    c = run_batch(model, torque, x0, dt, n_steps, re, compiled=True)
    p = run_batch(model, torque, x0, dt, n_steps, re, compiled=False)
    assert c.n_done == p.n_done and c.X.shape == p.X.shape
    np.testing.assert_array_equal(c.t, p.t)
    return c, p


TABLE = TableProfile(np.array([0.0, 0.1, 0.25, 0.25, 0.4, 0.5]),
                     np.array([0.0, 80.0, 120.0, -60.0, -90.0, 0.0]))
CASES = {
    "seed": ((), None, 1),
    "clamped-free f coupling": (("links.0.shape=clamped-free", "simulation.duration=0.15",
                                 "input.theta_final=0.05"), None, 1),
    "linear model": (("model.stiffening=false",), None, 1),
    "conventional": (("model.stiffening=false", "model.softening=true"), None, 1),
    "bang-bang on the grid": (("input.profile=bang-bang", "input.maneuver_time=0.5",
                               "input.theta_final=0.5"), None, 1),
    "versine": (("input.profile=versine", "input.maneuver_time=0.5", "input.theta_final=0.5"),
                None, 3),
    "table": ((), TABLE, 1),
    "free motion": (("input=null", "initial.theta_dot=[1.5]",
                     "initial.modal_dot=[0.8, -0.5, 0.3]"), None, 1),
    "rigid": (("links.0.modes=0",), None, 1),
    "1 mode": (("links.0.modes=1",), None, 7),
    "5 modes": (("links.0.modes=5", "simulation.dt=0.0005"), None, 1),
    "8 modes": (("links.0.modes=8", "simulation.dt=0.0002", "simulation.duration=0.2"),
                None, 1),
}


def per_case(model, torque, x0):
    """The same link twice as per-case constants: numpy then sums Q u in mode order (as the
    kernel does) instead of handing the shared-link product to BLAS."""
    names = ("length", "I1", "m", "k", "h", "f", "dphi0", "phi_tip", "G_tip", "S", "m_inv",
             "g", "c")
    m2 = replace(model, **{k: np.concatenate([getattr(model, k)] * 2) for k in names})
    if isinstance(torque, Profile):
        tq = Profile(torque.kind, np.repeat(torque.A, 2), np.repeat(torque.T, 2))
    else:
        tq = replace(torque, batch=2)
    return m2, tq, np.repeat(x0, 2, axis=0)


#: the measured deviations, for the record (``python -m pytest -s`` prints them)
DEVIATIONS: dict[str, tuple[float, float]] = {}


@pytest.mark.parametrize("name", list(CASES))
def test_equals_numpy_path(name):
    sets, torque, re = CASES[name]
    s = system(*sets)
    tq = s.torque if torque is None else torque
    c, p = both(s.model, tq, s.x0, s.dt, s.n_steps, re)
    assert c.n_done == s.n_steps
    m2, tq2, x2 = per_case(s.model, tq, s.x0)
    p2 = run_batch(m2, tq2, x2, s.dt, s.n_steps, re, compiled=False)
    dev, dev2 = rel_dev(c.X, p.X), rel_dev(c.X, p2.X[:, :1])
    DEVIATIONS[name] = (dev, dev2)
    print(f"{name}: {dev:.2e} against the numpy path, {dev2:.2e} with per-case constants")
    assert dev2 <= RTOL
    assert rel_dev(c.torque[:, :1], p.torque[:, :1]) <= RTOL
    if name == "clamped-free f coupling":
        # I₁ − f·m⁻¹f is 1/700 of I₁ here: numpy's own two summation orders (BLAS for a shared
        # link, mode order per case) differ by 1e-12 to 1e-11 relative, as the BLAS build sums
        # (7.7e-13 and ~1e-11 on two installs), so the shared-link path is held to 1e-10
        assert np.abs(s.model.f).max() > 1.0
        assert dev <= 1e-10
    else:
        assert dev <= RTOL


def test_table_interpolation_is_numpys():
    ts = np.concatenate([np.linspace(-0.05, 0.6, 131), TABLE.time, [0.25 - 1e-17, 0.5 + 1e-16]])
    from flexsim.model.profiles_numba import interp

    n = TABLE.time.size
    mine = np.array([interp(t, TABLE.time, TABLE.torque, 0, n) for t in ts])
    np.testing.assert_array_equal(mine, [TABLE(t, t)[0] for t in ts])


def test_per_case_links_and_profiles_in_one_batch():
    cases = [system(f"links.0.EI={ei}", f"input.maneuver_time={T}")
             for ei, T in ((756.65, 0.5), (500.0, 0.45), (900.0, 0.55))]
    model = single_link_model([c.integrals for c in cases], [3.657] * 3)
    prof = Profile("sine", np.concatenate([c.torque.A for c in cases]),
                   np.concatenate([c.torque.T for c in cases]))
    x0 = np.concatenate([c.x0 for c in cases])
    c, p = both(model, prof, x0, 1e-3, 600)
    assert rel_dev(c.X, p.X) <= RTOL
    for j, s in enumerate(cases):        # each case alone: the same bits
        one = run_batch(s.model, s.torque, s.x0, s.dt, 600, compiled=True)
        np.testing.assert_array_equal(one.X[:, 0], c.X[:, j])


def test_serial_and_parallel_kernels_give_the_same_bits():
    s = system("simulation.duration=0.3")
    B = K.PARALLEL_MIN_CASES + 6
    T = np.linspace(0.25, 0.35, B)
    prof = Profile("sine", s.torque.A[0] * np.linspace(0.5, 1.5, B), T)
    x0 = np.repeat(s.x0, B, axis=0)
    args = (s.model, prof, x0, s.dt, s.n_steps, 5)
    ser = K.integrate(*args, isolate=True, parallel=False)
    par = K.integrate(*args, isolate=True, parallel=True)
    for f in ("X", "tau", "x_final", "done", "bad", "max_w", "max_tau"):
        np.testing.assert_array_equal(getattr(ser, f), getattr(par, f), err_msg=f)
    j = 17
    one = K.integrate(s.model, Profile("sine", prof.A[j:j + 1], T[j:j + 1]), s.x0, s.dt,
                      s.n_steps, 5, isolate=True)
    np.testing.assert_array_equal(one.X[:, 0], ser.X[:, j])
    assert not K.use_parallel(1) and not K.use_parallel(K.PARALLEL_MIN_CASES - 1)
    # the threaded run is chunks of cases of the one serial compile, each on its own thread
    from flexsim.model import kernel_policy

    assert kernel_policy.chunks(B, False) == [0, B]
    bounds = kernel_policy.chunks(B, True)
    assert bounds[0] == 0 and bounds[-1] == B and len(bounds) == min(numba.get_num_threads(),
                                                                       B) + 1
    # chunks of whole blocks of cases for the block kernel: 2500 cases on 2 threads
    assert kernel_policy.chunks(2500, False, 64) == [0, 2500]
    if numba.get_num_threads() == 2:
        assert kernel_policy.chunks(2500, True, 64) == [0, 1280, 2500]
        assert kernel_policy.chunks(70, True, 64) == [0, 64, 70]
        assert kernel_policy.chunks(40, True, 64) == [0, 40, 40]
    assert len(K._run_blocks.signatures) == 1 and K._run_blocks.targetoptions.get("nogil")


def _one(prof, j: int):
    """Case j of a batch torque, alone."""
    if isinstance(prof, Profile):
        return Profile(prof.kind, prof.A[j:j + 1], prof.T[j:j + 1])
    return prof


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("kind, isolate, sets", [
    ("sine", True, ()), ("sine", False, ()), ("bang-bang", True, ()), ("versine", False, ()),
    ("table", True, ()), ("none", False, ()),
    ("sine", True, ("links.0.modes=0",)),
    ("sine", True, ("links.0.modes=8", "simulation.dt=0.0002", "simulation.duration=0.2")),
    ("sine", True, ("links.0.shape=clamped-free", "simulation.duration=0.15")),
    ("sine", True, ("model.stiffening=false", "model.softening=true")),
])
def test_blocks_of_cases_give_each_case_its_own_bits(kind, isolate, sets):
    """A shared link runs in blocks of ``LANES`` cases side by side (SIMD over cases): every
    record of every case equals that case integrated alone (one case: the one-case loop), for
    every kind of input, with cases that overturn inside a block (sine: isolated and zeroed,
    or — without ``isolate`` — the block handed back to the one-case loop) and a tail after
    the last whole block."""
    s = system("simulation.duration=0.6", *sets)
    B = 2 * K.LANES + 3
    T = np.linspace(0.12, 0.6, B)             # the short sine manoeuvres overturn the link
    x0 = np.repeat(s.x0, B, axis=0)
    n = s.model.n_modes + 1
    x0[:, n] = np.linspace(-0.5, 0.5, B)      # and every case starts at its own rate
    if kind == "table":
        prof = TABLE
    elif kind == "none":
        prof = NoInput()
    else:
        prof = Profile(kind, s.torque.A[0] * np.linspace(0.7, 1.3, B), T)
    i_T = np.arange(B) % 7
    many = K.integrate(s.model, prof, x0, s.dt, s.n_steps, 3, isolate=isolate, i_T=i_T,
                       parallel=False)
    if kind == "sine" and not sets:
        assert many.bad.any() and not many.bad.all()
    for j in range(B):
        one = K.integrate(s.model, _one(prof, j), x0[j:j + 1], s.dt, s.n_steps, 3,
                          isolate=isolate, i_T=i_T[j:j + 1])
        for f in ("x_final", "done", "bad", "max_w", "max_tau", "theta_T", "work_T"):
            np.testing.assert_array_equal(getattr(one, f)[0], getattr(many, f)[j],
                                          err_msg=f"{f}, case {j}")
        r = one.done[0] // 3 + 1 if not isolate and one.bad[0] else one.X.shape[0]
        np.testing.assert_array_equal(one.X[:r, 0], many.X[:r, j], err_msg=f"X, case {j}")
        np.testing.assert_array_equal(one.tau[:r, 0], many.tau[:r, j])


def test_blocks_of_per_case_links_give_each_case_its_own_bits():
    """Blocks of cases that each have their own link (a sweep over EI): the constants are
    copied per lane; every case equals itself integrated alone on its own link."""
    eis = (756.65, 500.0, 900.0)
    cases = [system(f"links.0.EI={ei}", "simulation.duration=0.4") for ei in eis]
    B = 2 * K.LANES + 5
    pick = [j % len(eis) for j in range(B)]
    model = single_link_model([cases[c].integrals for c in pick], [3.657] * B)
    T = np.linspace(0.3, 0.5, B)
    prof = Profile("sine", cases[0].torque.A[0] * np.linspace(0.6, 1.4, B), T)
    x0 = np.repeat(cases[0].x0, B, axis=0)
    s = cases[0]
    many = K.integrate(model, prof, x0, s.dt, s.n_steps, 4, isolate=True, parallel=False)
    for j in range(B):
        one = K.integrate(cases[pick[j]].model, Profile("sine", prof.A[j:j + 1], T[j:j + 1]),
                          x0[j:j + 1], s.dt, s.n_steps, 4, isolate=True)
        np.testing.assert_array_equal(one.X[:, 0], many.X[:, j], err_msg=f"case {j}")
        for f in ("x_final", "done", "bad", "max_w", "max_tau"):
            np.testing.assert_array_equal(getattr(one, f)[0], getattr(many, f)[j])
    wrong = K.integrate(cases[0].model, Profile("sine", prof.A[1:2], T[1:2]), x0[1:2], s.dt,
                        s.n_steps, 4, isolate=True)          # case 1 on link 0's constants
    assert not np.array_equal(wrong.X[:, 0], many.X[:, 1])  # the links do differ


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_divergence_stops_where_the_numpy_path_stops():
    s = system("input.maneuver_time=0.2", "simulation.duration=1.0")   # overturns
    c, p = both(s.model, s.torque, s.x0, s.dt, s.n_steps, 1)
    assert c.n_done < s.n_steps and c.n_done % 50 == 0
    fin = np.isfinite(p.X)
    np.testing.assert_array_equal(np.isfinite(c.X), fin)
    assert rel_dev(c.X[:10], p.X[:10]) <= RTOL


def metrics_close(c: dict, p: dict, rtol: float) -> None:
    assert c.keys() == p.keys()
    np.testing.assert_array_equal(c["diverged"], p["diverged"])
    np.testing.assert_array_equal(c["diverged_at_s"], p["diverged_at_s"])
    for k in c:
        a, r = np.asarray(c[k], float), np.asarray(p[k], float)
        np.testing.assert_array_equal(np.isnan(a), np.isnan(r), err_msg=k)
        ok = ~np.isnan(r)
        if ok.any():
            assert rel_dev(a[ok], r[ok]) <= rtol, (k, rel_dev(a[ok], r[ok]))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_sweep_batch_metrics_equal_numpy_path_with_isolated_divergence():
    sw = load_sweep(SEED, ["input.maneuver_time=0.2,0.8,1.0", "input.profile=sine,bang-bang"],
                    ["simulation.duration=1.0"])
    batches = make_batches(plan_cases(sw), 64)
    assert len(batches) == 2
    for b in batches:
        c = run_single_task(b, compiled=True).metrics
        metrics_close(c, run_single_task(b, compiled=False).metrics, RTOL)
        names = ("length", "I1", "m", "k", "h", "f", "dphi0", "phi_tip", "G_tip", "S", "m_inv",
                 "g", "c")
        m = b.model            # one link for the batch: numpy's BLAS product; per case: none
        pc = replace(b, model=replace(m, **{k: np.repeat(getattr(m, k), b.size, axis=0)
                                            for k in names}))
        metrics_close(c, run_single_task(pc, compiled=False).metrics, 0.0)
        assert c["diverged"][0] and not c["diverged"][1:].any()


def test_a_torque_the_kernel_does_not_evaluate_takes_the_numpy_path():
    """A Python torque (a callable): the default takes the numpy path (the same bits as
    ``compiled=False``), ``compiled=True`` refuses it."""
    s = system("simulation.duration=0.05")

    def lam(t, tm):
        return np.full(1, 50.0) * np.sin(t)

    assert not K.supports(lam)
    np.testing.assert_array_equal(run_batch(s.model, lam, s.x0, s.dt, s.n_steps).X,
                                  run_batch(s.model, lam, s.x0, s.dt, s.n_steps,
                                            compiled=False).X)
    with pytest.raises(TypeError, match="does not evaluate"):
        run_batch(s.model, lam, s.x0, s.dt, s.n_steps, compiled=True)


def _python(code: str, cwd: Path) -> str:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       cwd=cwd, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_second_process_loads_the_kernel_from_the_disk_cache(tmp_path):
    s = system("simulation.duration=0.05")
    run_batch(s.model, s.torque, s.x0, s.dt, s.n_steps, compiled=True)   # compiled or loaded
    out = _python(
        "from flexsim.build import build\nfrom flexsim.scenario import load_scenario\n"
        "from flexsim.drivers.simulate import run_batch\n"
        "from flexsim.sweep import run_single_task\n"
        "from flexsim.sweep import load_sweep, make_batches, plan_cases\n"
        f"s = build(load_scenario({str(SEED)!r}, ['simulation.duration=0.05']))\n"
        "run_batch(s.model, s.torque, s.x0, s.dt, s.n_steps, compiled=True)\n"
        f"sw = load_sweep({str(SEED)!r}, ['input.maneuver_time=0.5,0.6'],"
        " ['simulation.duration=0.05'])\n"
        "run_single_task(make_batches(plan_cases(sw), 8)[0], compiled=True)\n"
        "from flexsim.model import single_link_numba as K\n"
        "st = K._run.stats\n"
        "print(sum(st.cache_hits.values()), sum(st.cache_misses.values()),"
        " len(K._run.signatures))\n", tmp_path)
    hits, misses, n_sigs = map(int, out.split())
    assert hits >= 1 and misses == 0
    assert n_sigs == 1           # warm-up, runs and sweep batches: one signature, one cache entry


#: what a command must not load unless it uses it (a single link needs no chain engine; scipy
#: comes with numba's start, which imports scipy.linalg's BLAS)
HEAVY = ("matplotlib", "dask", "pinocchio", "numba", "scipy", "flexsim.model.chain")


@pytest.mark.parametrize("argv, allowed", [
    (["--help"], ()),
    (["run", str(SEED), "--set", "simulation.duration=0.05", "--no-plots", "--out", "r.h5"],
     ("numba", "scipy")),
])
def test_start_up_imports_only_what_the_command_uses(tmp_path, argv, allowed):
    out = _python(
        "import atexit, sys\n"
        "def report():\n"
        f"    print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
        "    k = sys.modules.get('flexsim.model.single_link_numba')\n"
        "    p = sys.modules.get('flexsim.model.kernel_policy')\n"
        "    print(p is not None and len(p._POOL))\n"
        "atexit.register(report)\n"
        f"sys.argv = ['flexsim', *{argv!r}]\n"
        "from flexsim.cli import main\nmain()\n", tmp_path)
    heavy, parallel = out.strip().splitlines()[-2:]
    assert heavy == str(sorted(allowed))
    assert parallel in ("False", "0")          # a single run never starts the threads


def test_not_cached_tells_a_first_compile(tmp_path):
    """kernel_policy.not_cached (behind `flexsim run`'s "compiling ... kernels" note): True for
    a kernel numba's disk cache does not hold yet, False once its first call has saved it."""
    import importlib.util

    from flexsim.model.kernel_policy import not_cached

    src = tmp_path / "tiny_kernel.py"
    src.write_text("from numba import njit\n\n\n@njit(cache=True)\ndef twice(x):\n"
                   "    return 2.0 * x\n")
    spec = importlib.util.spec_from_file_location("tiny_kernel", src)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert not_cached(mod.twice)
    assert mod.twice(1.5) == 3.0
    assert not not_cached(mod.twice)
    assert not not_cached(lambda x: x)      # not a numba kernel: cannot tell, no note



def test_run_says_how_long_its_kernels_took_to_compile(tmp_path, monkeypatch):
    """`flexsim run` measures numba's compile events during the run (a warm cache fires none)
    and says once on stderr how long they took; --json stays quiet."""
    from numba import njit
    from typer.testing import CliRunner

    import flexsim.cli as cli
    import flexsim.system as system

    real = system.run_system

    def compiling_run(built):
        njit(lambda x: x + 1.0)(1.0)          # a fresh kernel: one compile event
        return real(built)

    monkeypatch.setattr(system, "run_system", compiling_run)
    monkeypatch.setattr(cli, "COMPILE_NOTE_S", 0.0)
    args = ["run", "scenarios/seed_open_loop.yaml", "--no-plots", "--set",
            "simulation.duration=0.01", "--set", "simulation.estimates=false"]
    r = CliRunner().invoke(cli.app, [*args, "--out", str(tmp_path / "a.h5")])
    assert r.exit_code == 0, r.output
    notes = [ln for ln in r.stderr.splitlines() if "compiled flexsim's kernels in" in ln]
    assert len(notes) == 1
    seconds = float(notes[0].split(" in ")[1].split(" s ")[0])
    assert 0.0 <= seconds < 60.0        # (a tiny kernel: may print 0.0)
    r = CliRunner().invoke(cli.app, [*args, "--json", "--out", str(tmp_path / "b.h5")])
    assert r.exit_code == 0 and "compiled flexsim" not in r.stderr


def test_compile_note_counts_the_wait_for_the_warm_up_child(tmp_path, monkeypatch):
    """A first run that waits for the warm-up child's compile (``system.COMPILE_WAIT``) says
    so in its note: the wait is part of the seconds it reports, not left out."""
    import time

    from typer.testing import CliRunner

    import flexsim.cli as cli
    import flexsim.system as system

    class Child:                       # a warm-up child that takes 0.3 s to compile
        def wait(self):
            time.sleep(0.3)

        def poll(self):
            return 0

    monkeypatch.setattr(system, "_warm_model_variant", lambda built: Child())
    monkeypatch.setattr(system, "_prebuild_model_variant", lambda scenario, child: None)
    monkeypatch.setattr(system, "measures_model", lambda spec, log: True)   # it is waited for
    monkeypatch.setattr(cli, "COMPILE_NOTE_S", 0.25)
    r = CliRunner().invoke(cli.app, ["run", "scenarios/seed_open_loop.yaml", "--no-plots",
                                     "--set", "simulation.duration=0.01",
                                     "--out", str(tmp_path / "a.h5")])
    assert r.exit_code == 0, r.output
    notes = [ln for ln in r.stderr.splitlines() if "compiled flexsim's kernels in" in ln]
    assert len(notes) == 1 and float(notes[0].split(" in ")[1].split(" s ")[0]) >= 0.3


def test_compile_note_counts_the_compiles_of_the_build(tmp_path, monkeypatch):
    """A chain's build compiles (its start check evaluates the terms at the initial state):
    those seconds count in the run's compile note, and the user is told once, when the first
    compile starts, that the run compiles (a cold Fig. 2 run on the defaults said 'compiled
    in 2.9 s' after 12 s of compiles, 8.8 s of them in the build, unannounced)."""
    import time

    from numba.core import event
    from typer.testing import CliRunner

    import flexsim.cli as cli
    import flexsim.system as system

    real = system.build_system

    def compiling_build(sc, *a, **k):
        for _ in range(2):                       # two compiles of 0.2 s in the build
            with event.trigger_event("numba:compile", data={}):
                time.sleep(0.2)
        return real(sc, *a, **k)

    monkeypatch.setattr(system, "build_system", compiling_build)
    monkeypatch.setattr(cli, "COMPILE_NOTE_S", 0.25)
    r = CliRunner().invoke(cli.app, ["run", "scenarios/seed_open_loop.yaml", "--no-plots",
                                     "--set", "simulation.duration=0.01",
                                     "--out", str(tmp_path / "a.h5")])
    assert r.exit_code == 0, r.output
    lines = r.stderr.splitlines()
    starts = [i for i, ln in enumerate(lines) if ln.startswith("note: compiling")]
    done = [ln for ln in lines if "compiled flexsim's kernels in" in ln]
    assert len(starts) == 1 and len(done) == 1
    assert float(done[0].split(" in ")[1].split(" s ")[0]) >= 0.4


def test_a_sweep_says_once_that_it_compiles(tmp_path, monkeypatch):
    """A cold sweep's planning builds its cases in the main process (a chain's start check
    compiles its terms: ~9 s on the defaults): ``flexsim sweep`` says so when the first
    compile starts, once, and not at all with ``--json``."""
    from numba.core import event
    from typer.testing import CliRunner

    import flexsim.cli as cli
    import flexsim.sweep as S

    real = S.run_sweep

    def compiling(*a, **k):
        for _ in range(2):
            with event.trigger_event("numba:compile", data={}):
                pass
        return real(*a, **k)

    monkeypatch.setattr(S, "run_sweep", compiling)
    args = ["sweep", "scenarios/seed_open_loop.yaml", "--vary", "input.theta_final=1,2",
            "--set", "simulation.duration=0.01", "--no-plots", "--workers", "1",
            "--no-estimates"]
    r = CliRunner().invoke(cli.app, [*args, "--out", str(tmp_path / "a")])
    assert r.exit_code == 0, r.output
    assert sum(ln.startswith("note: compiling") for ln in r.stderr.splitlines()) == 1
    r = CliRunner().invoke(cli.app, [*args, "--out", str(tmp_path / "b"), "--json"])
    assert r.exit_code == 0, r.output
    assert "note: compiling" not in r.stderr


def test_a_run_that_runs_no_model_variant_stops_its_warm_up_child(tmp_path, monkeypatch):
    """Whether a paper-model run measures its model deviation (``measures_model``) is known
    only after the run: where its fitted prediction holds (this short run: 1e-4), the
    warm-up child compiling the variant's kernels is stopped, not waited for, and the
    variant's build is not made."""
    import flexsim.system as system

    calls: list[str] = []

    class Child:
        def wait(self, timeout=None):
            calls.append("wait")

        def poll(self):
            return None

        def terminate(self):
            calls.append("terminate")

    monkeypatch.setattr(system, "_warm_model_variant", lambda built: Child())
    monkeypatch.setattr(system, "_prebuild_model_variant",
                        lambda scenario, child: calls.append("prebuild"))
    from flexsim.scenario import load_scenario

    sc = load_scenario(SEED, ["simulation.duration=0.05"])
    res = system.run_system(system.build_system(sc))
    assert not system.measures_model(sc.spec, res.log)
    assert "error_estimate_model_scaled" not in res.summary
    assert calls == ["terminate", "wait"]


@pytest.mark.parametrize("path,sets", [
    ("scenarios/seed_open_loop.yaml", ["simulation.duration=0.3"]),
    ("scenarios/fig2_arm.yaml", ["model.kinematics=exact", "model.kinetic_energy=full",
                                 "model.orientation_constraints=true",
                                 "simulation.duration=0.03"]),
])
def test_a_repeated_run_compiles_nothing(path, sets):
    """Issue 26: a warm run fired numba compiles on every repeat (new signatures of the same
    kernels).  The second run of a scenario in a process, its estimate variants included,
    fires no compile event."""
    from numba.core import event

    import flexsim

    first = flexsim.run(path, sets)
    with event.install_listener("numba:compile", event.TimingListener()) as timer:
        again = flexsim.run(path, sets)
    assert not timer.done
    assert again.summary == first.summary


@pytest.mark.parametrize("name", ["seed_open_loop.yaml", "closed_loop_fig11_modal3.yaml"])
def test_the_model_variants_warm_up_compiles_the_variants_own_signatures(tmp_path, name):
    """A cold paper-model run compiles its model variant's kernels in a child meanwhile
    (``system._compile_model_variant``: the variant for a few steps, its integration) and in
    the parent (``_prebuild_model_variant``: its build, start check included).  That helps
    only if the real variant then needs no other signature: in a fresh process, after both
    halves, the variant as ``own_errors`` runs it adds no signature to any of flexsim's
    kernels; and the child's half leaves the parent's to compile (it would otherwise do the
    parent's work twice): of an open loop the terms of the start check, of a closed loop
    its control model's."""
    out = _python(
        "import gc\nfrom numba.core.registry import CPUDispatcher\n"
        "from flexsim import system as S\nfrom flexsim.results import estimates as E\n"
        "from flexsim.scenario import load_scenario\n"
        f"sc = load_scenario({str(ROOT / 'scenarios' / name)!r})\n"
        "def sigs():\n"
        "    return {(d.py_func.__module__, d.py_func.__qualname__, str(s))\n"
        "            for d in gc.get_objects() if isinstance(d, CPUDispatcher)\n"
        "            and d.py_func.__module__.startswith('flexsim') for s in d.signatures}\n"
        "S._compile_model_variant(sc)\nchild = sigs()\n"
        "S._prebuild_model_variant(sc)\nbefore = sigs()\n"
        "log, why, refused = S._variant(sc, list(E.PHYSICS_MODEL))\n"
        "print(len(child), len(before - child), len(sigs() - before), refused)\n", tmp_path)
    n_child, n_parent, n_new, refused = out.split()
    assert int(n_child) > 0 and int(n_new) == 0 and refused == "False"
    assert int(n_parent) > 0


def test_the_warm_up_child_runs_only_where_its_kernels_are_cold(monkeypatch):
    """A warm cache starts no child; a cold one (the note says so) starts one that ends
    cleanly (exit status 0: the pickled scenario read, the variant run)."""
    from flexsim import system as S

    built = S.build_system(load_scenario(SEED, ["simulation.duration=0.05"]))
    monkeypatch.setattr(S.Built, "_variant_note", lambda self: None)
    assert S._warm_model_variant(built) is None
    monkeypatch.setattr(S.Built, "_variant_note", lambda self: "cold")
    p = S._warm_model_variant(built)
    assert p is not None and p.wait(timeout=120) == 0


@pytest.mark.slow
def test_the_callers_child_compiles_the_callers_not_the_callee(tmp_path):
    """``system._compile_callers`` (the child ``_warm_callers`` starts on a cold cache for an
    open loop on the general nonlinear chain): in a fresh cache the callers of
    ``chain_nl._case`` (terms, integration) land in the disk cache and ``_case`` does not (it
    is the parent's compile); an open loop on the planar link or the paper's model starts no
    child."""
    sets = ["model.kinematics=exact", "model.kinetic_energy=full",
            "model.orientation_constraints=true"]
    out = _python(
        "import os, tempfile\nos.environ['NUMBA_CACHE_DIR'] = tempfile.mkdtemp()\n"
        "from flexsim.scenario import load_scenario\n"
        "from flexsim.system import _compile_callers, _nonlinear_callee\n"
        "from flexsim.model import chain_nl as nl\n"
        "from flexsim.model.kernel_policy import not_cached\n"
        f"sc = load_scenario({str(ROOT / 'scenarios' / 'planar_two_link.yaml')!r}, {sets!r})\n"
        "assert _nonlinear_callee(sc.spec) is nl._case\n"
        "_compile_callers(sc)\n"
        "print(not_cached(nl._case), not_cached(nl._terms), not_cached(nl._run_cases))\n"
        f"print(_nonlinear_callee(load_scenario({str(SEED)!r}, {sets!r}).spec),\n"
        f"      _nonlinear_callee(load_scenario({str(SEED)!r}).spec))\n", tmp_path)
    assert out.split() == ["True", "False", "False", "None", "None"]
