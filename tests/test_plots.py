"""Every figure that flexsim draws, rendered from short runs: labelled axes, the paper cited only
for the paper's scenarios, and what each plot must show (issue 14, "Plots"); the chain energy
split behind the elastic-energy curves (never negative, parts summing to the total)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

import flexsim
from flexsim.plots.base import key_unit, plt, save_figures
from flexsim.plots.campbell import campbell_figures
from flexsim.plots.chain import _arm_shapes, chain_figures, exaggeration, nice_factor
from flexsim.plots.closed_loop import closed_loop_figures, error_limits
from flexsim.plots.single_link import log_figures
from flexsim.plots.sweep import cell_edges, sweep_figures

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
SHORT = ["simulation.duration=0.2"]


# --- helpers --------------------------------------------------------------------------------

def _is_colorbar(ax) -> bool:
    return ax.get_label() == "<colorbar>"


def assert_labelled(fig) -> None:
    """Every visible axes has an x and a y label (a shared x axis: on one of its siblings), a
    3-D one a z label too, and the figure a title."""
    axes = [ax for ax in fig.axes if ax.get_visible() and not _is_colorbar(ax)]
    assert axes
    for ax in axes:
        assert ax.get_ylabel().strip(), ax
        sib = ax.get_shared_x_axes().get_siblings(ax)
        assert any(a.get_xlabel().strip() for a in sib), ax
        if hasattr(ax, "get_zlabel"):
            assert ax.get_zlabel().strip()
    titles = [ax.get_title() for ax in axes] + [fig._suptitle.get_text() if fig._suptitle
                                                else ""]
    assert any(t.strip() for t in titles)


def titles(fig) -> str:
    return " ".join([ax.get_title() for ax in fig.axes]
                    + [fig._suptitle.get_text() if fig._suptitle else ""])


def legend_texts(ax) -> list[str]:
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg else []


def assert_pngs(paths, n) -> None:
    assert len(paths) == n
    for p in paths:
        assert p.stat().st_size > 0
        with Image.open(p) as im:
            assert im.format == "PNG" and min(im.size) >= 300
    assert not [q for q in paths[0].parent.iterdir() if q.name.startswith(".")]


def _line(ax, label_part: str):
    hits = [ln for ln in ax.get_lines() if label_part in str(ln.get_label())]
    assert hits, [ln.get_label() for ln in ax.get_lines()]
    return hits[0]


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def seed_log():
    return flexsim.simulate(SCEN / "seed_open_loop.yaml", SHORT)


@pytest.fixture(scope="module")
def fig2_log():
    return flexsim.simulate(SCEN / "fig2_arm.yaml", SHORT)


# --- single link ----------------------------------------------------------------------------

def test_seed_figures(seed_log, tmp_path):
    figs = log_figures(seed_log)
    assert set(figs) == {"theta", "theta_dot", "torque", "energy", "tip"}
    for fig in figs.values():
        assert_labelled(fig)
    assert "(cf. Fig. 6)" in titles(figs["theta"]) and "(cf. Fig. 5)" in titles(figs["torque"])
    ax = figs["theta"].axes[0]
    labels = legend_texts(ax)
    assert any("θ_f = 2 rad" in s for s in labels)          # the target line, labelled
    assert any("T = 1 s" in s for s in labels)              # the maneuver time, labelled
    assert any(s.startswith("encoder q") for s in labels)   # the encoder angle
    enc = _line(ax, "encoder")
    np.testing.assert_allclose(enc.get_ydata(), seed_log["q"][:, 0])
    # the work is drawn dashed on top of the total energy
    top = figs["energy"].axes[0]
    work, total = _line(top, "work"), _line(top, "total energy")
    assert work.get_linestyle() == "--" and work.get_zorder() > total.get_zorder()
    assert len(figs["energy"].axes) == 2                    # the elastic energy: own panel
    # the inertial tip path
    path_ax = figs["tip"].axes[1]
    assert "x [m]" in path_ax.get_xlabel() and "y [m]" in path_ax.get_ylabel()
    np.testing.assert_allclose(_line(path_ax, "tip path").get_xdata(),
                               seed_log["tip_position"][:, 0])
    assert_pngs(save_figures(figs, tmp_path / "seed"), 5)


def test_user_scenario_is_not_cited(seed_log):
    data = yaml.safe_load(seed_log.attrs["scenario"])
    data["source"] = "my own arm"
    log = dataclasses.replace(seed_log, attrs={**seed_log.attrs,
                                               "scenario": yaml.safe_dump(data)})
    figs = log_figures(log)
    assert not any("cf." in titles(f) for f in figs.values())


def test_spinup_shows_speed_torque_and_tip():
    log = flexsim.simulate(SCEN / "spinup_6_stiffening.yaml", ["simulation.duration=8.0"])
    figs = log_figures(log)
    assert set(figs) == {"speed", "torque", "energy", "tip"}
    for fig in figs.values():
        assert_labelled(fig)
    assert "rad/s" in figs["speed"].axes[0].get_ylabel()
    assert "drive torque" in titles(figs["torque"])
    # the energy plot holds the elastic energy only, not the drive's rigid-body work
    e_ax = figs["energy"].axes[0]
    np.testing.assert_allclose(_line(e_ax, "strain").get_ydata(), log["energy/strain"])
    assert e_ax.get_ylim()[1] < 0.01 * log["energy/work"][-1]


# --- closed loop ----------------------------------------------------------------------------

def test_closed_loop_figures(tmp_path):
    log = flexsim.simulate(SCEN / "closed_loop_fig11_modal3.yaml", SHORT)
    figs = closed_loop_figures(log)
    assert set(figs) == {"theta", "theta_dot", "torque", "error", "tip", "energy", "modal"}
    for fig in figs.values():
        assert_labelled(fig)
    ax = figs["theta"].axes[0]
    curves = [ln for ln in ax.get_lines() if not str(ln.get_label()).startswith(("_", "end"))]
    assert len(curves) == 3 and len(legend_texts(ax)) >= 3
    styles = {(ln.get_color(), ln.get_linestyle(), ln.get_marker()) for ln in curves}
    assert len({s[0] for s in styles}) == 3 and len({s[1] for s in styles}) == 3
    # estimated against true modal coordinates: one panel per estimated mode
    modal = figs["modal"]
    assert len(modal.axes) == log["estimate/modal"].shape[1]
    np.testing.assert_allclose(_line(modal.axes[0], "estimated").get_ydata(),
                               log["estimate/modal"][:, 0])
    # the error axis is set by t > 2 samples, and says so
    err = figs["error"].axes[0]
    assert any("t > 2 samples" in t.get_text() for t in err.texts)
    t, e = log["time"], log["tracking_error"][:, 0]
    late = np.abs(e[t > 2 * log.attrs["sample_time"]]).max()
    assert err.get_ylim()[1] <= 1.2 * late
    assert_pngs(save_figures(figs, tmp_path / "cl"), 7)


def test_error_scale_ignores_the_start_up_spike():
    t = np.linspace(0.0, 1.0, 1001)
    e = 1e-6 * np.sin(20 * t)
    e[1:3] = 5e-3                      # the first hold's transient
    (lo, hi), clipped = error_limits(t, e, 0.002)
    assert hi < 2e-6 and lo > -2e-6 and clipped == pytest.approx(5e-3)
    (lo, hi), clipped = error_limits(t, 1e-6 * np.sin(20 * t), 0.002)
    assert clipped is None


# --- chains ---------------------------------------------------------------------------------

def test_chain_figures_damped(tmp_path):
    log = flexsim.simulate(SCEN / "planar_two_link.yaml",
                           ["simulation.duration=0.1", "links.1.damping=0.05"])
    figs = chain_figures(log)
    assert set(figs) == {"joints", "tip", "torque", "energy", "snapshots"}
    for fig in figs.values():
        assert_labelled(fig)
    joints = figs["joints"]
    assert len(joints.axes) == 2                 # absolute frame angles | relative encoders
    assert "frame" in joints.axes[0].get_ylabel() and "encoder" in joints.axes[1].get_ylabel()
    joints.canvas.draw()
    for ax in joints.axes:                       # legends outside the data
        assert ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1
    top = figs["energy"].axes[0]
    diss = _line(top, "dissipated")
    W = log["energy/work"]
    E = log["energy/kinetic"] + log["energy/strain"] + log["energy/gravity"]
    np.testing.assert_allclose(diss.get_ydata(), W - (E - E[0]))
    assert diss.get_ydata()[-1] > 0              # damping takes energy out
    # snapshots: six readable panels, the exaggeration stated and ~10 % of the arm length
    snap = figs["snapshots"]
    assert sum(ax.get_visible() for ax in snap.axes) == 6
    k = exaggeration(log, [2.0, 1.6])
    assert f"×{k:g}" in titles(snap)
    shown = k * np.abs(log["tip_deflection"]).max() / 3.6
    assert 0.04 <= shown <= 0.1 + 1e-12
    assert_pngs(save_figures(figs, tmp_path / "chain"), 5)


def test_exaggerated_shapes_scale_the_deflection_only(fig2_log):
    t = fig2_log["time"][-1:]
    s1, s5, s0 = (_arm_shapes(fig2_log, t, scale=k)[0] for k in (1.0, 5.0, 0.0))
    np.testing.assert_allclose(s5 - s0, 5.0 * (s1 - s0), atol=1e-12)
    assert np.abs(s1 - s0).max() > 0
    assert nice_factor(0.5) == 1.0 and nice_factor(73.0) == 50.0 and nice_factor(20.0) == 20.0
    # the inertial shape turns with ψ about the vertical and keeps the out-of-plane bending
    three = _arm_shapes(fig2_log, t, inertial=True)[0]
    psi = fig2_log["theta"][-1, 0]
    np.testing.assert_allclose(three[-1], fig2_log["tip_position"][-1], atol=2e-3)
    assert abs(psi) > 0


def test_base_rotation_gif_is_3d_and_large(fig2_log, tmp_path):
    from flexsim.plots.animate import animate, speed_text

    out = animate(fig2_log, tmp_path / "a.gif", fps=10, frames=2)
    with Image.open(out) as im:
        assert min(im.size) >= 640 and im.n_frames == 2
    assert speed_text(np.array([0.0, 0.1]), 20) == "2× real time"
    assert speed_text(np.array([0.0, 0.01]), 20).endswith("(slow motion)")


# --- the vibration energy behind the energy curves (flexsim.model.energy) -----------------

def test_fig2_vibration_energy_never_negative_and_drawn(fig2_log):
    log = fig2_log
    K, S, V = log["energy/kinetic"], log["energy/strain"], log["energy/vibration"]
    assert V.min() >= 0 and np.all(V >= S) and np.all(V <= K + S + 1e-12 * K.max())
    assert (V - S).max() > 0                        # the arm does vibrate
    figs = chain_figures(log)                       # base rotation, gravity, payload
    for fig in figs.values():
        assert_labelled(fig)
    ax = figs["energy"].axes[1]
    np.testing.assert_allclose(_line(ax, "vibration energy").get_ydata(), V)


# --- Campbell diagram -----------------------------------------------------------------------

def test_campbell_figures(tmp_path):
    from flexsim.analysis.modes import campbell, plot_campbell

    sc = flexsim.load_scenario(SCEN / "spinup_6_stiffening.yaml")
    c = campbell(sc, np.linspace(0.0, 8.0, 50))
    figs = campbell_figures(c)
    for fig in figs.values():
        assert_labelled(fig)
    ax = figs["campbell"].axes[0]
    notes = {t.get_text() for t in ax.texts}
    assert {"in 1", "in 2", "out 1"} <= notes              # modes numbered
    labels = legend_texts(ax)
    assert "ω = Ω" in labels and "ω = 2Ω" in labels
    hz = campbell_figures(c, hz=True)["campbell"].axes[0]
    assert "[Hz]" in hz.get_ylabel() and "Hz" in hz.get_xlabel()
    first = hz.get_lines()[0]
    np.testing.assert_allclose(first.get_ydata(), c.in_plane[:, 0] / (2 * np.pi))
    np.testing.assert_allclose(first.get_xdata(), c.speed / (2 * np.pi))
    paths = plot_campbell(c, tmp_path / "c", hz=True)
    assert [p.name for p in paths] == ["c_campbell.png", "c_campbell_nondim.png"]
    assert_pngs(paths, 2)


# --- sweeps ---------------------------------------------------------------------------------

def _store(vary, metrics=("max_abs_tip_deflection_m",)):
    from flexsim.sweep import SummaryStore, load_sweep

    sw = dataclasses.replace(load_sweep(SCEN / "seed_open_loop.yaml", vary), metrics=metrics)
    st = SummaryStore(sw, Path("."))
    n = len(sw.cases)
    st.done[:] = True
    rng = np.random.default_rng(1)
    for m in metrics:
        st.metrics[m] = rng.uniform(0.1, 1.0, n)
        st.metrics[m][1] = np.nan
    st.metrics["diverged"][1] = True
    st.metrics["small_motion_violated"][2] = True
    return sw, st


def test_key_units_and_cell_edges():
    assert key_unit("input.maneuver_time") == "s" and key_unit("input.theta_final") == "rad"
    assert key_unit("links.0.EI") == "N m²" and key_unit("links.1.length") == "m"
    assert key_unit("input.profile") is None
    np.testing.assert_allclose(cell_edges([0.2, 0.3, 0.5, 1.0]), [0.15, 0.25, 0.4, 0.75, 1.25])
    np.testing.assert_allclose(cell_edges([1.0, 10.0, 100.0], log=True),
                               [10**-0.5, 10**0.5, 10**1.5, 10**2.5])


def test_sweep_heatmap_of_an_uneven_grid(tmp_path):
    from flexsim.sweep import plot_sweep

    sw, st = _store(["input.maneuver_time=0.2,0.3,0.5,1.0", "input.theta_final=1,2,4"])
    (name, fig), = sweep_figures(sw, st, T1=0.397)
    assert name == "heatmap_max_abs_tip_deflection_m.png"
    assert_labelled(fig)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "input.maneuver_time [s]"
    assert ax.get_ylabel() == "input.theta_final [rad]"
    mesh = ax.collections[0]
    corners = mesh.get_coordinates()                       # (rows+1, cols+1, 2) cell corners
    np.testing.assert_allclose(corners[0, :, 0], [0.15, 0.25, 0.4, 0.75, 1.25])
    np.testing.assert_allclose(corners[:, 0, 1], [0.5, 1.5, 3.0, 5.0])
    texts = legend_texts(ax)
    assert any("diverged" in s for s in texts) and any("small-motion" in s for s in texts)
    t1 = _line(ax, "T₁")                                   # maneuver time: T₁ drawn, not white
    assert t1.get_color() not in ("w", "white", "#ffffff")
    assert_pngs(plot_sweep(tmp_path, sw, st), 1)


def test_sweep_line_and_categorical_plots():
    sw, st = _store(["input.maneuver_time=0.2:1.0:5"])
    (_, fig), = sweep_figures(sw, st, T1=0.397)
    assert_labelled(fig)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "input.maneuver_time [s]"
    assert ax.get_ylabel() == "max_abs_tip_deflection_m [m]"
    assert _line(ax, "diverged").get_marker() == "X"
    assert _line(ax, "small-motion").get_marker() == "^"
    assert _line(ax, "T₁").get_color() != "w"
    sw, st = _store(["input.profile=sine,versine,bang-bang"])
    (_, fig), = sweep_figures(sw, st)
    assert_labelled(fig)
    ax = fig.axes[0]
    assert len(ax.patches) == 2                 # bars for the two cases with a value
    assert ax.get_ylim()[0] == 0.0
    assert [t.get_text() for t in ax.get_xticklabels()] == ["sine", "versine", "bang-bang"]
