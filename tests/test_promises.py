"""The promises of flexsim on every path (issue #25): the 31 cases of the second adversarial
pass, each a regression test with its fixture built here (``tmp_path``).  The promises and how
each is checked: docs/notes-issue25.md.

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
