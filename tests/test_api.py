"""The Python API: ``simulate(load_scenario(...))`` is what ``flexsim run`` writes, to the bit."""

import types
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

import flexsim
from flexsim.cli import app
from flexsim.drivers.trajectory import DivergenceError
from flexsim.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "single": (ROOT / "scenarios" / "seed_open_loop.yaml", ["simulation.duration=0.3"]),
    "chain": (ROOT / "scenarios" / "planar_two_link.yaml", ["simulation.duration=0.02"]),
}


def _cli_log(path: Path, sets: list[str], out: Path) -> dict[str, np.ndarray]:
    args = ["run", str(path), "--out", str(out), "--no-plots", "--json"]
    for s in sets:
        args += ["--set", s]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    data: dict[str, np.ndarray] = {}
    with h5py.File(out) as fh:
        fh.visititems(lambda k, o: data.__setitem__(k, o[()]) if isinstance(o, h5py.Dataset)
                      else None)
        attrs = dict(fh.attrs)
    return data, attrs


@pytest.mark.parametrize("case", sorted(CASES))
def test_simulate_equals_cli_run_to_the_bit(case, tmp_path):
    path, sets = CASES[case]
    ref, ref_attrs = _cli_log(path, sets, tmp_path / "cli.h5")
    log = flexsim.simulate(flexsim.load_scenario(path, sets))
    assert set(log.data) == set(ref)
    for k, v in ref.items():
        got = np.asarray(log.data[k], dtype=np.float64)
        assert got.shape == v.shape, k
        assert got.tobytes() == v.tobytes(), f"dataset {k} differs"
    for k, v in log.attrs.items():
        assert k in ref_attrs, k
        if isinstance(v, float) and v != v:
            assert ref_attrs[k] != ref_attrs[k]
        else:
            assert ref_attrs[k] == v, k
    if case == "chain":
        assert log.attrs["n_links"] == 2
    else:
        assert log["time"][-1] == pytest.approx(0.3)
    # a path works as well as a Scenario, and read_log reads back the CLI's file
    again = flexsim.simulate(path, sets)
    assert again["theta"].tobytes() == log["theta"].tobytes()
    back = flexsim.read_log(tmp_path / "cli.h5")
    assert back["modal"].tobytes() == ref["modal"].tobytes()


def test_build_model_kinds():
    from flexsim.build import System
    from flexsim.build_chain import ChainSystem

    single = flexsim.build_model(*CASES["single"])
    chain = flexsim.build_model(*CASES["chain"])
    assert isinstance(single, System) and not isinstance(single, ChainSystem)
    assert isinstance(chain, ChainSystem)
    # pinned-free ω_1 = λ_1² sqrt(EI/(m L⁴)) with λ_1 = 3.9266 (Blevins)
    w1 = 3.92660231**2 * np.sqrt(756.65 / (4.015 * 3.657**4))
    assert single.modes.omega[0] == pytest.approx(w1, rel=1e-7)


def test_names_are_the_functions_after_submodule_import():
    import flexsim.drivers.simulate  # noqa: F401  (the submodule must not shadow the API function)
    import flexsim.sweep  # noqa: F401

    assert flexsim.simulate is flexsim.api.simulate
    assert flexsim.run_sweep is flexsim.api.run_sweep
    assert isinstance(flexsim.sweep, types.ModuleType)  # the package (the API: run_sweep)


def test_errors(tmp_path):
    with pytest.raises(ScenarioError) as e:
        flexsim.load_scenario(CASES["single"][0], ["links.0.EI=-3"])
    assert e.value.key == "links[0].EI"
    with pytest.raises(ScenarioError) as e:
        flexsim.read_log(tmp_path / "missing.h5")
    assert e.value.key == "LOG"
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5")
    with pytest.raises(ScenarioError, match="HDF5"):
        flexsim.read_log(junk)


def test_divergence_raises_with_partial_log():
    # dt far beyond the stability limit is refused; a runaway needs a huge torque instead
    sets = ["simulation.duration=0.5", "input.theta_final=null", "input.amplitude=1.0e+7"]
    with pytest.raises(DivergenceError) as e:
        flexsim.simulate(CASES["single"][0], sets)
    assert e.value.log.attrs["complete"] is False or not e.value.log.attrs["complete"]
    log = flexsim.simulate(CASES["single"][0], sets, raise_on_divergence=False)
    assert not log.attrs["complete"]
    assert log["time"][-1] < 0.5


@pytest.mark.parametrize("case", sorted(CASES))
def test_write_run_writes_what_flexsim_run_writes(case, tmp_path):
    """``flexsim.run`` + ``flexsim.write_run``: the same file contents as ``flexsim run``
    (datasets to the bit, attributes but the creation stamp), and the plots beside it."""
    path, sets = CASES[case]
    ref, ref_attrs = _cli_log(path, sets, tmp_path / "cli.h5")
    res = flexsim.run(path, sets)
    plots = flexsim.write_run(res, tmp_path / "api.h5", plots=True)
    assert plots and all(p.is_file() and p.name.startswith("api_") for p in plots)
    got: dict[str, np.ndarray] = {}
    with h5py.File(tmp_path / "api.h5") as fh:
        fh.visititems(lambda k, o: got.__setitem__(k, o[()]) if isinstance(o, h5py.Dataset)
                      else None)
        attrs = dict(fh.attrs)
    assert sorted(got) == sorted(ref)
    for k in ref:
        assert got[k].tobytes() == ref[k].tobytes(), k
    skip = {"created"}
    assert {k: str(v) for k, v in attrs.items() if k not in skip} == {
        k: str(v) for k, v in ref_attrs.items() if k not in skip}
