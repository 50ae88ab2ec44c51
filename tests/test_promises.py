"""The promises of flexsim on every path (issue #25): the 31 cases of the second adversarial
pass, each a regression test with its fixture built here (``tmp_path``).  The promises and how
each is checked: docs/promises.md.

Fixtures, as the issue names them: ``s1.yaml`` = the paper's seed maneuver (Baruh & Tadikonda,
Figs. 5-8) shortened to 0.05 s; ``s2.yaml`` = the same link on the defaults with 2 modes;
``s6.yaml`` = ``s1`` driven by a torque table ``tq.csv``.
"""

from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import flexsim
from flexsim.cli import app
from flexsim.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "scenarios" / "seed_open_loop.yaml"


def invoke(*args, cwd: Path | None = None):
    old = os.getcwd()
    if cwd is not None:
        os.chdir(cwd)
    try:
        return CliRunner().invoke(app, [str(a) for a in args])
    finally:
        os.chdir(old)


def refused(r, *words) -> str:
    """Exit 2, one line ``error: ...`` naming ``words``, no traceback."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output, r.output
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def s1_data() -> dict:
    data = yaml.safe_load(SEED.read_text())
    data["simulation"]["duration"] = 0.05
    return data


def write_yaml(path: Path, data: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture
def s1(tmp_path) -> Path:
    return write_yaml(tmp_path / "s1.yaml", s1_data())


@pytest.fixture
def s6(tmp_path) -> Path:
    (tmp_path / "tq.csv").write_text("time,torque\n0,10\n0.025,-10\n0.05,0\n")
    data = s1_data()
    data["input"] = {"profile": "table", "file": "tq.csv"}
    return write_yaml(tmp_path / "s6.yaml", data)


def as_input(src: Path, dest: Path) -> Path:
    """A copy of the scenario ``src`` under the name ``dest`` (an input the command reads)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_bytes(src.read_bytes())
    return dest


# ------------------------------------------------------------------------ data loss ---

def test_01_write_run_never_replaces_the_scenario_or_a_table(s1, s6, tmp_path):
    """Case 1: the API applies the CLI's output policy."""
    before = digest(s1)
    with pytest.raises(ScenarioError) as e:
        flexsim.write_run(flexsim.run(s1), s1, plots=False)
    assert e.value.key == "--out" and digest(s1) == before
    tq = tmp_path / "tq.csv"
    before = digest(tq)
    with pytest.raises(ScenarioError) as e:
        flexsim.write_run(flexsim.run(s6), tq, plots=False)   # (also a wrong suffix)
    assert digest(tq) == before
    # a derived plot name that is an input: refused before the log is written
    res = flexsim.run(as_input(s1, tmp_path / "z_tip.png"))
    with pytest.raises(ScenarioError):
        flexsim.write_run(res, tmp_path / "z.h5")
    assert not (tmp_path / "z.h5").exists()
    # allowed: a new name, the log reads back the run
    flexsim.write_run(flexsim.run(s1), tmp_path / "ok.h5", plots=False)
    np.testing.assert_array_equal(flexsim.read_log(tmp_path / "ok.h5")["theta"],
                                  flexsim.simulate(s1)["theta"])


def test_02_linearize_checks_its_inputs(s1, tmp_path):
    """Case 2: ``--out`` equal to the scenario, and the implicit ``.mat`` sibling."""
    lin = as_input(s1, tmp_path / "lin2.h5")
    before = digest(lin)
    refused(invoke("linearize", lin, "--out", lin), "--out", "input")
    assert digest(lin) == before
    mat = as_input(s1, tmp_path / "l.mat")
    refused(invoke("linearize", mat, "--out", tmp_path / "l.h5"), "--out", "input")
    assert digest(mat) == before and not (tmp_path / "l.h5").exists()


@pytest.mark.parametrize("case", ["modes", "verify", "run_plot", "table_plot"])
def test_03_derived_names_are_checked_against_inputs(case, s1, s6, tmp_path):
    """Case 3: names derived from ``--out`` (plots, verification logs) are outputs too."""
    if case == "modes":
        inp = as_input(s1, tmp_path / "x_campbell.png")
        args = ["modes", inp, "--out", tmp_path / "x", "--speed", "0,1"]
    elif case == "verify":
        inp = as_input(s1, tmp_path / "vdir" / "modal.h5")
        args = ["verify", inp, "--out", tmp_path / "vdir"]
    elif case == "run_plot":
        inp = as_input(s1, tmp_path / "k_energy.png")
        args = ["run", inp, "--out", tmp_path / "k.h5"]
    else:
        data = yaml.safe_load(s6.read_text())
        os.rename(tmp_path / "tq.csv", tmp_path / "q_theta.png")
        data["input"]["file"] = "q_theta.png"
        inp = write_yaml(tmp_path / "s6q.yaml", data)
        inp = tmp_path / "q_theta.png"
        args = ["run", tmp_path / "s6q.yaml", "--out", tmp_path / "q.h5"]
    before = digest(inp)
    refused(invoke(*args), "--out", "input")
    assert digest(inp) == before
    assert not [p for p in tmp_path.rglob("*.h5") if p != inp]   # nothing written


def test_04_export_never_replaces_a_foreign_csv(tmp_path):
    """Case 4: ``export tq.h5`` beside another scenario's ``tq.csv``."""
    log = flexsim.simulate(SEED, ["simulation.duration=0.02"])
    from flexsim.results.log import write_log

    h5 = write_log(log, tmp_path / "tq.h5")
    foreign = tmp_path / "tq.csv"
    foreign.write_text("time,torque\n0,1\n1,0\n")
    before = digest(foreign)
    refused(invoke("export", h5), "--out", "tq.csv")
    assert digest(foreign) == before
    assert not list(tmp_path.glob("tq_*.csv"))                  # none of the set written
    foreign.unlink()
    r = invoke("export", h5)                                   # an export of its own ...
    assert r.exit_code == 0, r.output
    r = invoke("export", h5)                                   # ... it replaces again
    assert r.exit_code == 0, r.output
    from flexsim.results.export import read_csv

    head, vals = read_csv(foreign)
    np.testing.assert_array_equal(vals[:, 0], log["time"])
    foreign.write_text("edited\n")                             # edited since: refused
    refused(invoke("export", h5), "--out")
    r = invoke("export", h5, "--overwrite")                    # unless asked
    assert r.exit_code == 0 and read_csv(foreign)[0][0] == "time [s]"


def _readonly(p: Path) -> Path:
    p.write_bytes(b"old")
    p.chmod(stat.S_IRUSR)
    return p


def test_27_every_derived_output_is_checked_before_the_work(s1, tmp_path):
    """Case 27: a read-only plot, a folder in place of the overlay plot, a read-only .mat."""
    _readonly(tmp_path / "z3_torque.png")
    refused(invoke("run", s1, "--out", tmp_path / "z3.h5"), "--out", "z3_torque.png")
    assert not (tmp_path / "z3.h5").exists() and not list(tmp_path.glob("z3_t*.png"))[1:]
    vdir = tmp_path / "v"
    (vdir / "seed-open-loop_verify.png").mkdir(parents=True)
    refused(invoke("verify", s1, "--out", vdir), "--out", "folder")
    assert not (vdir / "modal.h5").exists() and not (vdir / "exact.h5").exists()
    _readonly(tmp_path / "l2.mat")
    refused(invoke("linearize", s1, "--out", tmp_path / "l2.h5"), "--out", "l2.mat")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["l2.mat", "s1.yaml", "v",
                                                          "z3_torque.png"]


def test_28_ctrl_c_while_plotting_leaves_the_old_set(s1, tmp_path, monkeypatch):
    """Case 28: the log and its plots are one set: Ctrl-C during the third plot leaves the old
    log and the old plots (no mix of old and new)."""
    res = flexsim.run(s1)
    m = tmp_path / "M.h5"
    flexsim.write_run(res, m)
    old = {p.name: digest(p) for p in tmp_path.glob("M*")}
    assert len(old) == 6                                         # the log and 5 plots
    import matplotlib.figure

    calls = {"n": 0}
    real = matplotlib.figure.Figure.savefig

    def interrupted(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", interrupted)
    with pytest.raises(KeyboardInterrupt):
        flexsim.write_run(flexsim.run(s1, ["simulation.duration=0.04"]), m)
    assert {p.name: digest(p) for p in tmp_path.glob("M*")} == old
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_29_default_names_do_not_collide(s1, tmp_path):
    """Case 29: names of another script (日本, 中国) get their own default file."""
    from flexsim.results.outputs import safe_name

    assert safe_name("日本") == "日本" and safe_name("seed-open-loop") == "seed-open-loop"
    assert safe_name("///") != safe_name("???") and safe_name("///").startswith("run-")
    assert len({safe_name(n) for n in ("日本", "中国", "a b", "", "…")}) == 5
    for name in ("日本", "中国"):
        r = invoke("run", s1, "--set", f"name={name}", "--no-plots", cwd=tmp_path)
        assert r.exit_code == 0, r.output
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["中国.h5", "日本.h5"]


# ------------------------------------------------------------------------ sweeps ---

SWEEP2 = ["--vary", "input.maneuver_time=0.5,1.0"]


def test_03_sweep_checks_its_scenario_file(s1, tmp_path):
    """Case 3 (sweep): a scenario named ``C/summary.csv`` swept into ``C``."""
    inp = as_input(s1, tmp_path / "C" / "summary.csv")
    before = digest(inp)
    refused(invoke("sweep", inp, *SWEEP2, "--out", tmp_path / "C", "--workers", 1,
                   "--no-plots"), "--out", "input")
    assert digest(inp) == before and sorted(os.listdir(tmp_path / "C")) == ["summary.csv"]


@pytest.mark.parametrize("extra", [[], ["--resume"], ["--overwrite"]])
def test_05_sweep_never_replaces_a_foreign_summary_csv(extra, s1, tmp_path):
    """Case 5: ``DIR/summary.csv`` of someone else, no ``summary.h5``."""
    d = tmp_path / "D"
    d.mkdir()
    (d / "summary.csv").write_text("mine\n")
    refused(invoke("sweep", s1, *SWEEP2, "--out", d, "--workers", 1, "--no-plots", *extra),
            "--out", "summary.csv")
    assert (d / "summary.csv").read_text() == "mine\n"
    assert sorted(os.listdir(d)) == ["summary.csv"]


def test_06_overwrite_removes_only_what_sweeps_recorded(s1, tmp_path):
    """Case 6: ``--overwrite`` removes the files an earlier sweep recorded in its manifest, not
    a foreign ``histories/case_*.h5`` or ``heatmap_*.png``, nor their folder."""
    d = tmp_path / "E"
    (d / "histories").mkdir(parents=True)
    foreign = [d / "histories" / "case_000007.h5", d / "heatmap_max_abs_torque_Nm.png"]
    for p in foreign:
        p.write_bytes(b"someone else's")
    r = invoke("sweep", s1, *SWEEP2, "--out", d, "--workers", 1, "--no-plots", "--overwrite")
    assert r.exit_code == 0, r.output
    assert all(p.read_bytes() == b"someone else's" for p in foreign)
    table = flexsim.read_summary(d / "summary.h5")
    # the sweep's own histories, and an --overwrite that replaces exactly those
    r = invoke("sweep", s1, *SWEEP2, "--out", d, "--workers", 1, "--no-plots", "--overwrite",
               "--keep-histories")
    assert r.exit_code == 0, r.output
    own = sorted(p.name for p in (d / "histories").iterdir())
    assert own == ["case_000000.h5", "case_000001.h5", "case_000007.h5"]
    r = invoke("sweep", s1, "--vary", "input.maneuver_time=0.7", "--out", d, "--workers", 1,
               "--no-plots", "--overwrite")
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in (d / "histories").iterdir()) == ["case_000007.h5"]
    assert all(p.read_bytes() == b"someone else's" for p in foreign)
    # the tables are the sweep's results: case 0 of the first sweep equals a plain run
    run = flexsim.run(s1, ["input.maneuver_time=0.5"])
    assert table["max_abs_torque_Nm"][0] == pytest.approx(run.summary["max_abs_torque_Nm"],
                                                          rel=1e-12)


def test_08_outside_tables_are_refused_before_they_are_read(s6, tmp_path, monkeypatch):
    """Case 8: a varied ``input.file`` outside the folder is refused before it is hashed; a table
    beyond the 64 MiB cap is never read for the identity."""
    import importlib

    spec_mod = importlib.import_module("flexsim.sweep.spec")   # (flexsim.sweep: the API's)

    outside = tmp_path.parent / f"{tmp_path.name}-outside.csv"
    outside.write_text("time,torque\n0,1\n1,0\n")
    seen: list[str] = []
    real = spec_mod.file_digest
    monkeypatch.setattr(spec_mod, "file_digest", lambda p, *a: seen.append(str(p)) or real(p, *a))
    refused(invoke("sweep", s6, "--vary", f"input.file={outside},tq.csv", "--out",
                   tmp_path / "o", "--workers", 1, "--no-plots"), "input.file", "outside")
    assert str(outside) not in " ".join(seen)
    big = tmp_path / "big.csv"
    with open(big, "wb") as fh:
        fh.truncate((64 << 20) + 1)                       # sparse: nothing to read
    from flexsim.results.outputs import file_digest
    from flexsim.scenario.tables import MAX_TABLE_BYTES

    assert file_digest(big, MAX_TABLE_BYTES).startswith("too large")
    outside.unlink()


def test_09_csv_cells_that_look_like_formulas_are_escaped(s1, tmp_path):
    """Case 9 (OWASP CSV injection): a varied ``description`` of ``=1+1`` is written ``'=1+1``;
    numbers are unchanged."""
    from flexsim.results.outputs import csv_text

    assert [csv_text(t) for t in ("=1+1", "+A1", "@SUM(1)", "-x", "-5", "+1e3", "plain")] == [
        "'=1+1", "'+A1", "'@SUM(1)", "'-x", "-5", "+1e3", "plain"]
    d = tmp_path / "F"
    r = invoke("sweep", s1, "--vary", "description==1+1,-cmd", "--out", d, "--workers", 1,
               "--no-plots")
    assert r.exit_code == 0, r.output
    import csv

    rows = list(csv.reader((d / "summary.csv").open()))
    assert [row[1] for row in rows[1:]] == ["'=1+1", "'-cmd"]
    assert float(rows[1][rows[0].index("max_abs_torque_Nm")]) > 0   # numbers stay numbers


def test_13_workers_are_capped(s1, tmp_path):
    """Case 13: ``--workers`` at most 4 × the cores, in the CLI and the API."""
    cap = 4 * (os.cpu_count() or 1)
    refused(invoke("sweep", s1, *SWEEP2, "--out", tmp_path / "w", "--workers", 100_000),
            "--workers", str(cap))
    with pytest.raises(ScenarioError) as e:
        flexsim.run_sweep(s1, tmp_path / "w", ["input.maneuver_time=0.5,1.0"], workers=cap + 1)
    assert e.value.key == "--workers" and not (tmp_path / "w").exists()


def test_13_no_more_workers_than_cases(s1, tmp_path, monkeypatch):
    """Case 13: 8 workers asked for 3 cases start a pool of 3."""
    import importlib

    execute = importlib.import_module("flexsim.sweep.execute")
    asked: list[int] = []

    def fake_pool(n):
        asked.append(n)
        raise RuntimeError("no pool in this test")

    monkeypatch.setattr(execute, "_start_pool", fake_pool)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    with pytest.raises(RuntimeError):
        flexsim.run_sweep(s1, tmp_path / "w", ["input.maneuver_time=0.5,0.7,1.0"], workers=8,
                          batch_size=1)
    assert asked == [3]


def _finished_sweep(s1: Path, d: Path, *extra) -> None:
    r = invoke("sweep", s1, *SWEEP2, "--out", d, "--workers", 1, "--no-plots", *extra)
    assert r.exit_code == 0, r.output


def test_14_resume_from_a_fifo_does_not_block(s1, tmp_path):
    """Case 14: ``--resume`` without ``--vary`` on a FIFO ``summary.h5`` (in a subprocess with a
    timeout: the old code blocked forever)."""
    import subprocess
    import sys

    d = tmp_path / "G"
    d.mkdir()
    os.mkfifo(d / "summary.h5")
    r = subprocess.run([sys.executable, "-m", "flexsim.cli", "sweep", str(s1), "--resume",
                        "--out", str(d), "--workers", "1"], capture_output=True, text=True,
                       timeout=120,
                       env={**os.environ, "PYTHONPATH": str(Path(flexsim.__file__).parents[1])})
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith("error: --resume:") and "FIFO" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_15_memory_bombs_are_malformed_not_memory_errors(s1, tmp_path):
    """Case 15: an unallocated 4e9-element column in ``summary.h5`` (24 kB on disk) and the same
    trick in a log: exit 2 before anything is read."""
    import h5py

    d = tmp_path / "H"
    _finished_sweep(s1, d)
    with h5py.File(d / "summary.h5", "a") as fh:
        del fh["cases/max_abs_torque_Nm"]
        fh["cases"].create_dataset("max_abs_torque_Nm", shape=(4_000_000_000,), dtype="f8")
    assert (d / "summary.h5").stat().st_size < 1 << 20
    refused(invoke("sweep", s1, *SWEEP2, "--out", d, "--workers", 1, "--no-plots",
                   "--resume"), "--resume", "malformed")
    log = _log(tmp_path)
    with h5py.File(log, "a") as fh:
        fh.create_dataset("energy/huge", shape=(4_000_000_000,), dtype="f8")
    for cmd in ("export", "plot"):
        refused(invoke(cmd, log), "LOG", "values")


def test_19_resume_refuses_an_edited_scenario(s1, tmp_path):
    """Case 19: modes 3 -> 2 after the sweep; ``--resume`` without ``--vary`` refuses."""
    d = tmp_path / "I"
    _finished_sweep(s1, d)
    data = yaml.safe_load(s1.read_text())
    data["links"][0]["modes"] = 2
    write_yaml(s1, data)
    refused(invoke("sweep", s1, "--resume", "--out", d, "--workers", 1, "--no-plots"),
            "--resume", "scenario file changed")
    refused(invoke("sweep", s1, *SWEEP2, "--resume", "--out", d, "--workers", 1, "--no-plots"),
            "--resume")


def test_20_resume_identity_covers_verify(s1, tmp_path):
    """Case 20: a sweep run with ``--verify`` is not resumed without it (nor with another
    tolerance), and the reverse."""
    d = tmp_path / "J"
    _finished_sweep(s1, d, "--verify")
    table = flexsim.read_summary(d / "summary.h5")
    assert np.isfinite(table["verify_max_scaled_deviation"]).all()
    for extra in ([], ["--verify", "--verify-tolerance", "0.1"]):
        refused(invoke("sweep", s1, "--resume", "--out", d, "--workers", 1, "--no-plots",
                       *extra), "--resume", "--verify")
    r = invoke("sweep", s1, "--resume", "--out", d, "--workers", 1, "--no-plots", "--verify")
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize("order", [(0.5, 0.5005, 0.6), (0.5005, 0.5, 0.6), (0.6, 0.5, 0.5005)])
def test_23_sweep_warnings_are_counted_per_case(order, s1, tmp_path):
    """Case 23: bang-bang switching at T/2 and T: only T = 0.5005 s is off the 1 ms grid."""
    data = s1_data()
    data["input"]["profile"] = "bang-bang"
    sc = write_yaml(tmp_path / "bb.yaml", data)
    rep = flexsim.run_sweep(sc, tmp_path / "K",
                            ["input.maneuver_time=" + ",".join(map(str, order))], workers=1)
    assert [w for w in rep.warnings if "switching" in w] == [
        "input: switching time not a multiple of dt; RK4 loses accuracy in that step "
        "(1 of 3 cases)"]


def test_24_repeated_keys_are_refused(s1, tmp_path):
    """Case 24: a key twice in a mapping (YAML 1.2 forbids it) and a key varied twice."""
    text = s1.read_text().replace("EI: 756.65", "EI: 756.65\n  EI: -5")
    assert text.count("EI:") == 2
    dup = tmp_path / "dup.yaml"
    dup.write_text(text)
    refused(invoke("run", dup, "--no-plots", "--out", tmp_path / "d.h5"), "scenario",
            "duplicate key 'EI'")
    refused(invoke("sweep", s1, "--vary", "links.0.EI=700,800", "--vary", "links.0.EI=900",
                   "--out", tmp_path / "L"), "--vary", "twice")
    assert not (tmp_path / "d.h5").exists() and not (tmp_path / "L").exists()


# ----------------------------------------------------------------- logs read from disk ---

def _log(tmp_path: Path, name: str = "log.h5", sets=("simulation.duration=0.02",)) -> Path:
    from flexsim.results.log import write_log

    return write_log(flexsim.simulate(SEED, list(sets)), tmp_path / name)


def test_07_external_storage_virtual_datasets_and_fifos_are_refused(tmp_path):
    """Case 7: a log whose dataset lives in another file (HDF5 external storage) or is mapped
    from one (a virtual dataset) is refused before reading; so are FIFOs."""
    import h5py

    secret = tmp_path / "secret.txt"
    secret.write_bytes(b"TOP SECRET " * 100)
    base = _log(tmp_path)
    n = flexsim.read_log(base)["time"].size
    ext = tmp_path / "ext.h5"
    ext.write_bytes(base.read_bytes())
    with h5py.File(ext, "a") as fh:
        del fh["theta"]
        fh.create_dataset("theta", shape=(n, 1), dtype="f8", external=[(str(secret), 0, n * 8)])
    virt = tmp_path / "virt.h5"
    virt.write_bytes(base.read_bytes())
    with h5py.File(virt, "a") as fh:
        layout = h5py.VirtualLayout(shape=(n,), dtype="f8")
        layout[:] = h5py.VirtualSource(str(base), "time", shape=(n,))
        fh.create_virtual_dataset("energy/mapped", layout)
    for bad, word in ((ext, "external"), (virt, "virtual")):
        for cmd in ("export", "plot", "animate"):
            refused(invoke(cmd, bad), "LOG", word)
        with pytest.raises(ScenarioError):
            flexsim.read_log(bad)
    assert not list(tmp_path.glob("*.csv")) and not list(tmp_path.glob("ext_*.png"))


def test_07_fifos_are_never_opened(tmp_path):
    """Case 7: ``export``, ``plot`` and ``animate`` of a FIFO (the old code blocked in open)."""
    fifo = tmp_path / "pipe.fifo"
    os.mkfifo(fifo)
    for cmd in ("export", "plot", "animate"):
        refused(invoke(cmd, fifo), "LOG", "FIFO")


def _crafted(tmp_path: Path, base: Path, name: str, edit) -> Path:
    import h5py

    p = tmp_path / f"{name}.h5"
    p.write_bytes(base.read_bytes())
    with h5py.File(p, "a") as fh:
        edit(fh)
    return p


def _replace(fh, key, *args, **kw):
    del fh[key]
    if args and not kw and not isinstance(args[0], tuple):
        fh[key] = args[0]
    else:
        fh.create_dataset(key, *args, **kw)


CRAFTED = {
    "compound": lambda fh: _replace(fh, "theta", np.zeros(3, dtype=[("a", "f8"), ("b", "i4")])),
    "vlen": lambda fh: fh.create_dataset("energy/v", (2,),
                                         dtype=__import__("h5py").vlen_dtype("f8")),
    "reference": lambda fh: fh.create_dataset("energy/r", data=[fh["time"].ref],
                                              dtype=__import__("h5py").ref_dtype),
    "empty": lambda fh: fh.create_dataset("energy/e", data=__import__("h5py").Empty("f8")),
    "string_time": lambda fh: _replace(fh, "time", np.array([b"a", b"b"])),
    "time_2d": lambda fh: _replace(fh, "time", np.zeros((3, 2))),
    "time_empty": lambda fh: _replace(fh, "time", np.zeros(0)),
    "time_scalar": lambda fh: _replace(fh, "time", np.float64(1.0)),
    "no_time": lambda fh: fh.__delitem__("time"),
    "short_theta": lambda fh: _replace(fh, "theta", np.zeros((2, 1))),
    "nan_theta": lambda fh: _replace(fh, "theta", np.full(fh["theta"].shape, np.nan)),
    "no_tip": lambda fh: fh.__delitem__("tip_deflection"),
    "n_links_text": lambda fh: fh.attrs.__setitem__("n_links", "two"),
    "bad_scenario": lambda fh: fh.attrs.__setitem__("scenario", "links: [{length: -1}]\nname: [x"),
}


@pytest.mark.parametrize("name", sorted(CRAFTED))
def test_17_crafted_logs_exit_2_with_one_line(name, tmp_path):
    """Case 17 (and the fuzz the issue asks for): crafted logs never give exit 1 or a
    traceback in ``export``, ``plot`` or ``animate``: exit 2 with one line, or a correct result."""
    base = _log(tmp_path, "base.h5")
    bad = _crafted(tmp_path, base, name, CRAFTED[name])
    for cmd in ("export", "plot", "animate"):
        extra = ["--frames", "2", "--out", tmp_path / f"{name}.gif"] if cmd == "animate" else []
        if cmd == "export":
            extra = ["--out", tmp_path / f"csv-{name}"]
        r = invoke(cmd, bad, *extra)
        assert r.exit_code in (0, 2), (cmd, r.output)
        assert "Traceback" not in r.output
        if r.exit_code == 2:
            refused(r, "LOG")
        elif cmd == "export":         # exported: the datasets that are there, exactly
            from flexsim.results.export import read_csv

            head, vals = read_csv(tmp_path / f"csv-{name}" / f"{name}.csv")
            np.testing.assert_array_equal(vals[:, 0], flexsim.read_log(bad)["time"])
    if name in ("nan_theta", "no_tip", "n_links_text", "short_theta"):
        assert invoke("plot", bad).exit_code == 2


# ------------------------------------------------------------------- bad values: exit 2 ---

@pytest.fixture
def s_angle(tmp_path) -> Path:
    (tmp_path / "ang.csv").write_text("time,angle\n0,0\n0.02,1e300\n0.05,0\n")
    data = s1_data()
    data["input"] = {"prescribe": "table", "file": "ang.csv"}
    return write_yaml(tmp_path / "ang.yaml", data)


@pytest.mark.parametrize("args, key", [
    (["run", "{s1}", "--set", "simulation.log_every=1e30"], "simulation.log_every"),
    (["run", "{s1}", "--set", "simulation.log_every=" + "1" + "0" * 30], "simulation.log_every"),
    (["run", "{s1}", "--set", "links.².EI=1"], "links.²"),
    (["run", "{s1}", "--set", "links.¹.EI=1"], "links.¹"),
    (["run", "{s1}", "--set", "links.①.EI=1"], "links.①"),
    (["sweep", "{s1}", "--vary", "input.maneuver_time=0.5:1:3", "--random", "5",
      "--seed", "-1", "--out", "{tmp}/r"], "--seed"),
    (["converge", "{s1}", "--modes", "1:99999999999999999999999"], "--modes"),
    (["table1", "--length", "1e300"], "--length"),
    (["table1", "--length", "1e-300"], "--length"),
    (["linearize", "{s1}", "--speed", "1e300", "--out", "{tmp}/l.h5"], "--speed"),
    (["linearize", "{s1}", "--speed", "-1e5", "--out", "{tmp}/l.h5"], "--speed"),
    (["run", "{ang}", "--out", "{tmp}/a.h5"], "input.file"),
    (["sweep", "{s1}", "--vary", "input.maneuver_time=0.5,1.0", "--verify",
      "--verify-tolerance", "nan", "--out", "{tmp}/v"], "--verify-tolerance"),
    (["sweep", "{s1}", "--vary", "input.maneuver_time=0.5,1.0", "--verify",
      "--verify-tolerance", "-5", "--out", "{tmp}/v"], "--verify-tolerance"),
    (["run", "{s1}", "--set", "input.maneuver_time=1e-9", "--out", "{tmp}/m.h5"],
     "input.maneuver_time"),
    (["run", "{s1}", "--set", "input.maneuver_time=0.001", "--out", "{tmp}/m.h5"],
     "input.maneuver_time"),
    (["run", "{s1}", "--set", "simulation.log_every=100000", "--out", "{tmp}/m.h5"],
     "simulation.log_every"),
    (["run", "{s1}", "--set", "simulation.log_every=7", "--out", "{tmp}/m.h5"],
     "simulation.log_every"),
])
def test_16_21_22_25_bad_values_exit_2(args, key, s1, s_angle, tmp_path):
    """Cases 16, 21, 22 and 25: each bad value exits 2 with one line naming its key, before any
    file is written."""
    fill = {"{s1}": str(s1), "{ang}": str(s_angle), "{tmp}": str(tmp_path)}
    argv = []
    for a in args:
        for k, v in fill.items():
            a = a.replace(k, v)
        argv.append(a)
    refused(invoke(*argv, cwd=tmp_path), key)
    assert not [p for p in tmp_path.rglob("*") if p.suffix in (".h5", ".png", ".mat")]


def test_21_22_the_valid_neighbours_run(s1):
    """Cases 21-22, the other side: a maneuver of two steps runs (θ(T) reached by the rigid
    reference), and a log_every that divides the steps logs the last step, the same state as
    logging every step."""
    every = flexsim.run(s1)
    fifth = flexsim.run(s1, ["simulation.log_every=5"])
    assert fifth.log["time"][-1] == pytest.approx(0.05, abs=1e-12)
    np.testing.assert_array_equal(fifth.log["theta"][-1], every.log["theta"][-1])
    # two steps: it runs (RK4 ~5 % off); 20 steps: within RK4's (dt/T)^4 = 6e-6
    for T, rel in ((0.002, 0.1), (0.02, 1e-5)):
        short = flexsim.run(s1, [f"input.maneuver_time={T}", "input.theta_final=1e-6"])
        assert short.diverged is None
        assert short.log["rigid/theta"][-1, 0] == pytest.approx(1e-6, rel=rel)


def test_26_the_api_raises_scenario_error_with_the_key(s1, tmp_path):
    """Case 26: the API's bounds are the CLI's; every bad argument raises ScenarioError."""
    from flexsim.analysis.linearize import linearize
    from flexsim.analysis.modes import campbell

    sc = flexsim.load_scenario(s1)
    bad = [
        (lambda: flexsim.run_sweep(s1, tmp_path / "b", ["input.maneuver_time=0.5,1.0"],
                                   batch_size=-1, workers=1), "--batch-size"),
        (lambda: flexsim.load_scenario(s1, [1]), "--set"),
        (lambda: flexsim.run_sweep(s1, tmp_path / "s", ["input.maneuver_time=0.5:1:3"],
                                   random=5, seed=-1, workers=1), "--seed"),
        (lambda: campbell(sc, [float("nan")]), "--speed"),
        (lambda: campbell(sc, [-1.0]), "--speed"),
        (lambda: campbell(sc, np.zeros(100_000)), "--speed"),
        (lambda: campbell(sc, [0.0], n_modes=1000), "--modes"),
        (lambda: linearize(sc, 1e300), "--speed"),
        (lambda: flexsim.read_log(s1), "LOG"),
    ]
    for call, key in bad:
        with pytest.raises(ScenarioError) as e:
            call()
        assert e.value.key == key, (key, e.value)
    assert not (tmp_path / "b").exists() and not (tmp_path / "s").exists()


def test_10_modes_default_speeds_on_shipped_chains(tmp_path):
    """Case 10: ``flexsim modes`` without ``--speed`` on the shipped chains; at Ω = 0 the
    frequencies equal the imaginary parts of the poles of ``linearize`` (a second method: the
    eigenvalues of A)."""
    import json

    from flexsim.analysis.linearize import linearize
    from flexsim.analysis.modes import campbell

    for name in ("fig2_arm.yaml", "planar_two_link.yaml", "two_link_large_motion.yaml"):
        r = invoke("modes", ROOT / "scenarios" / name, "--json", "--no-plots")
        assert r.exit_code == 0, r.output
        c = json.loads(r.stdout)
        assert c["speed"][0] == 0.0 and len(c["speed"]) == 51
    sc = flexsim.load_scenario(ROOT / "scenarios" / "planar_two_link.yaml")
    c = campbell(sc, [0.0])
    poles = np.linalg.eigvals(linearize(sc, 0.0).A)
    w = np.sort(np.abs(poles.imag[poles.imag > 1e-6]))
    f = np.concatenate([c.in_plane[0], c.out_of_plane[0]])
    np.testing.assert_allclose(np.sort(f[np.isfinite(f) & (f > 1e-6)]), w, rtol=1e-6)
    r = invoke("modes", SEED, "--set", "links.0.modes=0", "--speed", "0:5:3", "--json",
               "--no-plots")
    assert r.exit_code == 0, r.output


# --------------------------------------------------------------------------- caps ---

def test_11_exact_engine_caps(s1, monkeypatch):
    """Case 11: the exact engine's RK4 steps (substeps included) are capped, GJ is bounded,
    the segments by memory; each refused before work, naming the key."""
    from flexsim.system import build_system

    for sets, key in ((["model.engine=exact", "links.0.EI=1e15", "simulation.duration=3"],
                       "simulation.duration"),
                      (["model.engine=exact", "links.0.GJ=1e30"], "links[0].GJ")):
        with pytest.raises(ScenarioError) as e:
            build_system(flexsim.load_scenario(s1, sets))
        assert e.value.key == key, e.value
    import flexsim.scenario as scenario_mod

    monkeypatch.setattr(scenario_mod, "available_memory", lambda: 1 << 30)     # 1 GiB
    with pytest.raises(ScenarioError) as e:
        build_system(flexsim.load_scenario(s1, ["model.engine=exact", "model.segments=400"]))
    assert e.value.key == "model.segments" and "5.96 GiB" in e.value.message  # 100 B × 400³


@pytest.mark.parametrize("n_links, modes", [(300, 50), (3000, 3)])
def test_12_links_and_modes_are_capped(n_links, modes, tmp_path):
    """Case 12: 300 links × 50 modes and 3,000 links × 3 modes are refused at validation."""
    p = tmp_path / "big.yaml"              # one link, repeated by YAML aliases
    p.write_text("simulation: {duration: 0.05, dt: 0.001}\nlinks:\n"
                 f"  - &l {{length: 3.657, mass_per_length: 4.015, EI: 756.65, modes: {modes}}}\n"
                 + "  - *l\n" * (n_links - 1))
    for cmd in ("run", "modes", "linearize"):
        refused(invoke(cmd, p, "--out", tmp_path / "big.h5"), "links")


def test_30_table_numbers_are_ascii(s6, tmp_path):
    """Case 30: ``1_000``, Arabic-Indic and fullwidth digits are not numbers in a table."""
    for text in ("1_0", "١٠", "１０"):
        (tmp_path / "tq.csv").write_text(f"time,torque\n0,{text}\n0.05,0\n", encoding="utf-8")
        refused(invoke("run", s6, "--out", tmp_path / "t.h5", "--no-plots"), "input.file",
                "not a number")
    (tmp_path / "tq.csv").write_text("time,torque\n0, 1e1\n0.05,-0.5\n")
    res = flexsim.run(s6)
    assert res.log["torque"][0, 0] == 10.0


# ------------------------------------------------------------- pool workers, signals ---

def _sigint_ignored() -> bool:
    """In a spawned child, before any flexsim code: is SIGINT ignored (from the parent)?"""
    import signal

    return signal.getsignal(signal.SIGINT) == signal.SIG_IGN


def test_18_pool_workers_ignore_ctrl_c_from_their_start(tmp_path):
    """Case 18: workers are spawned with SIGINT ignored (an ignored signal survives exec), so
    a Ctrl-C while they import prints no traceback; the sweep's own handler is restored."""
    import multiprocessing as mp
    import signal
    from concurrent.futures import ProcessPoolExecutor

    from flexsim.sweep.execute import _children_ignore_sigint

    before = signal.getsignal(signal.SIGINT)
    with _children_ignore_sigint():
        ex = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"))
        fut = ex.submit(_sigint_ignored)
    assert signal.getsignal(signal.SIGINT) is before
    try:
        assert fut.result(timeout=120) is True
    finally:
        ex.shutdown()
    # the control: a pool started from a process that handles SIGINT, without the guard
    # (set here: a suite launched in the background inherits SIGINT ignored, and so would
    # every child)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        plain = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"))
        fut = plain.submit(_sigint_ignored)
    finally:
        if before is not None:           # (None: not a handler Python installed)
            signal.signal(signal.SIGINT, before)
    with plain:
        assert fut.result(timeout=120) is False


def test_31_kill_9_leaves_no_leaked_semaphore_warning(tmp_path):
    """Case 31: after ``kill -9`` of a sweep with a process pool, the resource tracker cleans
    up without printing "leaked semaphore"; the workers exit too."""
    import signal
    import subprocess
    import sys
    import time

    data = s1_data()
    data["simulation"]["duration"] = 2.0
    sc = write_yaml(tmp_path / "k.yaml", data)
    p = subprocess.Popen([sys.executable, "-m", "flexsim.cli", "sweep", str(sc), "--vary",
                          "input.maneuver_time=0.5:1.0:200", "--workers", "2", "--batch-size",
                          "1", "--out", str(tmp_path / "K"), "--no-plots", "--json"],
                         stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, cwd=tmp_path,
                         env={**os.environ,
                              "PYTHONPATH": str(Path(flexsim.__file__).parents[1])})
    children = Path(f"/proc/{p.pid}/task/{p.pid}/children")
    t0 = time.monotonic()
    while time.monotonic() - t0 < 60 and len(children.read_text().split()) < 3:
        time.sleep(0.05)                    # the resource tracker and two workers
    workers = [int(x) for x in children.read_text().split()]
    assert len(workers) >= 3
    time.sleep(0.3)
    os.kill(p.pid, signal.SIGKILL)
    err = p.stderr.read().decode()          # until every holder of the pipe has exited
    p.wait()
    assert "leaked" not in err and "Traceback" not in err, err

    def alive() -> list[int]:
        out = []
        for w in workers:
            try:
                if "zombie" not in Path(f"/proc/{w}/status").read_text():
                    out.append(w)
            except OSError:
                pass
        return out

    t0 = time.monotonic()
    while alive() and time.monotonic() - t0 < 20:
        time.sleep(0.1)
    assert not alive()
