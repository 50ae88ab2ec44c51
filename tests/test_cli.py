"""The command line: exit codes, overrides, JSON, bad inputs, no file left after a failure."""

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from flexsim.cli import app
from flexsim.table1 import PAPER

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_table1_json_matches_paper():
    r = invoke("table1", "--json")
    assert r.exit_code == 0
    d = json.loads(r.stdout)
    np.testing.assert_allclose(d["h"], PAPER["h"], atol=1e-3)
    np.testing.assert_allclose(d["m"], 1.0, atol=1e-12)
    np.testing.assert_allclose(d["k"], PAPER["k"], rtol=1e-3)


def test_table1_options():
    r = invoke("table1", "--json", "--modes", 2, "--shape", "clamped-free", "--EI", 1.0,
               "--mass", 1.0, "--length", 1.0)
    d = json.loads(r.stdout)
    # clamped-free k_11 = λ_1⁴ for unit beam data
    assert d["k"][0] == pytest.approx(1.87510407**4, rel=1e-8)
    assert len(d["h"]) == 2 and len(d["h"][0]) == 2
    r = invoke("table1")
    assert r.exit_code == 0 and "6.397" in r.stdout and "17.905" in r.stdout


@pytest.mark.parametrize("args, key", [
    (("--modes", 0), "--modes"), (("--EI", -3), "--EI"), (("--shape", "hinged"), "--shape"),
    (("--length", "nan"), "--length")])
def test_table1_bad_options(args, key):
    r = invoke("table1", *args)
    assert r.exit_code == 2
    assert key in r.stderr and "Traceback" not in r.output


def test_run_writes_log_plots_and_summary(tmp_path, seed_path):
    out = tmp_path / "seed.h5"
    r = invoke("run", seed_path, "--out", out, "--json", "--set", "simulation.duration=1.2")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert s["theta_at_T_rad"] > 2.0  # the paper: θ(T) > θ_f with stiffening
    assert s["rigid_theta_at_T_rad"] == pytest.approx(2.0, abs=1e-9)
    with h5py.File(out) as fh:
        N = fh["time"].shape[0]
        assert N == 1201 and fh["time"][-1] == pytest.approx(1.2)
        for key, shape in [("theta", (N, 1)), ("theta_dot", (N, 1)), ("q", (N, 1)),
                           ("q_dot", (N, 1)), ("modal", (N, 3)), ("modal_dot", (N, 3)),
                           ("torque", (N, 1)), ("tip_deflection", (N, 1)),
                           ("tip_position", (N, 3)), ("energy/work", (N,)),
                           ("energy/kinetic", (N,)), ("energy/strain", (N,)),
                           ("energy/gravity", (N,)), ("energy/vibration", (N,))]:
            assert fh[key].shape == shape, key
            assert fh[key].dtype == np.float64
            assert fh[key].attrs["units"]
        sc = yaml.safe_load(fh.attrs["scenario"])
        assert sc["simulation"]["duration"] == 1.2  # the text after overrides
        assert fh.attrs["flexsim_version"] and fh.attrs["created"]
        # the encoder angle is θ + φ'(0)·u (Eq. 27)
        assert np.abs(fh["q"][:, 0] - fh["theta"][:, 0]).max() > 1e-3
        # tip position: the inextensible link's foreshortening keeps the tip within L of the
        # pin, and the tip lies on the side of the frame axis its deflection says
        tip = fh["tip_position"][()]
        th, w = fh["theta"][:, 0], fh["tip_deflection"][:, 0]
        r_tip = np.linalg.norm(tip, axis=1)
        assert r_tip.max() <= 3.657 + 1e-12 and r_tip.min() < 3.657 - 0.01
        side = np.cos(th) * tip[:, 1] - np.sin(th) * tip[:, 0]
        np.testing.assert_allclose(side, w, atol=1e-12)
    assert {p.name for p in tmp_path.glob("*.png")} == {
        f"seed_{k}.png" for k in ("theta", "theta_dot", "torque", "energy", "tip")}
    assert not list(tmp_path.glob(".*"))  # no temporary files left


def test_run_default_output_and_no_plots(tmp_path, seed_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = invoke("run", seed_path, "--no-plots", "--set", "simulation.duration=0.1")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "results" / "seed-open-loop.h5").exists()
    assert not list((tmp_path / "results").glob("*.png"))
    assert "max |tip deflection|" in r.stdout


def _scenario(tmp_path, seed_path, edit):
    data = yaml.safe_load(Path(seed_path).read_text())
    edit(data)
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


BAD = [
    (lambda d: d["links"][0].update(EI=-3.0), "links[0].EI"),
    (lambda d: d["links"][0].update(length=0), "links[0].length"),
    (lambda d: d["links"][0].update(mass_per_length="heavy"), "links[0].mass_per_length"),
    (lambda d: d["links"][0].update(modes=-1), "links[0].modes"),
    (lambda d: d["links"][0].update(modes=2.5), "links[0].modes"),
    (lambda d: d["links"][0].update(colour="red"), "links[0].colour"),
    (lambda d: d["links"][0].pop("EI"), "links[0].EI"),
    (lambda d: d["simulation"].update(dt=0), "simulation.dt"),
    (lambda d: d["simulation"].update(dt=0.03), "simulation.dt"),  # beyond RK4 stability
    (lambda d: d["simulation"].update(duration=float("nan")), "simulation.duration"),
    (lambda d: d.update(extra=1), "extra"),
    (lambda d: d["input"].update(profile="square"), "input.profile"),
    (lambda d: d["input"].update(amplitude=10.0), "input.theta_final"),
    (lambda d: d["input"].pop("maneuver_time"), "input.maneuver_time"),
    (lambda d: d.update(initial={"theta": [0, 1]}), "initial.theta"),
    (lambda d: d.update(initial={"modal": [0.1]}), "initial.modal"),
    (lambda d: d["input"].update(profile="table", file="missing.csv", theta_final=None,
                                 maneuver_time=None), "input.file"),
    (lambda d: d["links"][0].update(shape="free-free"), "links[0].shape"),
    (lambda d: d["links"].append(dict(d["links"][0], shape="free-free")), "input"),
    (lambda d: d["links"].append(dict(d["links"][0], shape="free-free")) or d.update(
        input=[d["input"], d["input"], d["input"]]), "input"),
    (lambda d: d["links"][0].update(modes_out=2), "links[0].EI_out"),
    (lambda d: d.update(payload={"mass": -1.0}), "payload.mass"),
    (lambda d: d.update(plane="diagonal"), "plane"),
    (lambda d: d.update(links=[]), "links"),
]


@pytest.mark.parametrize("edit, key", BAD)
def test_bad_scenarios_exit_2_naming_the_key(tmp_path, seed_path, edit, key):
    out = tmp_path / "out.h5"
    r = invoke("run", _scenario(tmp_path, seed_path, edit), "--out", out)
    assert r.exit_code == 2, r.output
    line = r.stderr.strip()
    assert "\n" not in line and line.startswith(f"error: {key}:"), line
    assert "Traceback" not in r.output
    assert not out.exists() and not list(tmp_path.glob("*.png"))
    assert not list(tmp_path.glob(".out.h5*"))


@pytest.mark.parametrize("text, where", [
    ("links: [\n  - length: 1\n", "malformed YAML"),
    ("- just\n- a list\n", "top level"),
    (b"\xff\xfe\x00bin", "not UTF-8"),
])
def test_malformed_files(tmp_path, text, where):
    p = tmp_path / "x.yaml"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    r = invoke("run", p, "--out", tmp_path / "x.h5")
    assert r.exit_code == 2 and where in r.stderr and r.stderr.startswith("error: scenario:")
    assert not (tmp_path / "x.h5").exists()


def test_missing_scenario_file(tmp_path):
    r = invoke("run", tmp_path / "nope.yaml")
    assert r.exit_code == 2 and "file not found" in r.stderr


@pytest.mark.parametrize("item, key", [
    ("links.3.EI=1", "links.3"), ("noequals", "--set"), ("links.x.EI=1", "links.x"),
    ("simulation.dt=[", "simulation.dt"), ("links.0.EI=abc", "links[0].EI")])
def test_bad_overrides(tmp_path, seed_path, item, key):
    r = invoke("run", seed_path, "--out", tmp_path / "o.h5", "--set", item)
    assert r.exit_code == 2 and r.stderr.startswith(f"error: {key}:"), r.stderr
    assert not (tmp_path / "o.h5").exists()


def test_set_changes_the_physics(tmp_path, seed_path):
    a = json.loads(invoke("run", seed_path, "--out", tmp_path / "a.h5", "--json", "--no-plots",
                          "--set", "simulation.duration=1").stdout)
    b = json.loads(invoke("run", seed_path, "--out", tmp_path / "b.h5", "--json", "--no-plots",
                          "--set", "simulation.duration=1", "--set", "links.0.EI=1500").stdout)
    assert b["max_abs_tip_deflection_m"] < 0.7 * a["max_abs_tip_deflection_m"]


def test_table_profile_relative_to_scenario(tmp_path, seed_path):
    # a CSV that samples the sine profile reproduces the sine run (linear interpolation error)
    T, A = 1.0, 2 * np.pi * (4.015 * 3.657**3 / 3) * 2.0 / 1.0
    t = np.linspace(0, T, 2001)
    (tmp_path / "tau.csv").write_text("time,torque\n" + "\n".join(
        f"{a:.9f},{b:.12g}" for a, b in zip(t, A * np.sin(2 * np.pi * t / T))))
    data = yaml.safe_load(Path(seed_path).read_text())
    data["input"] = {"profile": "table", "file": "tau.csv"}
    data["simulation"]["duration"] = 1.0
    p = tmp_path / "tab.yaml"
    p.write_text(yaml.safe_dump(data))
    r = json.loads(invoke("run", p, "--out", tmp_path / "t.h5", "--json", "--no-plots").stdout)
    s = json.loads(invoke("run", seed_path, "--out", tmp_path / "s.h5", "--json", "--no-plots",
                          "--set", "simulation.duration=1").stdout)
    assert r["theta_end_rad"] == pytest.approx(s["theta_at_T_rad"], abs=2e-5)
    # a malformed table names the file
    (tmp_path / "tau.csv").write_text("time,torque\n0,1\n0.5,x\n")
    r2 = invoke("run", p, "--out", tmp_path / "t2.h5")
    assert r2.exit_code == 2 and "input.file" in r2.stderr and "line 3" in r2.stderr


def test_unwritable_output(tmp_path, seed_path):
    (tmp_path / "afile").write_text("x")
    r = invoke("run", seed_path, "--out", tmp_path / "afile" / "x.h5")
    assert r.exit_code == 2 and r.stderr.startswith("error: --out:")


def test_shipped_scenarios_validate():
    from flexsim.build import build
    from flexsim.scenario import load_scenario
    root = Path(__file__).resolve().parents[1] / "scenarios"
    files = sorted(root.glob("*.yaml"))
    assert len(files) >= 4
    for f in files:
        build(load_scenario(f))
