"""flexsim sweep: spec parsing, batched results against single-case runs, divergence isolation,
process pool and a real Dask LocalCluster against the in-process run, resume."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from flexsim.build import build
from flexsim.cli import app
from flexsim.drivers.simulate import simulate
from flexsim.drivers.trajectory import DivergenceError
from flexsim.errors import ScenarioError
from flexsim.results.log import read_log
from flexsim.results.summary import summary
from flexsim.scenario import load_scenario
from flexsim.sweep import load_sweep, parse_spec, read_summary, run_sweep

SEED = Path(__file__).resolve().parents[1] / "scenarios" / "seed_open_loop.yaml"
SHORT = ["simulation.duration=1.2"]   # keeps the single-case references quick
SUMMARY_KEYS = ("theta_at_T_rad", "theta_end_rad", "max_abs_tip_deflection_m", "work_end_J",
                "work_at_T_J", "residual_vibration_energy_J", "max_abs_torque_Nm")


def close(a, b, rtol=1e-12):
    """Equal to rtol relative to the size of the reference (what '1e-12' means for W ~ 1e3 J)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(np.max(np.abs(b)), 1e-300)
    return np.max(np.abs(a - b)) <= rtol * scale


def single(overrides: list[str]):
    return simulate(build(load_scenario(SEED, SHORT + overrides)))


# ------------------------------------------------------------------------------- specs ---

def test_spec_forms_against_closed_forms():
    assert parse_spec("k", "1:10:10").values == tuple(range(1, 11))
    assert all(isinstance(v, int) for v in parse_spec("k", "1:10:10").values)
    lin = parse_spec("k", "0.2:3:15").values
    assert np.allclose(lin, 0.2 + 0.2 * np.arange(15), rtol=0, atol=1e-15)
    assert np.allclose(parse_spec("k", "log:1:100:3").values, [1.0, 10.0, 100.0], rtol=1e-15)
    assert parse_spec("k", "sine, bang-bang,versine").values == ("sine", "bang-bang", "versine")
    assert parse_spec("k", [1, 2]).values == (1, 2)


@pytest.mark.parametrize("spec, words", [
    ("0.2:3", "start:stop:count"), ("0.2:3:x", "count"), ("log:-1:2:3", "log spacing"),
    ("a:2:3", "start"), ("1,,2", "empty item"), ("0:1:0", "count")])
def test_bad_spec_names_key(spec, words):
    with pytest.raises(ScenarioError) as e:
        parse_spec("input.maneuver_time", spec)
    assert e.value.key == "input.maneuver_time" and words in e.value.message


@pytest.mark.parametrize("args, key", [
    (["--vary", "input.maneuver_time=0.2:3"], "input.maneuver_time"),
    (["--vary", "input.maneuver_tme=1,2"], "input.maneuver_tme"),
    (["--vary", "input.maneuver_time=-1,1"], "input.maneuver_time"),
    (["--vary", "links.0.EI=1,2", "--vary", "input.maneuver_time=1,2,3", "--zip"], "--zip"),
    (["--vary", "input.profile=sine,square"], "input.profile"),
    (["--random", "5"], "--vary"),
])
def test_cli_invalid_exits_2_before_any_case(tmp_path, args, key):
    out = tmp_path / "o"
    r = CliRunner().invoke(app, ["sweep", str(SEED), "--out", str(out), "--workers", "1",
                                 *args])
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"error: {key}"), r.output
    assert "Traceback" not in r.output
    assert not (out / "summary.h5").exists()


def test_random_reproducible_and_in_range():
    a = load_sweep(SEED, ["input.maneuver_time=0.5:2:4", "input.profile=sine,versine"],
                   random=50, seed=3)
    b = load_sweep(SEED, ["input.maneuver_time=0.5:2:4", "input.profile=sine,versine"],
                   random=50, seed=3)
    c = load_sweep(SEED, ["input.maneuver_time=0.5:2:4"], random=50, seed=4)
    assert a.cases == b.cases and len(a.cases) == 50
    T = np.array([x[0] for x in a.cases])
    assert T.min() >= 0.5 and T.max() <= 2.0 and len(set(T)) == 50
    assert {x[1] for x in a.cases} == {"sine", "versine"}
    assert [x[0] for x in c.cases] != list(T)


# ------------------------------------------------------------------------------ physics ---

def test_batched_equals_single_runs(tmp_path):
    """Two structures (sine / bang-bang), off-grid and on-grid T, and a varied EI (per-case
    modes) in one sweep; every row equals the single-case run (which rebuilds its modes)."""
    sw = load_sweep(SEED, ["input.profile=sine,bang-bang", "input.maneuver_time=0.8,1.0005",
                           "links.0.EI=500,756.65"], SHORT)
    rep = run_sweep(sw, tmp_path, workers=1, plots=False)
    assert rep.n_batches == 2 and rep.n_run == 8
    rows = read_summary(tmp_path / "summary.h5")
    assert not rows["diverged"].any()
    for i, (prof, T, EI) in enumerate(sw.cases):
        ref = summary(single([f"input.profile={prof}", f"input.maneuver_time={T}",
                              f"links.0.EI={EI}"]))
        j = int(np.flatnonzero(rows["case"] == i)[0])
        for k in SUMMARY_KEYS:
            assert close(rows[k][j], ref[k]), (i, k, rows[k][j], ref[k])
        assert close(rows["theta_error_end_rad"][j], ref["theta_end_rad"] - 2.0)
    tip = rows["max_abs_tip_deflection_m"]
    assert abs(tip[0] - tip[1]) > 1e-3 * tip[0]      # the EI really changed the modes


def test_keep_histories_match_run_logs(tmp_path):
    sw = load_sweep(SEED, ["input.maneuver_time=0.6,1.0"], SHORT)
    run_sweep(sw, tmp_path, workers=1, keep_histories=True, plots=False)
    for i, T in enumerate([0.6, 1.0]):
        log = read_log(tmp_path / "histories" / f"case_{i:06d}.h5")
        ref = single([f"input.maneuver_time={T}"])
        for k in ("theta", "modal", "modal_dot", "tip_deflection", "energy/work",
                  "energy/vibration", "rigid/theta", "torque"):
            assert log[k].shape == ref[k].shape
            assert close(log[k], ref[k]), k


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_diverged_case_isolated(tmp_path):
    sw = load_sweep(SEED, ["input.maneuver_time=0.2,1.0"], ["simulation.duration=1.0"])
    run_sweep(sw, tmp_path, workers=1, plots=False)
    rows = read_summary(tmp_path / "summary.h5")
    assert list(rows["diverged"]) == [True, False]
    with pytest.raises(DivergenceError) as e:
        simulate(build(load_scenario(SEED, ["simulation.duration=1.0",
                                            "input.maneuver_time=0.2"])))
    assert rows["diverged_at_s"][0] == pytest.approx(e.value.log["time"][-1], abs=1e-12)
    assert np.isnan(rows["theta_end_rad"][0])
    ref = summary(simulate(build(load_scenario(SEED, ["simulation.duration=1.0"]))))
    for k in SUMMARY_KEYS:
        assert close(rows[k][1], ref[k]), k


# ---------------------------------------------------------------------- parallel / resume ---

def _table(path: Path) -> dict:
    rows = read_summary(path)
    order = np.argsort(rows["case"])
    return {k: v[order] for k, v in rows.items()}


def _sweep():
    return load_sweep(SEED, ["input.maneuver_time=0.4:1.2:6", "input.theta_final=1,2"],
                      ["simulation.duration=0.6"])


def test_process_pool_and_dask_identical_to_in_process(tmp_path):
    pytest.importorskip("dask.distributed")
    sw = _sweep()
    kw = {"plots": False, "estimates": False}   # the estimates run in-process in all three
    run_sweep(sw, tmp_path / "a", workers=1, batch_size=12, **kw)
    run_sweep(sw, tmp_path / "b", workers=2, batch_size=3, **kw)
    rep = run_sweep(sw, tmp_path / "c", workers=2, dask="local", batch_size=4, **kw)
    assert rep.n_batches == 3
    a, b, c = (_table(tmp_path / d / "summary.h5") for d in "abc")
    assert len(a["case"]) == 12
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        np.testing.assert_array_equal(a[k], c[k], err_msg=k)


def test_interrupt_then_resume(tmp_path):
    sw = _sweep()
    full = tmp_path / "full"
    run_sweep(sw, full, workers=1, plots=False)
    part = tmp_path / "part"
    calls = []

    def stop_after_two(n_new, steps):
        calls.append(n_new)
        if len(calls) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sw, part, workers=1, batch_size=3, plots=False, progress=stop_after_two)
    kept = read_summary(part / "summary.h5")
    assert sorted(kept["case"]) == list(range(6))        # two finished batches were written
    rep = run_sweep(sw, part, workers=1, batch_size=3, resume=True, plots=False)
    assert rep.n_run == 6
    a, b = _table(full / "summary.h5"), _table(part / "summary.h5")
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    other = load_sweep(SEED, ["input.maneuver_time=0.4:1.2:5"], ["simulation.duration=0.6"])
    with pytest.raises(ScenarioError) as e:
        run_sweep(other, part, workers=1, resume=True, plots=False)
    assert e.value.key == "--resume"


def test_cli_sweep_section_and_plots(tmp_path):
    study = tmp_path / "study.yaml"
    study.write_text(SEED.read_text() + "\nsweep:\n  vary:\n    input.maneuver_time: "
                     "0.3:1.1:5\n  metrics: [theta_error_at_T_rad]\n")
    r = CliRunner().invoke(app, ["sweep", str(study), "--out", str(tmp_path / "o"),
                                 "--workers", "1", "--set", "simulation.duration=1.2",
                                 "--json"])
    assert r.exit_code == 0, r.output
    rows = read_summary(tmp_path / "o" / "summary.h5")
    assert np.allclose(rows["input.maneuver_time"], [0.3, 0.5, 0.7, 0.9, 1.1])
    assert (tmp_path / "o" / "theta_error_at_T_rad_vs_input.maneuver_time.png").stat().st_size
    csv_lines = (tmp_path / "o" / "summary.csv").read_text().splitlines()
    assert len(csv_lines) == 6 and csv_lines[0].startswith("case,input.maneuver_time [s],")


# --------------------------------------------------------------- critical path (issue 12) ---

def test_case_data_equals_a_deep_copy_with_overrides():
    import copy

    from flexsim.scenario import apply_override
    from flexsim.sweep import _case_data

    base = {"links": [{"EI": 1.0, "modes": 3}, {"EI": 2.0}], "input": {"profile": "sine"},
            "x": 5, "l": [1, [2, 3]]}
    frozen = copy.deepcopy(base)
    for keys, values in [(("links.1.EI",), (7,)), (("links.0.modes", "links.0.EI"), (2, 9)),
                         (("input.amplitude",), (3,)), (("new.deep.key",), (1,)),
                         (("l.1.0",), (9,)), (("l.1",), ([4, {"a": 1}],)),
                         (("links.2.EI",), (1,)), (("x.y",), (1,)), (("links.a",), (1,))]:
        want = copy.deepcopy(base)
        try:
            for k, v in zip(keys, values):
                apply_override(want, k, copy.deepcopy(v))
        except ScenarioError as exc:
            with pytest.raises(ScenarioError) as got:
                _case_data(base, keys, values)
            assert (got.value.key, got.value.message) == (exc.key, exc.message)
        else:
            assert _case_data(base, keys, values) == want
        assert base == frozen                 # the shared base is never written


def test_summary_written_in_pieces_equals_written_at_once(tmp_path):
    from flexsim.sweep import SummaryStore, make_batches, plan_cases, run_batch_task

    sw = _sweep()
    results = [run_batch_task(b) for b in make_batches(plan_cases(sw), 4)]
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    pieces, once = SummaryStore(sw, tmp_path / "a"), SummaryStore(sw, tmp_path / "b")
    for res in results:                       # rewritten after every batch (cached rows)
        pieces.add(res)
        pieces.write()
    pieces.metrics["theta_end_rad"][0] = 0.5  # a changed row is formatted again
    pieces._column("verify_work_scaled")[:] = 0.25   # and a new column reformats all
    pieces.write()
    for res in results:
        once.add(res)
    once.metrics["theta_end_rad"][0] = 0.5
    once._column("verify_work_scaled")[:] = 0.25
    once.write()
    a = (tmp_path / "a" / "summary.csv").read_bytes()
    assert a == (tmp_path / "b" / "summary.csv").read_bytes()
    assert b",0.5," in a and a.count(b"\n") == len(sw.cases) + 1


def test_workers_bound_the_threads_of_an_in_process_sweep(tmp_path, monkeypatch):
    import importlib

    numba = pytest.importorskip("numba")
    sweep_mod = importlib.import_module("flexsim.sweep.execute")   # run_sweep calls it

    seen = []
    real = sweep_mod.run_batch_task

    def spy(batch):
        seen.append(numba.get_num_threads())
        return real(batch)

    monkeypatch.setattr(sweep_mod, "run_batch_task", spy)
    before = numba.get_num_threads()
    sw = load_sweep(SEED, ["input.maneuver_time=0.6:1.2:10", "input.theta_final=1:2:7"],
                    ["simulation.duration=0.3"])
    run_sweep(sw, tmp_path / "one", workers=1, plots=False, estimates=False)
    run_sweep(sw, tmp_path / "two", workers=2, batch_size=len(sw.cases), plots=False,
              estimates=False)
    assert seen == [1, min(2, numba.config.NUMBA_NUM_THREADS)]
    assert numba.get_num_threads() == before
    a, b = _table(tmp_path / "one" / "summary.h5"), _table(tmp_path / "two" / "summary.h5")
    for k in a:                               # threads or not, the same bits per case
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_renamed_metric_is_read_under_its_new_name(tmp_path):
    """``max_tracking_error_rad`` is now ``max_abs_tracking_error_rad`` (the run summary's
    name): ``sweep.metrics`` still accepts the old name, and a summary whose column has the old
    name resumes with it under the new one (the rows are read back, not rerun)."""
    import h5py

    from flexsim.results.metrics import canonical_metric, is_metric
    from flexsim.sweep import load_sweep, read_summary, run_sweep

    assert is_metric("max_tracking_error_rad")
    assert canonical_metric("max_tracking_error_rad") == "max_abs_tracking_error_rad"
    sw = load_sweep(SEED, ["input.maneuver_time=1.0,2.0"], ["links.0.modes=1"])
    run_sweep(sw, tmp_path, workers=1, plots=False)
    with h5py.File(tmp_path / "summary.h5", "r+") as fh:
        fh["cases"].move("max_abs_tracking_error_rad", "max_tracking_error_rad")
        fh["cases/max_abs_torque_Nm"][...] = 123.0   # marks the rows as read back
    rep = run_sweep(sw, tmp_path, workers=1, plots=False, resume=True)
    assert rep.n_run == 0
    rows = read_summary(tmp_path / "summary.h5")
    assert np.all(rows["max_abs_torque_Nm"] == 123.0)
    assert "max_abs_tracking_error_rad" in rows and "max_tracking_error_rad" not in rows


def test_nearest_record_index_is_argmins():
    """The sweep's record nearest to T by bisection equals np.argmin over the distance table
    (ties to the earlier record, T before the first and after the last record, NaN -> -1)."""
    from flexsim.sweep.kernel import _nearest_index

    rng = np.random.default_rng(5)
    for t_rec in (0.002 * np.arange(501), np.array([0.0]), np.cumsum(rng.uniform(0.1, 1, 40))):
        T = np.concatenate([rng.uniform(-0.5, t_rec[-1] + 0.5, 400), t_rec,
                            0.5 * (t_rec[1:] + t_rec[:-1]), [np.nan]])
        want = np.array([np.argmin(np.abs(t_rec - x)) if np.isfinite(x) else -1 for x in T])
        np.testing.assert_array_equal(_nearest_index(t_rec, T), want)


def test_batches_are_cut_in_whole_lane_blocks():
    """A block of the kernels' lanes runs all its lanes however few are live: a 10,000-case
    sweep with its estimates (192 per batch) is cut into 52 batches of three whole blocks and
    the rest, not 50 of 200 (4 blocks each, 28 % of the lanes idle)."""
    from flexsim.sweep.plan import LANE_BLOCK, lane_aligned

    assert lane_aligned(186, 192) == 192 == 3 * LANE_BLOCK
    assert lane_aligned(200, 200) == 192            # down where up would pass the cap
    assert lane_aligned(2500, 2560) == 2560
    assert lane_aligned(50, 192) == 50              # below a block: as it is
    n_chunks = -(-10_000 // 192)
    size = lane_aligned(-(-10_000 // n_chunks), 192)
    sizes = [min(size, 10_000 - j) for j in range(0, 10_000, size)]
    assert sizes == [192] * 52 + [16]


def test_lane_block_is_the_kernels_lanes():
    from flexsim.model import chain_lanes, single_link_lanes, single_link_numba
    from flexsim.sweep.plan import LANE_BLOCK

    assert LANE_BLOCK == single_link_lanes.LANES == chain_lanes.LANES == single_link_numba.LANES
