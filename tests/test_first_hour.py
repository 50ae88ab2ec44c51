"""Issue 14, the first hour of a new user: chain rest-to-rest design (θ_f reached by the rigid
arm), initial tip deflection in metres, help and CLI (--version, units and defaults, converge at
80 columns, linearize inputs and the equilibrium warning, python-control), the API
(``flexsim.sweep.read_summary``, ``print(log)``) and sweeps (resume from the summary alone,
default folder, diverged rows, CSV numbers and units)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import flexsim
from flexsim.build import build, tip_deflection_coordinates
from flexsim.cli import app
from flexsim.controllers.profiles import Profile, TableProfile, design_amplitude
from flexsim.model.beam import beam_modes
from flexsim.sweep import default_out_dir, load_sweep, read_summary, run_sweep
from tests.conftest import ROOT, SEED

TWO = ROOT / "scenarios" / "planar_two_link.yaml"
FIG2 = ROOT / "scenarios" / "fig2_arm.yaml"
HANG = "initial.theta=[-1.5707963267948966, 0.0]"   # link 1 hanging down, link 2 in line
ONE_MODE = ["links.0.modes=1", "links.1.modes=1", "simulation.dt=0.0005"]


def invoke(*args, **kw):
    return CliRunner().invoke(app, [str(a) for a in args], **kw)


def _inputs(*items: str) -> str:
    return "input=[" + ", ".join(items) + "]"


def _rigid_at(log, t: float) -> np.ndarray:
    """The rigid arm's frame angles at time t, as moved from t = 0."""
    i = int(np.argmin(np.abs(log["time"] - t)))
    assert abs(log["time"][i] - t) < 1e-9
    return log["rigid/theta"][i] - log["rigid/theta"][0]


# ------------------------------------------------------------ 1. chain rest-to-rest design ---

def test_chain_theta_final_is_reached_by_the_rigid_arm():
    """planar_two_link with θ_f on both joints (sine, T = 1 s and 0.8 s): the rigid reference
    (rigid/theta) reaches θ(0) + θ_f at T to 1e-6 and stays there (the old one-inertia design
    reached 1.46 rad for 1.0)."""
    res = flexsim.run(TWO, ["simulation.duration=1.0", _inputs(
        "{profile: sine, theta_final: 1.0, maneuver_time: 1.0}",
        "{profile: sine, theta_final: 0.5, maneuver_time: 0.8}")])
    assert res.diverged is None
    log = res.log
    assert abs(_rigid_at(log, 1.0)[0] - 1.0) < 1e-6
    assert abs(_rigid_at(log, 0.8)[1] - 0.5) < 1e-6
    assert np.all(np.abs(log["rigid/theta"][-1] - [1.0, 0.5]) < 1e-6)
    np.testing.assert_array_equal(log.attrs["theta_final"], [1.0, 0.5])
    assert res.summary["rigid_theta1_at_T_rad"] == pytest.approx(1.0, abs=1e-6)


def test_chain_theta_final_with_gravity_bang_bang():
    """Vertical plane with gravity, bang-bang (torque jumps at T/2 and T): still exact; after T
    the designed torque holds the arm against gravity."""
    res = flexsim.run(TWO, ["simulation.duration=1.0", "plane=vertical", "gravity=9.81", HANG,
                            *ONE_MODE, _inputs(
                                "{profile: bang-bang, theta_final: 0.3, maneuver_time: 1.0}",
                                "{profile: bang-bang, theta_final: 0.2, maneuver_time: 0.8}")])
    assert res.diverged is None
    log = res.log
    assert abs(_rigid_at(log, 1.0)[0] - 0.3) < 1e-6
    assert abs(_rigid_at(log, 0.8)[1] - 0.2) < 1e-6
    # between 0.8 s and 1 s joint 2 is at rest while link 1 still moves: coupling compensated
    i = log["time"] >= 0.8
    assert np.max(np.abs(log["rigid/theta"][i, 1] - log["rigid/theta"][0, 1] - 0.2)) < 1e-6
    assert abs(log["torque"][-1, 0]) > 1.0      # the holding torque against gravity


def test_chain_theta_final_beside_a_given_torque():
    """Joint 1 designed (versine, θ_f = 0.4), joint 2 driven by its own amplitude: the design
    solves for T_1 and θ̈_2 together, so θ_1 still arrives; θ_2 moves as its torque makes it."""
    sets = ["simulation.duration=1.0", *ONE_MODE, _inputs(
        "{profile: versine, theta_final: 0.4, maneuver_time: 1.0}",
        "{profile: sine, amplitude: 5.0, maneuver_time: 0.5}")]
    system = build(flexsim.load_scenario(TWO, sets))
    assert isinstance(system.torque.profiles[0], TableProfile)
    assert isinstance(system.torque.profiles[1], Profile)      # kept as given
    log = flexsim.simulate(TWO, sets)
    assert abs(_rigid_at(log, 1.0)[0] - 0.4) < 1e-6
    assert abs(_rigid_at(log, 1.0)[1]) > 1e-2


def test_single_coordinate_keeps_the_closed_form_amplitude():
    """One coordinate without gravity (the single link, also through the chain engine and the
    exact engine): A = 2π I θ_f / T², no table."""
    seed = build(flexsim.load_scenario(SEED))
    I1 = seed.integrals.I_origin
    assert seed.torque.A[0] == pytest.approx(2 * math.pi * I1 * 2.0 / 1.0**2, rel=1e-14)
    damped = build(flexsim.load_scenario(SEED, ["links.0.damping=0.01"]))   # a chain run
    prof = damped.torque.profiles[0]
    assert isinstance(prof, Profile)
    assert prof.A[0] == pytest.approx(float(design_amplitude("sine", I1, 2.0, 1.0)), rel=1e-12)


# ------------------------------------------------------------- 2. initial tip deflection ---

def test_initial_tip_deflection_in_metres_single_link_and_chain():
    log = flexsim.simulate(SEED, ["initial.tip_deflection=[0.02]", "simulation.duration=0.002"])
    assert log["tip_deflection"][0, 0] == pytest.approx(0.02, rel=1e-12)
    assert np.any(log["modal"][0] != 0.0)
    log = flexsim.simulate(TWO, ["initial.tip_deflection=[0.02, -0.01]",
                                 "simulation.duration=0.001"])
    np.testing.assert_allclose(log["tip_deflection"][0], [0.02, -0.01], rtol=1e-12)
    log = flexsim.simulate(FIG2, ["initial.tip_deflection=[0.01, 0.005]",
                                  "simulation.duration=0.0005"])
    np.testing.assert_allclose(log["tip_deflection"][0], [0.01, 0.005], rtol=1e-12)
    assert not np.any(log["tip_deflection_out"][0])              # in-plane only


def test_tip_deflection_shape_is_the_static_tip_load_shape():
    """Clamped-free functions represent the clamped static shape: the projection alone gives
    the tip to 2 % with 3 modes (the scale is ~1) and the shape to 0.5 % of the tip, tighter
    with 6 modes."""
    L = 3.657
    xi = np.linspace(0.0, L, 101)
    target = 0.01 * (3 * xi**2 * L - xi**3) / (2 * L**3)
    err = {}
    for n in (3, 6):
        modes = beam_modes("clamped-free", n, L, 4.015, 756.65)
        u = tip_deflection_coordinates(modes, 0.01)
        w = modes.phi(xi).T @ u
        assert w[-1] == pytest.approx(0.01, rel=1e-12)
        err[n] = float(np.max(np.abs(w - target))) / 0.01
        xq, wq = np.polynomial.legendre.leggauss(200)       # the bare projection ∫ m φ w
        xq, wq = 0.5 * L * (xq + 1), 0.5 * L * wq
        raw = 4.015 * modes.phi(xq) @ (wq * 0.01 * (3 * xq**2 * L - xq**3) / (2 * L**3))
        assert abs(float(modes.phi(np.array([L]))[:, 0] @ raw) / 0.01 - 1.0) < 0.02
    assert err[3] < 5e-3 and err[6] < err[3]


@pytest.mark.parametrize("sets, msg", [
    (["initial.tip_deflection=[0.01]", "initial.modal=[0.0, 0.0, 0.0]"], "not both"),
    (["initial.tip_deflection=[0.01, 0.02]"], "one per link"),
    (["initial.tip_deflection=[0.01]", "links.0.modes=0"], "no in-plane modes"),
])
def test_tip_deflection_refusals(tmp_path, sets, msg):
    args = ["run", SEED, "--no-plots", "--out", tmp_path / "o.h5"]
    for s in sets + ["simulation.duration=0.01"]:
        args += ["--set", s]
    r = invoke(*args)
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: initial.tip_deflection:")
    assert msg in lines[0]
    assert not (tmp_path / "o.h5").exists()


# ----------------------------------------------------------------------- 3. help and CLI ---

def test_version():
    r = invoke("--version")
    assert r.exit_code == 0 and r.stdout.strip() == f"flexsim {flexsim.__version__}"


def _help(*cmd: str) -> str:
    r = invoke(*cmd, "--help", env={"COLUMNS": "80"})
    assert r.exit_code == 0, r.output
    assert max(len(ln) for ln in r.stdout.splitlines()) <= 80
    return " ".join(r.stdout.split())


def test_help_units_and_defaults():
    t1 = _help("table1")
    for opt, unit in (("--mass", "[kg/m]"), ("--length", "[m]"), ("--EI", "[N m^2]")):
        assert unit in t1.split(opt, 1)[1].split("--", 1)[0], opt
    assert "[rad/s]" in _help("modes").split("--speed", 1)[1].split("--joint", 1)[0]
    sw = _help("sweep")
    assert "[default: results/sweep-<scenario name>" in sw.split("--out", 1)[1]
    assert "[default: the machine's cores]" in sw.split("--workers", 1)[1]
    from flexsim.sweep.plan import DEFAULT_BATCH

    assert f"[default: {DEFAULT_BATCH}]" in sw.split("--batch-size", 1)[1]
    assert "read back" in sw.split("--resume", 1)[1].split("--overwrite", 1)[0]


def test_converge_table_fits_80_columns():
    # (a run that ends before T reports no θ(T): it runs to T = 1 s here)
    r = invoke("converge", SEED, "--modes", "1:2", "--set", "simulation.duration=1.0",
               env={"COLUMNS": "80"})
    assert r.exit_code == 0, r.output
    table = [ln for ln in r.stdout.splitlines() if not ln.startswith("columns:")]
    assert "…" not in r.stdout and max(len(ln) for ln in table) <= 80
    assert "θ(T)" in r.stdout and "[rad]" in r.stdout
    legend = next(ln for ln in r.stdout.splitlines() if ln.startswith("columns:"))
    for key in ("theta_at_T_rad", "max_abs_tip_deflection_m", "error_estimate_modes_scaled"):
        assert key in legend


def test_linearize_chain_inputs_and_equilibrium_warning(tmp_path):
    r = invoke("linearize", FIG2, "--out", tmp_path / "l.h5")
    assert r.exit_code == 0, r.output
    assert "30 states, 3 inputs (T_psi, T_theta1, T_theta2)" in r.stdout
    warn = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(warn) == 1 and warn[0].startswith("warning: the linearisation point is not an "
                                                 "equilibrium")
    with h5py.File(tmp_path / "l.h5") as fh:
        assert fh["B"].shape == (30, 3) and fh.attrs["inputs"] == "T_psi,T_theta1,T_theta2"
        res = fh["residual_force"][()]
        assert not fh.attrs["equilibrium"]
    assert abs(res[1]) > 1.0                               # gravity on θ_1 [N m]
    r = invoke("linearize", TWO, "--out", tmp_path / "p.h5", "--json")
    assert r.exit_code == 0 and not r.stderr.strip(), r.output     # at rest: an equilibrium
    d = json.loads(r.stdout)
    assert d["inputs"] == ["T_theta1", "T_theta2"] and d["equilibrium"] is True
    r = invoke("linearize", SEED, "--out", tmp_path / "s.h5")
    assert "1 input (torque)" in r.stdout


def test_python_control_statespace_with_names():
    control = pytest.importorskip("control")
    from flexsim.analysis.linearize import linearize, to_statespace

    lm = linearize(flexsim.load_scenario(FIG2))
    ss = to_statespace(lm)
    assert isinstance(ss, control.StateSpace)
    assert (ss.ninputs, ss.noutputs, ss.nstates) == (3, 10, 30)
    assert ss.input_labels == ["T_psi", "T_theta1", "T_theta2"]
    assert ss.output_labels == list(lm.outputs) and ss.state_labels == list(lm.states)
    np.testing.assert_array_equal(ss.A, lm.A)
    seed = lm.__class__.to_statespace(linearize(flexsim.load_scenario(SEED)))
    assert seed.input_labels == ["torque"] and seed.output_labels == ["q", "q_dot"]


# ------------------------------------------------------------------------------- 4. API ---

def test_read_summary_through_the_api_names(tmp_path):
    rep = flexsim.run_sweep(SEED, tmp_path / "sw", ["input.maneuver_time=0.8,1.0"],
                            ["simulation.duration=0.3"], workers=1)
    a = flexsim.sweep.read_summary(rep.out_dir / "summary.h5")   # as the docstring writes it
    b = flexsim.read_summary(rep.out_dir / "summary.h5")
    c = read_summary(rep.out_dir / "summary.h5")
    assert sorted(a) == sorted(c) and list(a["input.maneuver_time"]) == [0.8, 1.0]
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def test_print_log_is_short():
    log = flexsim.simulate(TWO, ["simulation.duration=0.01"])
    text = str(log)
    assert text == repr(log) and len(text) < 1500 and "\n" not in text
    assert text.startswith("Log('planar-two-link', ")
    assert "records" in text and "t = 0 … 0.01 s" in text
    assert f"theta ({log['theta'].shape[0]}×2, rad)" in text
    assert "array(" not in text


# ---------------------------------------------------------------------------- 5. sweeps ---

SW_SET = ["simulation.duration=0.7", "input.theta_final=0.2"]
SW_VARY = ["input.maneuver_time=0.3:0.6:3"]      # linspace: 0.44999999999999996 in the middle


def _rows(path: Path) -> dict:
    t = read_summary(path)
    order = np.argsort(t["case"])
    return {k: v[order] for k, v in t.items()}


def test_resume_from_the_summary_alone(tmp_path):
    sw = load_sweep(SEED, SW_VARY, SW_SET)
    run_sweep(sw, tmp_path / "full", workers=1, plots=False)
    part = tmp_path / "part"
    calls = []

    def stop(n_new, steps):
        calls.append(n_new)
        if len(calls) == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sw, part, workers=1, batch_size=1, plots=False, progress=stop)
    assert len(read_summary(part / "summary.h5")["case"]) == 1
    r = invoke("sweep", SEED, "--resume", "--out", part, "--workers", 1, "--no-plots",
               "--json")                                   # no --vary, no --set
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["run"] == 2
    a, b = _rows(tmp_path / "full" / "summary.h5"), _rows(part / "summary.h5")
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    # the API reads it back too (nothing left to run)
    assert flexsim.run_sweep(SEED, part, resume=True, workers=1).n_run == 0
    # the same --set again changes nothing; another one is another sweep
    r = invoke("sweep", SEED, "--resume", "--out", part, "--workers", 1, "--no-plots",
               "--set", "simulation.duration=0.7")
    assert r.exit_code == 0, r.output
    r = invoke("sweep", SEED, "--resume", "--out", part, "--workers", 1, "--no-plots",
               "--set", "simulation.duration=0.8")
    assert r.exit_code == 2 and _error_lines(r)[0].startswith("error: --resume:"), r.output


def _error_lines(r) -> list[str]:
    return [ln for ln in r.stderr.splitlines() if ln.strip()]


def test_resume_of_an_old_summary(tmp_path):
    """A summary without the stored definition (older flexsim) still resumes with --vary, and
    without it says what to do in one line."""
    sw = load_sweep(SEED, SW_VARY, SW_SET)
    run_sweep(sw, tmp_path, workers=1, plots=False)
    with h5py.File(tmp_path / "summary.h5", "a") as fh:
        del fh["definition"]
    r = invoke("sweep", SEED, "--resume", "--out", tmp_path, "--workers", 1, "--no-plots")
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: --resume:") and "--vary" in lines[0]
    rep = run_sweep(sw, tmp_path, workers=1, resume=True, plots=False)
    assert rep.n_run == 0
    r = invoke("sweep", SEED, "--resume", "--out", tmp_path / "none", "--workers", 1)
    assert r.exit_code == 2 and _error_lines(r) == [_error_lines(r)[0]], r.output
    assert _error_lines(r)[0].startswith("error: --vary:")


def test_default_folder_not_doubled(tmp_path, monkeypatch):
    assert default_out_dir("seed-open-loop") == Path("results/sweep-seed-open-loop")
    assert default_out_dir("sweep-two-link-payload") == Path("results/sweep-two-link-payload")
    data = yaml.safe_load(SEED.read_text())
    data["name"] = "sweep-tiny"
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    monkeypatch.chdir(tmp_path)
    r = invoke("sweep", path, "--vary", "input.maneuver_time=0.8,1.0", "--set",
               "simulation.duration=0.05", "--workers", 1, "--no-plots", "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["out"] == str(Path("results") / "sweep-tiny")
    assert (tmp_path / "results" / "sweep-tiny" / "summary.h5").is_file()
    # --resume without --out finds that folder again
    r = invoke("sweep", path, "--resume", "--workers", 1, "--no-plots", "--json")
    assert r.exit_code == 0 and json.loads(r.stdout)["run"] == 0, r.output


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_diverged_rows_keep_their_inputs(tmp_path):
    sw = load_sweep(SEED, ["input.maneuver_time=0.2,1.0"], ["simulation.duration=1.0"])
    run_sweep(sw, tmp_path, workers=1, plots=False)
    rows = _rows(tmp_path / "summary.h5")
    assert list(rows["diverged"]) == [True, False]
    assert rows["theta_final_rad"][0] == 2.0
    assert rows["maneuver_time_s"][0] == pytest.approx(0.2, abs=1e-12)
    assert rows["input.maneuver_time"][0] == 0.2
    assert np.isnan(rows["theta_end_rad"][0]) and np.isnan(rows["max_abs_torque_Nm"][0])


def test_csv_numbers_and_units(tmp_path):
    sw = load_sweep(SEED, SW_VARY + ["links.0.modes=2,3"], SW_SET)
    assert sw.vary[0].values[1] == 0.44999999999999996       # linspace, as numpy makes it
    run_sweep(sw, tmp_path, workers=1, plots=False)
    with open(tmp_path / "summary.csv", newline="", encoding="utf-8") as fh:
        table = list(csv.reader(fh))
    head = table[0]
    assert head[:3] == ["case", "input.maneuver_time [s]", "links.0.modes (count)"]
    assert "theta_final_rad" in head                         # metric names carry their unit
    col = [row[1] for row in table[1:]]
    assert "0.45" in col and "0.44999999999999996" not in col
    cells = [c for row in table[1:] for c in row[3:] if c not in ("True", "False", "nan")]
    assert cells and all(c == repr(float(f"{float(c):.12g}")) for c in cells)   # 12 digits
    h5 = _rows(tmp_path / "summary.h5")                       # HDF5 keeps full precision
    assert 0.44999999999999996 in list(h5["input.maneuver_time"])


def test_sweep_of_a_designed_chain_equals_its_run(tmp_path):
    """Chain cases with a designed (table) torque run in a sweep as in flexsim run."""
    fixed = ["simulation.duration=0.3", *ONE_MODE, _inputs(
        "{profile: sine, theta_final: 0.1, maneuver_time: 0.3}", "null")]
    sw = load_sweep(TWO, ["input.0.theta_final=0.1,0.2"], fixed)
    run_sweep(sw, tmp_path, workers=1, plots=False)
    rows = _rows(tmp_path / "summary.h5")
    for i, th in enumerate((0.1, 0.2)):
        ref = flexsim.run(TWO, fixed + [f"input.0.theta_final={th}"]).summary
        assert rows["theta1_end_rad"][i] == pytest.approx(ref["theta1_end_rad"], rel=1e-10)
        assert rows["theta1_final_rad"][i] == th
        assert ref["rigid_theta1_end_rad"] == pytest.approx(th, abs=1e-6)


def test_designed_joint_beside_an_unactuated_one():
    """Joint 1 without input (free, zero torque), joint 2 designed: θ_2 arrives while link 1
    swings as the coupling makes it."""
    sets = ["simulation.duration=0.3", *ONE_MODE, _inputs(
        "null", "{profile: sine, theta_final: 0.1, maneuver_time: 0.3}")]
    log = flexsim.simulate(TWO, sets)
    moved = _rigid_at(log, 0.3)
    assert abs(moved[1] - 0.1) < 1e-6 and abs(moved[0]) > 1e-3
    np.testing.assert_array_equal(log["torque"][:, 0], 0.0)


def test_diverged_run_draws_the_partial_log(tmp_path):
    """A run that diverges keeps its partial log and draws its plots from it (exit 3)."""
    from typer.testing import CliRunner

    from flexsim.cli import app

    out = tmp_path / "conv.h5"
    r = CliRunner().invoke(app, ["run", str(ROOT / "scenarios" / "spinup_6_conventional.yaml"),
                                 "--set", "simulation.duration=9.5", "--out", str(out)])
    assert r.exit_code == 3, r.output
    assert "plots of the run so far" in r.output
    pngs = sorted(p.name for p in tmp_path.glob("conv_*.png"))
    assert "conv_tip.png" in pngs and len(pngs) >= 3


# ------------------------------------------------ 7. the README's examples, in its order ---

README = ROOT / "README.md"
QUICKSTART = ('pip install -e . && flexsim run scenarios/seed_open_loop.yaml\n'
              'pip install -e ".[test]" && python -m pytest -q\n')


def readme_examples() -> list[tuple[str, object, int]]:
    """The README's examples in order: ("cli", argv, expected exit status) for every
    ``flexsim`` command of its bash blocks (after ``&&`` in the Quickstart; a trailing
    ``# exit N`` gives the status), ("python", code, 0) for its Python blocks."""
    import re
    import shlex

    out: list[tuple[str, object, int]] = []
    for lang, body in re.findall(r"```(bash|python)\n(.*?)```", README.read_text(), re.S):
        if lang == "python":
            out.append(("python", body, 0))
            continue
        for line in body.splitlines():
            if "flexsim " not in line:
                continue
            cmd, _, comment = line[line.index("flexsim "):].partition("#")
            code = re.match(r"\s*exit (\d+)", comment)
            out.append(("cli", shlex.split(cmd)[1:], int(code.group(1)) if code else 0))
    return out


def test_readme_is_a_guide_with_its_quickstart():
    text = README.read_text()
    assert len(text.splitlines()) <= 360
    assert f"```bash\n{QUICKSTART}```" in text          # the two commands, byte for byte
    assert "python -m pytest -q" in (ROOT / ".ci" / "run").read_text()
    for head in ("## Quickstart", "## What flexsim is", "## Frames, angles and signs",
                 "## Commands", "## Scenario keys", "## Python API", "## What flexsim promises",
                 "## Layout", "## Errors every answer carries",
                 "## Closed loop: which controller copes"):
        assert f"\n{head}\n" in text, head
    for link in ("docs/scenario_keys.md", "docs/validation.md", "docs/benchmarks.md",
                 "docs/frames.png"):
        assert f"({link})" in text and (ROOT / link).is_file(), link
    import re

    from flexsim.scenario import load_yaml_text, validate

    (block,) = re.findall(r"```yaml\n(.*?)```", text, re.S)     # the scenario it shows loads
    sc = validate(load_yaml_text(block), ROOT, "readme")
    assert sc.spec.links[0].EI == 756.65 and sc.spec.initial.equilibrium == "none"
    cmds = {a[0] for kind, a, _ in readme_examples() if kind == "cli"}
    assert cmds == {"run", "verify", "export", "plot", "animate", "modes", "table1",
                    "converge", "linearize", "sweep"}          # one example each, at least


def test_frames_figure_is_drawn_by_its_script(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("frames_figure",
                                                  ROOT / "docs" / "frames_figure.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    from PIL import Image

    out = mod.draw(tmp_path / "frames.png")
    with Image.open(out) as new, Image.open(ROOT / "docs" / "frames.png") as shipped:
        assert new.size == shipped.size and min(new.size) >= 500


@pytest.mark.slow
def test_first_hour_runs_the_readme_examples_in_order(tmp_path, monkeypatch):
    """A new user's first hour: every command and Python block of the README, in its order,
    in a fresh folder with the shipped scenarios; each must exit as the README says."""
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")
    monkeypatch.chdir(tmp_path)
    steps = readme_examples()
    assert steps[0] == ("cli", ["run", "scenarios/seed_open_loop.yaml"], 0)
    for kind, what, code in steps:
        if kind == "python":
            exec(compile(what, "README.md", "exec"), {})
            continue
        r = CliRunner().invoke(app, what)
        assert r.exit_code == code, (what, r.output[-2000:])
    assert (tmp_path / "results" / "seed-open-loop.h5").is_file()
    assert (tmp_path / "results" / "csv" / "seed-open-loop.csv").is_file()
    assert (tmp_path / "results" / "seed-open-loop.gif").is_file()
    assert (tmp_path / "results" / "sweep-T-EI" / "summary.csv").is_file()
    assert not (ROOT / "scenarios" / "results").exists()
