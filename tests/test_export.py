"""flexsim.results.export.export_csv: one CSV per group of a run log, units in the headers, time
first,
values that read back exactly, atomic writes, and the log left untouched."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

import flexsim
from flexsim.errors import ScenarioError
from flexsim.results.export import export_csv, read_csv
from flexsim.results.log import write_log

SCEN = Path(__file__).resolve().parents[1] / "scenarios"


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _round_trip(log_path: Path, out: Path) -> dict[str, tuple[list[str], np.ndarray]]:
    before = _digest(log_path)
    paths = export_csv(log_path, out)
    assert _digest(log_path) == before                       # the log is only read
    assert all(p.parent == out and p.suffix == ".csv" for p in paths)
    # no temporary left; the one hidden file is the export's manifest
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == [
        f".flexsim-export-{log_path.stem}.json"]
    return {p.name: read_csv(p) for p in paths}


def test_single_link_round_trip(tmp_path):
    log = flexsim.simulate(SCEN / "seed_open_loop.yaml", ["simulation.duration=0.05"])
    h5 = write_log(log, tmp_path / "seed.h5")
    files = _round_trip(h5, tmp_path / "csv")
    assert set(files) == {"seed.csv", "seed_energy.csv", "seed_rigid.csv"}
    head, vals = files["seed.csv"]
    assert head[0] == "time [s]" and vals.shape[0] == log["time"].size
    for col in ("theta_1 [rad]", "theta_dot_1 [rad/s]", "torque_1 [N m]",
                "modal_1_in_3 [sqrt(kg) m]", "tip_position_x [m]", "tip_position_z [m]",
                "tip_deflection_link1 [m]"):
        assert col in head, head
    np.testing.assert_array_equal(vals[:, 0], log["time"])          # exact, not rounded
    np.testing.assert_array_equal(vals[:, head.index("theta_1 [rad]")], log["theta"][:, 0])
    np.testing.assert_array_equal(vals[:, head.index("modal_1_in_3 [sqrt(kg) m]")],
                                  log["modal"][:, 2])
    np.testing.assert_array_equal(vals[:, head.index("tip_position_y [m]")],
                                  log["tip_position"][:, 1])
    head, vals = files["seed_energy.csv"]
    assert head[0] == "time [s]" and "work [J]" in head and "vibration [J]" in head
    np.testing.assert_array_equal(vals[:, head.index("work [J]")], log["energy/work"])
    head, vals = files["seed_rigid.csv"]
    assert head == ["time [s]", "theta_1 [rad]", "theta_dot_1 [rad/s]"]
    # every dataset of the log is in exactly one file
    n_cols = sum(len(h) - 1 for h, _ in files.values())
    assert n_cols == sum(int(np.prod(a.shape[1:])) for k, a in log.data.items() if k != "time")


def test_chain_columns_named_by_coordinate_link_and_mode(tmp_path):
    """Fig. 2 arm (ψ, θ1, θ2; 3 in-plane and 3 out-of-plane modes per link): the columns say
    which coordinate, link and mode direction each is (issue 24)."""
    log = flexsim.simulate(SCEN / "fig2_arm.yaml", ["simulation.duration=0.002",
                                                    "links.1.modes_out=2"])
    assert log.attrs["coordinates"] == "psi,theta1,theta2"
    assert log.attrs["tip_deflection_frame"] == "mean-axis"      # pinned-free, free-free
    files = _round_trip(write_log(log, tmp_path / "arm.h5"), tmp_path / "csv")
    head, vals = files["arm.csv"]
    for col in ("theta_psi [rad]", "theta_theta1 [rad]", "theta_dot_theta2 [rad/s]",
                "torque_psi [N m]", "q_theta2 [rad]", "tip_deflection_link2 [m]",
                "tip_deflection_out_link1 [m]"):
        assert col in head, head
    modal = [h.split(" [")[0] for h in head if h.startswith("modal_") and "dot" not in h]
    assert modal == ["modal_1_in_1", "modal_1_in_2", "modal_1_in_3", "modal_1_out_1",
                     "modal_1_out_2", "modal_1_out_3", "modal_2_in_1", "modal_2_in_2",
                     "modal_2_in_3", "modal_2_out_1", "modal_2_out_2"]
    # the names are the log's columns: link 2's first out-of-plane mode is modal column 9
    np.testing.assert_array_equal(vals[:, head.index("modal_2_out_1 [sqrt(kg) m]")],
                                  log["modal"][:, 9])
    np.testing.assert_array_equal(vals[:, head.index("theta_theta1 [rad]")], log["theta"][:, 1])
    assert files["arm_rigid.csv"][0][1] == "theta_psi [rad]"


def test_closed_loop_groups_and_default_folder(tmp_path):
    log = flexsim.simulate(SCEN / "closed_loop_fig11_modal3.yaml", ["simulation.duration=0.02"])
    h5 = write_log(log, tmp_path / "cl.h5")
    paths = export_csv(h5)                                   # beside the log
    names = {p.name for p in paths}
    assert {"cl.csv", "cl_energy.csv", "cl_reference.csv", "cl_estimate.csv",
            "cl_measurement.csv", "cl_control.csv"} <= names
    assert paths[0].name == "cl.csv" and h5.exists()
    head, vals = read_csv(tmp_path / "cl_reference.csv")
    assert head[:2] == ["time [s]", "theta_1 [rad]"] and "theta_ddot_1 [rad/s^2]" in head
    np.testing.assert_array_equal(vals[:, head.index("theta_ddot_1 [rad/s^2]")],
                                  log["reference/theta_ddot"][:, 0])
    export_csv(h5)                                           # a second export replaces the CSVs
    assert {p.name for p in tmp_path.iterdir()} == names | {"cl.h5", ".flexsim-export-cl.json"}


def test_bad_logs(tmp_path):
    with pytest.raises(ScenarioError) as e:
        export_csv(tmp_path / "missing.h5", tmp_path)
    assert e.value.key == "LOG"
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x89HDF\r\n not really")
    with pytest.raises(ScenarioError) as e:
        export_csv(junk, tmp_path)
    assert e.value.key == "LOG"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.h5"]
