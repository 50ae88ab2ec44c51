"""Every entry point gives the same answer for the same scenario (issue 10).

Each shipped scenario (shortened to 0.2 s) runs through ``flexsim run --json``, the Python API
(``flexsim.run`` / ``flexsim.simulate``), ``flexsim converge`` at the scenario's own mode count
and a one-case ``flexsim sweep``.  The first three execute the same computation and must agree
to the bit; the sweep integrates single links and chains in its batched kernels (the same
equations, evaluated elementwise along the case axis), so it is held to 1e-9 relative there and
to the bit for the kinds it runs case by case.  Before the one dispatch of ``flexsim.system``
three shipped scenarios disagreed (closed_loop_full_actuation ignored ``model: full`` in the API,
closed_loop_two_link was refused by the API and crashed the sweep).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import flexsim
from flexsim.analysis.converge import convergence
from flexsim.cli import app
from flexsim.sweep import read_summary
from flexsim.system import kind_name
from tests.conftest import ROOT

SCENARIOS = sorted(p.stem for p in (ROOT / "scenarios").glob("*.yaml"))
#: the exact engine through the same entry points (open loop, prescribed, closed loop)
EXACT = ["seed_open_loop", "spinup_6_stiffening", "closed_loop_gentle_three_sensors",
         "planar_two_link"]
SHORT = "simulation.duration=0.1"


def _cli(path, tmp_path, short) -> tuple[int, dict]:
    res = CliRunner().invoke(app, ["run", str(path), *[a for s in short for a in ("--set", s)],
                                   "--out",
                                   str(tmp_path / "run.h5"), "--no-plots", "--json"])
    if res.exit_code != 0:
        return res.exit_code, {}
    return 0, json.loads(res.stdout.strip().splitlines()[-1])


@pytest.mark.slow
@pytest.mark.parametrize("name, engine", [(n, "modal") for n in SCENARIOS]
                         + [(n, "exact") for n in EXACT])
def test_every_entry_point_agrees(tmp_path, name, engine):
    path = ROOT / "scenarios" / f"{name}.yaml"
    short = [SHORT] + (["model.engine=exact"] if engine == "exact" else [])
    sc = flexsim.load_scenario(path, short)
    code, cli = _cli(path, tmp_path, short)
    res = flexsim.run(path, short)
    # CLI and API: the same run
    assert (code == 3) == (res.diverged is not None), (code, res.diverged)
    if res.diverged is None:
        assert code == 0
        api = {k: v for k, v in res.summary.items()}
        cli_nums = {k: v for k, v in cli.items()
                    if k not in ("log", "plots", "warnings", "tip_deflection_frame")}
        assert cli["tip_deflection_frame"] == res.log.attrs["tip_deflection_frame"]
        assert cli_nums.keys() == api.keys()
        for k, v in api.items():
            assert cli_nums[k] == v or (np.isnan(v) and np.isnan(cli_nums[k])), k
        log = flexsim.simulate(path, short)
        np.testing.assert_array_equal(log["theta"], res.log["theta"])
    # converge at the scenario's own mode count: the same run again
    own = sc.spec.links[0].modes
    same_counts = all(L.modes == own and L.modes_out in (0, own) for L in sc.spec.links)
    if same_counts:
        conv = convergence(path, [own], short)
        ref = res
        if conv.dt != sc.spec.simulation.dt:  # converge refines dt (its table says so)
            k = round(sc.spec.simulation.dt / conv.dt)
            ref = flexsim.run(path, [*short, f"simulation.dt={conv.dt!r}",
                                     f"simulation.log_every={k * sc.spec.simulation.log_every}"])
        assert (conv.diverged[0] is not None) == (ref.diverged is not None)
        if ref.diverged is None:
            for k, v in ref.summary.items():
                got = conv.metrics[k][0]
                assert got == v or (np.isnan(v) and np.isnan(got)), k
    # a one-case sweep
    rep = flexsim.run_sweep(path, tmp_path / "sweep", [SHORT], short[1:], workers=1)
    row = {k: v[0] for k, v in read_summary(rep.out_dir / "summary.h5").items()
           if np.ndim(v) == 1}
    assert bool(row["diverged"]) == (res.diverged is not None)
    if res.diverged is not None:
        return
    # the vibration energy (issue 24): 0 <= strain <= vibration <= K + strain on every shipped
    # scenario and engine, the summary's and the sweep's its last value
    K, S, V = (res.log[f"energy/{k}"] for k in ("kinetic", "strain", "vibration"))
    assert S.min() >= 0 and np.all(V >= S) and np.all(V <= K + S + 1e-12 * max(K.max(), 1.0))
    assert res.summary["residual_vibration_energy_J"] == V[-1]
    np.testing.assert_allclose(row["residual_vibration_energy_J"], V[-1], rtol=1e-9,
                               atol=1e-12)
    batched = kind_name(sc.spec) in ("single-link", "chain")
    s = res.summary
    pairs = [("max_abs_tip_deflection_m", "max_abs_tip_deflection_m"),
             ("max_abs_torque_Nm", "max_abs_torque_Nm"), ("work_end_J", "work_end_J")]
    if "max_abs_tracking_error_rad" in s:
        pairs.append(("max_abs_tracking_error_rad", "max_abs_tracking_error_rad"))
    if "theta_end_rad" in s:
        pairs.append(("theta_end_rad", "theta_end_rad"))
    for name_ in str(res.log.attrs.get("coordinates", "")).split(","):
        if name_ and f"{name_}_end_rad" in s:
            pairs.append((f"{name_}_end_rad", f"{name_}_end_rad"))
    pairs = [(c, k) for c, k in pairs if k in s and c in row]
    assert len(pairs) >= 2
    for col, key in pairs:
        if batched:
            np.testing.assert_allclose(row[col], s[key], rtol=1e-9, atol=1e-12, err_msg=col)
        else:
            assert row[col] == s[key], col
