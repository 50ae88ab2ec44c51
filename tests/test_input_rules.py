"""Input rules of the loader (issues 13 and 14): YAML 1.2 scalars, unknown keys with a suggestion,
what a table file may be and where it may lie, and extreme values and limits refused naming the
key (exit 2, one line) instead of internal errors.
"""

from __future__ import annotations

import copy
import json
import math
import os
import stat
import threading
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from flexsim.cli import app
from flexsim.controllers.profiles import TableProfile, read_torque_table, torque_table_warning
from flexsim.errors import ScenarioError
from flexsim.scenario import Yaml12Loader, load_scenario, load_yaml_text, parse_scalar, validate
from flexsim.scenario import loader as scenario_mod
from flexsim.scenario import tables as tables_mod
from flexsim.scenario.tables import read_time_table

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
SEED_PATH = SCEN / "seed_open_loop.yaml"
SEED = yaml.safe_load(SEED_PATH.read_text())
runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def _write_scenario(folder: Path, data: dict, name: str = "s.yaml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def _one_error_line(r, key: str) -> str:
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output and "internal" not in r.stderr, r.output
    line = r.stderr.rstrip("\n")
    assert "\n" not in line and line.startswith(f"error: {key}"), line
    return line


# ---- 1. YAML 1.2 scalars -----------------------------------------------------------------------


@pytest.mark.parametrize("text, value", [
    ("1e-3", 1e-3), ("1E3", 1e3), ("-2.5e-4", -2.5e-4), (".5", 0.5), ("+.5", 0.5),
    ("5.", 5.0), ("1.0e+308", 1e308), ("1e308", 1e308), ("-1e-300", -1e-300),
    ("010", 10), ("0o10", 8), ("0x1F", 31), ("-7", -7), ("+3", 3), ("0", 0),
    ("true", True), ("True", True), ("FALSE", False),
    ("yes", "yes"), ("no", "no"), ("on", "on"), ("off", "off"), ("Y", "Y"),
    ("1:30", "1:30"), ("1_000", "1_000"), ("2020-01-02", "2020-01-02"), ("=", "="),
    ("0b101", "0b101"), ("~", None), ("null", None), ("", None), ("abc", "abc"),
])
def test_yaml12_scalars(text, value):
    got = parse_scalar(text)
    assert got == value and type(got) is type(value)


def test_yaml12_special_floats():
    assert parse_scalar(".inf") == math.inf and parse_scalar("-.Inf") == -math.inf
    assert math.isnan(parse_scalar(".nan"))


def test_yaml12_in_files_and_flow_values(tmp_path):
    text = SEED_PATH.read_text().replace("dt: 0.001", "dt: 1e-3").replace(
        "duration: 3.0", "duration: 1E0")
    sc = load_scenario(_write(tmp_path / "a.yaml", text))
    assert sc.spec.simulation.dt == 1e-3 and sc.spec.simulation.duration == 1.0
    assert load_yaml_text("a: [1e-3, .5, 010, 0o10, yes]\n") == {"a": [1e-3, 0.5, 10, 8, "yes"]}
    # yes/no/on/off are strings: a boolean key refuses them naming the key
    with pytest.raises(ScenarioError) as e:
        load_scenario(_write(tmp_path / "b.yaml", text.replace("stiffening: true",
                                                               "stiffening: yes")))
    assert e.value.key == "model.stiffening"


@pytest.mark.parametrize("item, check", [
    ("simulation.dt=1e-4", lambda s: s.simulation.dt == 1e-4),
    ("simulation.dt=1E-4", lambda s: s.simulation.dt == 1e-4),
    ("input.theta_final=.5", lambda s: s.input.theta_final == 0.5),
    ("links.0.modes=010", lambda s: s.links[0].modes == 10),
    ("links.0.modes=0o10", lambda s: s.links[0].modes == 8),
])
def test_yaml12_overrides(item, check):
    assert check(load_scenario(SEED_PATH, [item]).spec)


def test_sexagesimal_is_not_a_number():
    with pytest.raises(ScenarioError) as e:
        load_scenario(SEED_PATH, ["simulation.duration=1:30"])
    assert e.value.key == "simulation.duration"
    r = invoke("run", SEED_PATH, "--no-plots", "--out", "unused.h5",
               "--set", "simulation.duration=1:30")
    _one_error_line(r, "simulation.duration:")


def test_loader_refuses_tags_and_keeps_merge_keys():
    for text in ("a: !!python/object/apply:os.system ['echo pwned']\n",
                 "!!python/name:os.system\n", "a: !!binary AAAA\n", "a: !!timestamp 2001-01-01\n"):
        with pytest.raises(yaml.YAMLError):
            yaml.load(text, Loader=Yaml12Loader)  # noqa: S506 - the loader under test
    assert load_yaml_text("b: &b {x: 1}\nc: {<<: *b, y: 2}\n")["c"] == {"x": 1, "y": 2}


def test_alias_bomb_values_are_refused_cheaply():
    levels = ["&a0 [x, x, x, x, x, x, x, x, x]"]
    for k in range(1, 10):
        levels.append(f"&a{k} [" + ", ".join([f"*a{k - 1}"] * 9) + "]")
    bomb = "[" + ", ".join(levels) + "]"
    tracemalloc.start()
    try:
        with pytest.raises(ScenarioError):
            parse_scalar(bomb, key="input.maneuver_time")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50e6


def test_scenario_text_round_trips_strings_that_look_like_numbers(tmp_path):
    text = SEED_PATH.read_text().replace("name: seed-open-loop",
                                         "name: '0o10'\ndescription: '1e-3'")
    sc = load_scenario(_write(tmp_path / "s.yaml", text))
    assert sc.name == "0o10"
    again = load_yaml_text(sc.text)
    assert again["name"] == "0o10" and again["description"] == "1e-3"


# ---- 2. unknown keys: name them, suggest the closest valid one ---------------------------------


def test_typo_of_a_required_key_names_the_typo_and_suggests():
    data = copy.deepcopy(SEED)
    data["links"][0]["mass_per_lenght"] = data["links"][0].pop("mass_per_length")
    with pytest.raises(ScenarioError) as e:
        validate(data, SCEN, "x")
    assert str(e.value) == ("links[0].mass_per_lenght: unknown key; did you mean "
                            "mass_per_length?")


@pytest.mark.parametrize("where, typo, expected", [
    (("links", 0), "dampng", "links[0].dampng: unknown key; did you mean damping?"),
    ((), "simulaton", "simulaton: unknown key; did you mean simulation?"),
    (("input",), "maneuvre_time", "input.maneuvre_time: unknown key; did you mean "
                                  "maneuver_time?"),
    (("links", 0), "ei_out", "links[0].ei_out: unknown key; did you mean EI_out?"),
    (("links", 0), "stiffness", "links[0].stiffness: unknown key"),
])
def test_unknown_key_suggestions(where, typo, expected):
    data = copy.deepcopy(SEED)
    node = data
    for p in where:
        node = node[p]
    if typo == "simulaton":
        node[typo] = node.pop("simulation")
    elif typo == "maneuvre_time":
        node[typo] = node.pop("maneuver_time")
    else:
        node[typo] = 0.1
    with pytest.raises(ScenarioError) as e:
        validate(data, SCEN, "x")
    assert str(e.value) == expected


def test_unknown_key_in_a_list_of_inputs_suggests():
    data = yaml.safe_load((SCEN / "planar_two_link.yaml").read_text())
    data["input"][1]["amplitud"] = data["input"][1].pop("amplitude")
    with pytest.raises(ScenarioError) as e:
        validate(data, SCEN, "x")
    assert str(e.value) == "input[1].amplitud: unknown key; did you mean amplitude?"


def test_unknown_key_cli_one_line(tmp_path):
    data = copy.deepcopy(SEED)
    data["links"][0]["mass_per_lenght"] = data["links"][0].pop("mass_per_length")
    r = invoke("run", _write_scenario(tmp_path, data), "--no-plots", "--out", tmp_path / "o.h5")
    line = _one_error_line(r, "links[0].mass_per_lenght:")
    assert "did you mean mass_per_length?" in line


# ---- 3. tables: regular files, under the scenario's folder, no contents in errors -------------


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _table_scenario(folder: Path, file: str, name: str = "s.yaml") -> Path:
    data = copy.deepcopy(SEED)
    data["input"] = {"profile": "table", "file": file}
    data["simulation"]["duration"] = 0.05
    return _write_scenario(folder, data, name)


GOOD = "time,torque\n0,0\n0.5,1\n1,0\n"


def test_table_outside_the_scenario_folder_is_refused(tmp_path):
    _write(tmp_path / "tau.csv", GOOD)
    p = _table_scenario(tmp_path / "sub", "../tau.csv")
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    assert e.value.key == "input.file" and "--allow-outside" in e.value.message
    assert load_scenario(p, allow_outside=True).spec.input.file == "../tau.csv"
    # an absolute path outside, and a symbolic link inside that points outside
    p2 = _table_scenario(tmp_path / "sub", str(tmp_path / "tau.csv"), "abs.yaml")
    with pytest.raises(ScenarioError, match="--allow-outside"):
        load_scenario(p2)
    (tmp_path / "sub" / "link.csv").symlink_to(tmp_path / "tau.csv")
    with pytest.raises(ScenarioError, match="--allow-outside"):
        load_scenario(_table_scenario(tmp_path / "sub", "link.csv", "ln.yaml"))
    # inside: relative, absolute, or through a sub-folder and back
    _write(tmp_path / "sub" / "d" / "t.csv", GOOD)
    for f in ("d/t.csv", str(tmp_path / "sub" / "d" / "t.csv"), "d/../d/t.csv"):
        load_scenario(_table_scenario(tmp_path / "sub", f, "in.yaml"))


def test_outside_refused_for_reference_and_listed_inputs(tmp_path):
    data = yaml.safe_load((SCEN / "closed_loop_fig9_rigid_frame.yaml").read_text())
    data["reference"] = {"shape": "table", "file": "/etc/passwd"}
    with pytest.raises(ScenarioError) as e:
        validate(data, tmp_path, "x")
    assert e.value.key == "reference.file" and "--allow-outside" in e.value.message
    validate(data, tmp_path, "x", allow_outside=True)
    data = yaml.safe_load((SCEN / "planar_two_link.yaml").read_text())
    data["input"][1] = {"profile": "table", "file": "../t.csv"}
    with pytest.raises(ScenarioError) as e:
        validate(data, tmp_path, "x")
    assert e.value.key == "input[1].file"


def test_cli_outside_table_is_one_line(tmp_path):
    _write(tmp_path / "tau.csv", GOOD)
    r = invoke("run", _table_scenario(tmp_path / "sub", "../tau.csv"), "--no-plots",
               "--out", tmp_path / "o.h5")
    assert "--allow-outside" in _one_error_line(r, "input.file:")


@pytest.fixture
def fifo(tmp_path):
    path = tmp_path / "fifo.csv"
    os.mkfifo(path)
    stop = threading.Event()

    def writer():  # feeds a reader if one ever opens the FIFO (so no test can hang)
        while not stop.is_set():
            try:
                fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
            except OSError:
                stop.wait(0.01)
                continue
            try:
                os.write(fd, GOOD.encode())
            finally:
                os.close(fd)
    th = threading.Thread(target=writer, daemon=True)
    th.start()
    yield path
    stop.set()
    th.join()


def test_fifo_table_is_refused(fifo):
    with pytest.raises(ScenarioError) as e:
        read_time_table(fifo, "input.file", ("time", "torque"))
    assert e.value.key == "input.file" and "not a regular file" in e.value.message


def test_fifo_scenario_is_refused(tmp_path):
    path = tmp_path / "s.yaml"
    os.mkfifo(path)
    stop = threading.Event()

    def writer():
        while not stop.is_set():
            try:
                fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
            except OSError:
                stop.wait(0.01)
                continue
            try:
                os.write(fd, SEED_PATH.read_bytes())
            finally:
                os.close(fd)
    th = threading.Thread(target=writer, daemon=True)
    th.start()
    try:
        with pytest.raises(ScenarioError) as e:
            load_scenario(path)
    finally:
        stop.set()
        th.join()
    assert e.value.key == "scenario" and "not a regular file" in e.value.message


@pytest.mark.parametrize("dev", ["/dev/zero", "/dev/urandom", "/dev/null"])
def test_device_files_are_refused(dev):
    if not os.path.exists(dev):
        pytest.skip(f"no {dev}")
    with pytest.raises(ScenarioError) as e:
        read_time_table(Path(dev), "input.file", ("time", "torque"))
    assert "not a regular file" in e.value.message
    with pytest.raises(ScenarioError) as e:
        load_scenario(dev)
    assert e.value.key == "scenario" and "not a regular file" in e.value.message


def test_folder_and_socket_are_refused(tmp_path):
    with pytest.raises(ScenarioError) as e:
        read_time_table(tmp_path, "input.file", ("time", "torque"))
    assert "not a regular file" in e.value.message and "folder" in e.value.message
    import socket
    sock_path = tmp_path / "s.sock"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        s.bind(str(sock_path))
        assert stat.S_ISSOCK(os.stat(sock_path).st_mode)
        with pytest.raises(ScenarioError, match="not a regular file"):
            read_time_table(sock_path, "input.file", ("time", "torque"))
    finally:
        s.close()


def test_size_and_row_caps(tmp_path, monkeypatch):
    p = _write(tmp_path / "t.csv", "time,torque\n" + "".join(f"{i},1\n" for i in range(200)))
    monkeypatch.setattr(tables_mod, "MAX_TABLE_BYTES", 500)
    with pytest.raises(ScenarioError, match="larger than"):
        read_time_table(p, "input.file", ("time", "torque"))
    monkeypatch.setattr(tables_mod, "MAX_TABLE_BYTES", 64 << 20)
    monkeypatch.setattr(tables_mod, "MAX_TABLE_ROWS", 100)
    with pytest.raises(ScenarioError, match="more than 100 rows"):
        read_time_table(p, "input.file", ("time", "torque"))
    monkeypatch.setattr(scenario_mod, "MAX_SCENARIO_BYTES", 100)
    with pytest.raises(ScenarioError) as e:
        load_scenario(SEED_PATH)
    assert e.value.key == "scenario" and "larger than" in e.value.message


def test_errors_never_quote_the_file(tmp_path):
    p = _write(tmp_path / "t.csv", "time,torque\n0,1\nroot:$6$secret:19000::,2\n")
    with pytest.raises(ScenarioError) as e:
        read_time_table(p, "input.file", ("time", "torque"))
    msg = e.value.message
    assert "line 3: expected 2 numbers (time, torque)" in msg
    assert "secret" not in msg and "root" not in msg
    p = _write(tmp_path / "t2.csv", "0,1\n0.5,2,3\n")
    with pytest.raises(ScenarioError, match=r"line 2: expected 2 numbers \(time, torque\)"):
        read_time_table(p, "input.file", ("time", "torque"))


@pytest.mark.parametrize("text, line", [("0,abc\n0.5,1\n1,2\n", 1), ("abc,0\n0.5,1\n1,2\n", 1),
                                        ("time,1\n0,1\n1,2\n", 1)])
def test_a_bad_first_row_is_not_a_header(tmp_path, text, line):
    p = _write(tmp_path / "t.csv", text)
    with pytest.raises(ScenarioError, match=f"line {line}: expected 2 numbers"):
        read_time_table(p, "input.file", ("time", "torque"))


def test_headers_and_blank_lines_are_still_fine(tmp_path):
    for text in ("time,torque\n0,0\n1,2\n", "t [s], tau [N m]\n0,0\n\n1,2\n", "0,0\n1,2\n",
                 "\ufefftime,torque\n0,0\n1,2\n"):
        t, tau = read_time_table(_write(tmp_path / "t.csv", text), "input.file",
                                 ("time", "torque"))
        assert list(t) == [0.0, 1.0] and list(tau) == [0.0, 2.0]


def test_torque_table_ending_at_a_nonzero_torque(tmp_path):
    t, tau = read_torque_table(_write(tmp_path / "t.csv", "0,0\n0.5,5\n1,5\n"))
    w = torque_table_warning(t, tau, "input.file")
    assert w and w.startswith("input.file:") and "5" in w and "0" in w
    # the documented behaviour is kept: zero torque after the last row
    prof = TableProfile(t, tau)
    assert prof(0.75, 0.75)[0] == 5.0 and prof(1.5, 1.5)[0] == 0.0
    t, tau = read_torque_table(_write(tmp_path / "u.csv", "0,0\n0.5,5\n1,0\n"))
    assert torque_table_warning(t, tau, "input.file") is None


# ---- 4. extreme finite values and limits ------------------------------------------------------


LONG_NAME = "a" * 300


@pytest.mark.parametrize("scen, item, key", [
    ("seed_open_loop", "links.0.length=1.0e+308", "links[0].length"),
    ("seed_open_loop", "links.0.mass_per_length=1e-300", "links[0].mass_per_length"),
    ("seed_open_loop", "links.0.EI=1e300", "links[0].EI"),
    ("seed_open_loop", "initial.theta_dot=[1.0e+308]", "initial.theta_dot"),
    ("seed_open_loop", "initial.theta=[1.0e+308]", "initial.theta"),
    ("seed_open_loop", "input.theta_final=1e308", "input.theta_final"),
    ("seed_open_loop", "input.maneuver_time=1e-300", "input.maneuver_time"),
    ("closed_loop_fig9_rigid_frame", "controller.sample_time=1.0e+308",
     "controller.sample_time"),
    ("spinup_6_stiffening", "input.t_s=1.0e-300", "input.t_s"),
    ("spinup_6_stiffening", "input.omega_s=1e308", "input.omega_s"),
    ("seed_open_loop", "payload.inertia=1e308", "payload.inertia"),
    ("seed_open_loop", "payload.mass=1e308", "payload.mass"),
    ("seed_open_loop", "gravity=1e308", "gravity"),
    ("seed_open_loop", f"name={LONG_NAME}", "name"),
    ("seed_open_loop", "simulation.dt=1e-7", "simulation.duration"),
    ("seed_open_loop", "simulation.duration=1e308", "simulation.duration"),
    ("seed_open_loop", "simulation.dt=1e-300", "simulation.dt"),
])
def test_extreme_values_exit_2_naming_the_key(tmp_path, scen, item, key):
    r = invoke("run", SCEN / f"{scen}.yaml", "--no-plots", "--out", tmp_path / "o.h5",
               "--set", item)
    _one_error_line(r, key)
    assert not (tmp_path / "o.h5").exists()


def test_step_cap_from_memory(monkeypatch):
    sc = load_scenario(SEED_PATH)  # 3000 steps: fine
    monkeypatch.setattr(scenario_mod, "available_memory", lambda: 1 << 20)  # 1 MiB
    with pytest.raises(ScenarioError) as e:
        load_scenario(SEED_PATH)
    assert e.value.key == "simulation.duration" and "memory" in e.value.message
    # the log only keeps every n-th step: log_every brings it back under the cap
    load_scenario(SEED_PATH, ["simulation.log_every=100"])
    assert sc.spec.simulation.duration == 3.0


def test_one_element_lists_on_a_single_link():
    item = "input=[{profile: sine, theta_final: 2.0, maneuver_time: 1.0}]"
    sc = load_scenario(SEED_PATH, [item])
    assert len(sc.spec.input) == 1 and sc.spec.input[0].profile == "sine"  # validates
    assert load_scenario(SEED_PATH, ["input=[null]"]).spec.input == [None]
    with pytest.raises(ScenarioError) as e:
        load_scenario(SEED_PATH, ["input=[null, null]"])
    assert e.value.key == "input"
    # a reference list of one on a single link is that reference (the closed loop takes one)
    data = yaml.safe_load((SCEN / "closed_loop_fig9_rigid_frame.yaml").read_text())
    data["reference"] = [data["reference"]]
    assert validate(data, SCEN, "x").spec.reference.shape == "triangular-velocity"


def test_one_element_input_list_runs_like_the_mapping(tmp_path):
    item = "input=[{profile: sine, theta_final: 2.0, maneuver_time: 1.0}]"
    a = invoke("run", SEED_PATH, "--no-plots", "--json", "--out", tmp_path / "a.h5",
               "--set", "simulation.duration=0.3", "--set", item)
    assert a.exit_code == 0, a.output
    b = invoke("run", SEED_PATH, "--no-plots", "--json", "--out", tmp_path / "b.h5",
               "--set", "simulation.duration=0.3")
    assert json.loads(a.stdout)["theta_end_rad"] == json.loads(b.stdout)["theta_end_rad"]


def test_one_element_reference_list_runs(tmp_path):
    data = yaml.safe_load((SCEN / "closed_loop_fig9_rigid_frame.yaml").read_text())
    data["reference"] = [data["reference"]]
    data["simulation"]["duration"] = 0.05
    r = invoke("run", _write_scenario(tmp_path, data), "--no-plots", "--out", tmp_path / "o.h5")
    assert r.exit_code == 0, r.output


EXTREMES = ("1e308", "-1e308", "1e-300", "-1e-300")


def _numeric_keys(name: str) -> list[str]:
    data = yaml.safe_load((SCEN / f"{name}.yaml").read_text())
    out = []

    def walk(node, prefix):
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{prefix}.{k}" if prefix else k)
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, f"{prefix}.{i}")
        elif isinstance(node, float) and not prefix.startswith("simulation"):
            out.append(prefix)
    walk(data, "")
    return out


@pytest.mark.parametrize("scen", ["seed_open_loop", "closed_loop_fig9_rigid_frame",
                                  "spinup_6_stiffening", "planar_two_link"])
def test_extreme_values_never_give_internal_errors(tmp_path, scen):
    for key in _numeric_keys(scen):
        for v in EXTREMES:
            r = invoke("run", SCEN / f"{scen}.yaml", "--no-plots", "--out", tmp_path / "o.h5",
                       "--set", f"{key}={v}", "--set", "simulation.duration=0.004",
                       "--set", "simulation.dt=0.001")
            assert "Traceback" not in r.output and "internal" not in r.output, (key, v, r.output)
            assert r.exit_code in (0, 2, 3), (key, v, r.output)
            if r.exit_code == 2:
                assert r.stderr.count("\n") == 1, r.stderr
            (tmp_path / "o.h5").unlink(missing_ok=True)


def test_bounds_are_on_the_keys_page():
    page = (ROOT / "docs" / "scenario_keys.md").read_text(encoding="utf-8")
    row = next(ln for ln in page.splitlines() if ln.startswith("| `links[i].length`"))
    assert "≤ 10000" in row
    row = next(ln for ln in page.splitlines() if ln.startswith("| `initial.theta_dot`"))
    assert "each" in row and "10000" in row
    assert "YAML 1.2" in page and "--allow-outside" in page


# ---- 5. no markup, no emoji -------------------------------------------------------------------


def test_messages_keep_colons_verbatim(tmp_path):
    p = tmp_path / "run:x:1.yaml"
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    assert "run:x:1.yaml" in str(e.value)


def test_cli_does_not_turn_colons_into_emoji(tmp_path):
    r = invoke("run", tmp_path / "run:x:1.yaml", "--no-plots")
    assert r.exit_code == 2 and "run:x:1.yaml" in r.stderr, r.stderr


def test_numbers_are_read_by_the_table_reader_unchanged(tmp_path):
    t, tau = read_torque_table(_write(tmp_path / "t.csv", "0,1e-3\n1E0,-2.5e-4\n"))
    np.testing.assert_array_equal(tau, [1e-3, -2.5e-4])


def test_file_names_with_line_breaks_stay_on_one_line(tmp_path):
    data = copy.deepcopy(SEED)
    data["input"] = {"profile": "table", "file": "../a\nb.csv"}
    with pytest.raises(ScenarioError) as e:
        validate(data, tmp_path, "x")
    assert e.value.key == "input.file" and "\n" not in str(e.value)
    with pytest.raises(ScenarioError) as e:
        read_time_table(tmp_path / "x\ny.csv", "input.file", ("time", "torque"))
    assert "file not found" in e.value.message and "\n" not in str(e.value)
    data["input"]["file"] = "a\x00b.csv"
    with pytest.raises(ScenarioError) as e:
        validate(data, tmp_path, "x")
    assert e.value.key == "input.file"
