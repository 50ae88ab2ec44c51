"""flexsim animate / flexsim plot: valid GIFs with the frames asked for, the arm drawn where the
log says it is, and one-line errors (exit 2) for bad log files."""

import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

import flexsim
from flexsim.cli import app
from flexsim.plots.animate import arm_shapes, frame_times
from flexsim.results.log import write_log

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def single_log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("anim") / "seed.h5"
    r = invoke("run", ROOT / "scenarios" / "seed_open_loop.yaml", "--out", path, "--no-plots",
               "--set", "simulation.duration=0.6", "--set", "simulation.log_every=30")
    assert r.exit_code == 0, r.output
    return path


@pytest.fixture(scope="module")
def chain_log(tmp_path_factory) -> Path:
    from flexsim.build import build
    from flexsim.drivers.simulate_chain import simulate_chain

    sc = flexsim.load_scenario(ROOT / "scenarios" / "planar_two_link.yaml",
                               ["simulation.duration=0.1", "simulation.log_every=10"])
    return write_log(simulate_chain(build(sc)), tmp_path_factory.mktemp("anim") / "chain.h5")


def _frames(path: Path) -> int:
    with Image.open(path) as im:
        assert im.format == "GIF"
        return im.n_frames


def test_animate_single_link_gif(single_log, tmp_path):
    out = tmp_path / "a.gif"
    r = invoke("animate", single_log, "--out", out, "--frames", 5, "--fps", 10)
    assert r.exit_code == 0, r.output
    assert _frames(out) == 5
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]  # no temporary left


def test_single_link_shape_matches_the_logged_tip(single_log):
    log = flexsim.read_log(single_log)
    times = frame_times(log, 4)
    shapes = arm_shapes(log, times)
    L = 3.657
    for tk, sh in zip(times, shapes):
        i = int(np.argmin(np.abs(log["time"] - tk)))
        th = log["theta"][i, 0]
        R = np.array([[np.cos(th), np.sin(th)], [-np.sin(th), np.cos(th)]])  # inertial -> link
        tip = R @ sh[-1, :2]
        assert np.allclose(sh[0], 0.0)  # pinned at the origin
        assert tip[0] == pytest.approx(L, abs=1e-12)
        assert tip[1] == pytest.approx(log["tip_deflection"][i, 0], abs=1e-10)
    assert abs(log["tip_deflection"][-1, 0]) > 1e-3  # the arm does bend in this run


def test_animate_chain_gif(chain_log, tmp_path):
    out = tmp_path / "c.gif"
    r = invoke("animate", chain_log, "--out", out, "--frames", 3)
    assert r.exit_code == 0, r.output
    assert _frames(out) == 3
    log = flexsim.read_log(chain_log)
    first = arm_shapes(log, log["time"][:1])[0]
    assert first[-1, 0] == pytest.approx(3.6, abs=1e-9)  # straight at rest: L1 + L2 along x
    assert np.abs(first[:, 1]).max() < 1e-12


def test_default_out_and_frames(single_log):
    r = invoke("animate", single_log)
    assert r.exit_code == 0, r.output
    gif = single_log.with_suffix(".gif")
    n_records = flexsim.read_log(single_log)["time"].size  # 21 records < 100
    assert _frames(gif) == n_records


def test_plot_redraws_the_run_figures(single_log, tmp_path):
    ref = tmp_path / "ref" / "seed.h5"
    r = invoke("run", ROOT / "scenarios" / "seed_open_loop.yaml", "--out", ref,
               "--set", "simulation.duration=0.6", "--set", "simulation.log_every=10")
    assert r.exit_code == 0, r.output
    expected = sorted(p.name for p in ref.parent.glob("*.png"))
    assert len(expected) == 5
    r = invoke("plot", single_log, "--out", tmp_path / "new" / "seed")
    assert r.exit_code == 0, r.output
    got = sorted(p.name for p in (tmp_path / "new").glob("*.png"))
    assert got == expected
    for p in (tmp_path / "new").glob("*.png"):
        with Image.open(p) as im:
            assert im.format == "PNG"


@pytest.mark.parametrize("cmd", ["animate", "plot"])
def test_bad_log_files(cmd, tmp_path):
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x89HDF\r\n not really")
    for target in (tmp_path / "missing.h5", junk, tmp_path):
        r = invoke(cmd, target)
        assert r.exit_code == 2, r.output
        assert r.stderr.startswith("error: LOG: ") and r.stderr.count("\n") == 1
        assert "Traceback" not in r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.h5"]


def test_bad_options(single_log, tmp_path):
    for args, key in ((("--fps", 0), "--fps"), (("--frames", 0), "--frames"),
                      (("--out", tmp_path / "a.avi"), "--out")):
        r = invoke("animate", single_log, *args)
        assert r.exit_code == 2 and f"error: {key}:" in r.stderr, r.output
    if shutil.which("ffmpeg") is None:
        r = invoke("animate", single_log, "--out", tmp_path / "a.mp4")
        assert r.exit_code == 2 and "ffmpeg" in r.stderr
        assert not list(tmp_path.iterdir())
