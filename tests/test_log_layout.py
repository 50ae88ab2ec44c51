"""Every run log names its coordinates and its layout (issue 22): ``coordinates`` and
``layout`` (``flexsim.model.plant.LAYOUTS``) from every plant's ``log_attrs``, read by one
function (``flexsim.results.logcheck.log_layout``) in the summary, the export, the plots and
the animation.

References: the plants' own coordinates (``coordinate_names``: the chains' ``theta1`` ...;
the single link's ``theta``), the summary functions of each layout called directly
(``single_link_summary``, ``chain_summary``), and the same log without the two attributes
(a file written before them): the readers must give it the same summary keys and values and
the same CSV columns.
"""

from __future__ import annotations

import numpy as np
import pytest

import flexsim
from flexsim.errors import ScenarioError
from flexsim.model.plant import LAYOUTS
from flexsim.results.export import export_csv, read_csv
from flexsim.results.log import Log, write_log
from flexsim.results.logcheck import check_drawable, log_layout
from flexsim.results.summary import chain_summary, single_link_summary, summary
from tests.conftest import ROOT

SCEN = ROOT / "scenarios"
SHORT = ["simulation.duration=0.05", "simulation.estimates=false"]


def _legacy(log: Log) -> Log:
    """The log as a file written before ``layout`` (and the single link's ``coordinates``)."""
    attrs = {k: v for k, v in log.attrs.items() if k != "layout"}
    if attrs.get("coordinates") == "theta":
        del attrs["coordinates"]
    return Log(log.data, log.units, attrs)


@pytest.mark.parametrize("name, sets, layout, coords", [
    ("seed_open_loop", [], "single-link", "theta"),
    ("spinup_4_stiffening", [], "single-link", "theta"),                    # prescribed
    ("closed_loop_fig11_modal3", [], "single-link", "theta"),               # closed loop
    ("planar_two_link", [], "chain", "theta1,theta2"),
    ("seed_open_loop", ["links.0.damping=0.01"], "chain", "theta1"),
    ("seed_open_loop", ["model.kinematics=exact", "model.kinetic_energy=full"], "chain",
     "theta1"),
    ("closed_loop_two_link", [], "chain", "theta1,theta2"),
])
def test_every_log_names_its_coordinates_and_layout(name, sets, layout, coords):
    log = flexsim.simulate(SCEN / f"{name}.yaml", SHORT + sets)
    assert log.attrs["layout"] == layout and log.attrs["coordinates"] == coords
    assert log_layout(log.attrs) == layout
    assert log["theta"].shape[1] == len(coords.split(","))
    # the readers give the file written before the attributes the same summary
    old = _legacy(log)
    assert log_layout(old.attrs) == layout
    assert summary(log) == summary(old)
    if "prescribed" not in log.attrs and not log.attrs.get("closed_loop"):
        own = single_link_summary if layout == "single-link" else chain_summary
        assert summary(log) == own(log)


def test_the_exact_engine_logs_the_chain_layout():
    log = flexsim.simulate(SCEN / "seed_open_loop.yaml",
                           SHORT + ["model.engine=exact", "model.segments=4",
                                    "simulation.duration=0.01"])
    assert (log.attrs["layout"], log.attrs["coordinates"]) == ("chain", "theta1")


def test_the_single_link_csv_columns_stay_as_they_were(tmp_path):
    log = flexsim.simulate(SCEN / "seed_open_loop.yaml", SHORT)
    heads = []
    for tag, lg in (("new", log), ("old", _legacy(log))):
        h5 = write_log(lg, tmp_path / f"{tag}.h5")
        paths = export_csv(h5, tmp_path / tag)
        heads.append([(p.name.removeprefix(tag), read_csv(p)[0]) for p in paths])
    assert heads[0] == heads[1]
    main = dict(heads[0])[".csv"]
    assert "theta_1 [rad]" in main and "torque_1 [N m]" in main
    assert not any("theta_theta" in c for c in main)


def test_a_log_with_a_bad_layout_is_refused_naming_the_log(tmp_path):
    log = flexsim.simulate(SCEN / "seed_open_loop.yaml", SHORT)
    data = {k: np.asarray(v) for k, v in log.data.items()}
    check_drawable(data, dict(log.attrs), tmp_path / "x.h5")          # as written: fine
    with pytest.raises(ScenarioError, match="layout must be one of single-link, chain"):
        check_drawable(data, {**log.attrs, "layout": "ring"}, tmp_path / "x.h5")
    with pytest.raises(ScenarioError, match="needs the attribute n_links"):
        check_drawable(data, {**log.attrs, "layout": "chain"}, tmp_path / "x.h5")
    assert LAYOUTS == ("single-link", "chain")
