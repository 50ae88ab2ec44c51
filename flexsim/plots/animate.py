"""Animation of a run log: the deformed arm over time, to GIF (Pillow) or MP4 (ffmpeg).

The centre line of each link is rebuilt on the animation frames from the log's modal
coordinates and the mode shapes: w(x, t) = φ_a(x) u_a(t) in the link frame, rotated by the
frame angle θ (single link: ``flexsim.model.beam.beam_modes`` with the link data of the log's
scenario text; chains: ``flexsim.plots.chain._arm_shapes``).  The axial foreshortening (second
order, Eq. 35) is not drawn.

The frames are 640 px square or more (8 in at the default 80 dpi).  Deflections are multiplied
by a factor (``exaggerate``; default the one of the chain snapshot strip,
``flexsim.plots.chain.exaggeration``: the largest tip deflection shows as ~10 % of the arm
length, 1 when it is already that large), stated in the title, as is the playback speed
(simulated seconds per second of animation, "× real time").  An arm with a base rotation ψ is
drawn in 3-D (inertial frame, y up, out-of-plane deflections included); other arms in their
plane.  Each frame shows the time and the joint angles.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import yaml

from flexsim.errors import ScenarioError
from flexsim.plots.base import plt
from flexsim.progress import report
from flexsim.results.log import Log
from flexsim.results.logcheck import log_layout
from flexsim.results.outputs import atomic_write

MAX_FRAMES = 2000


def frame_times(log: Log, frames: int | None) -> np.ndarray:
    """Record times of the frames: ``frames`` records spread evenly over the log (all records
    when fewer); default min(records, 100)."""
    t = np.asarray(log["time"])
    n = min(t.size, 100) if frames is None else min(frames, t.size)
    idx = np.unique(np.round(np.linspace(0, t.size - 1, n)).astype(int))
    return t[idx]


def _scenario(log: Log):
    from flexsim.scenario import load_yaml_text, validate

    text = log.attrs.get("scenario")
    if not isinstance(text, str):
        raise ScenarioError("LOG", "the log carries no scenario text (attribute 'scenario')")
    try:
        return validate(load_yaml_text(text), Path("."), str(log.attrs.get("name", "run")),
                        allow_outside=True)  # the run already read its tables
    except (yaml.YAMLError, ScenarioError, RecursionError, ValueError) as exc:
        raise ScenarioError("LOG", f"the log's scenario text does not load: {exc}") from None


def single_link_shapes(log: Log, times: np.ndarray, n_points: int = 41,
                       scale: float = 1.0) -> list[np.ndarray]:
    """Deformed centre lines (n_points, 3) of a single-link log at ``times`` (nearest record);
    ``scale`` multiplies the deflections."""
    from flexsim.model.beam import beam_modes

    link = _scenario(log).spec.links[0]
    modes = beam_modes(link.shape or "pinned-free", link.modes, link.length,
                       link.mass_per_length, link.EI)
    x = np.linspace(*modes.x_range, n_points)
    phi = modes.phi(x) if modes.n else np.zeros((0, n_points))
    t = np.asarray(log["time"])
    u_all = np.asarray(log["modal"])
    th_all = np.asarray(log["theta"])[:, 0]
    out = []
    for tk in times:
        i = int(np.argmin(np.abs(t - tk)))
        w = scale * (u_all[i, :modes.n] @ phi)
        c, s = np.cos(th_all[i]), np.sin(th_all[i])
        out.append(np.stack([x * c - w * s, x * s + w * c, np.zeros_like(x)], axis=-1))
    return out


def arm_shapes(log: Log, times: np.ndarray, scale: float = 1.0,
               inertial: bool = False) -> list[np.ndarray]:
    """Deformed arm at ``times``: chains through ``plots_chain._arm_shapes``, else one link.

    ``scale`` multiplies the deflections; ``inertial`` (chains): out-of-plane deflections and
    the base rotation ψ included."""
    for key in ("time", "theta", "modal"):
        if key not in log.data:
            raise ScenarioError("LOG", f"the log has no dataset {key!r}; not a flexsim run log")
    if log_layout(log.attrs) == "chain":
        from flexsim.plots.chain import _arm_shapes

        return _arm_shapes(log, times, scale=scale, inertial=inertial)
    return single_link_shapes(log, times, scale=scale)


def _labels(log: Log) -> list[str]:
    n = np.asarray(log["theta"]).shape[1]
    names = ([s for s in str(log.attrs.get("coordinates", "")).split(",") if s]
             if log_layout(log.attrs) == "chain" else [])     # (the single link: θ)
    return names if len(names) == n else (["θ"] if n == 1 else [f"θ{j + 1}" for j in range(n)])


def speed_text(times: np.ndarray, fps: int) -> str:
    """Playback speed of frames at ``times`` shown at ``fps``: "2.5× real time"."""
    if len(times) < 2:
        return "single frame"
    factor = float(np.median(np.diff(times))) * fps
    text = f"{factor:.3g}× real time"
    return text + (" (slow motion)" if factor < 0.995 else "")


def _has_base_rotation(log: Log) -> bool:
    n_l = log.attrs.get("n_links")
    return n_l is not None and np.asarray(log["theta"]).shape[1] > int(n_l)


def _exaggeration(log: Log, three_d: bool) -> float:
    from flexsim.plots.base import scenario_data
    from flexsim.plots.chain import exaggeration

    lengths = [float((L or {}).get("length") or 0.0)
               for L in scenario_data(log).get("links") or []]
    return exaggeration(log, lengths, out_of_plane=three_d)


def animate(log: Log, out: str | Path, fps: int = 20, frames: int | None = None,
            dpi: int = 80, exaggerate: float | None = None) -> Path:
    """Write the animation of ``log`` to ``out`` (``.gif``, or ``.mp4`` when ffmpeg is on PATH),
    atomically; returns the path.  ``exaggerate``: deflection factor (default: automatic, see
    the module doc; 1 draws them to scale)."""
    import matplotlib.animation as manim

    out = Path(out)
    suffix = _check_options(out, fps, frames, exaggerate)
    times = frame_times(log, frames)
    three_d = _has_base_rotation(log)
    k = float(exaggerate) if exaggerate is not None else _exaggeration(log, three_d)
    shapes = arm_shapes(log, times, scale=k, inertial=three_d)
    t = np.asarray(log["time"])
    theta = np.asarray(log["theta"])
    labels = _labels(log)
    name = log.attrs.get("name", "")
    defl = "deflections to scale" if k == 1.0 else f"deflections ×{k:g}"
    head = f"{name}: {speed_text(times, fps)}, {defl}"
    size = max(8.0, 640.0 / dpi)   # inches: ≥ 640 px
    fig = plt.figure(figsize=(size, size))
    ax, line, shadow, text, reach = (_axes_3d if three_d else _axes_2d)(fig, shapes)
    writer = (manim.PillowWriter(fps=fps) if suffix == ".gif"
              else manim.FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"]))

    def write(tmp: Path) -> None:
        with writer.saving(fig, str(tmp), dpi):
            for i_frame, (tk, sh) in enumerate(zip(times, shapes)):
                report(i_frame / max(len(times), 1))
                i = int(np.argmin(np.abs(t - tk)))
                if three_d:
                    line.set_data_3d(sh[:, 0], -sh[:, 2], sh[:, 1])
                    shadow.set_data_3d(sh[:, 0], -sh[:, 2], np.full(len(sh), -reach))
                else:
                    line.set_data(sh[:, 0], sh[:, 1])
                ax.set_title(f"{head}\nt = {t[i]:.3f} s", fontsize=10)
                angles = ("\n" if len(labels) > 2 else "  ").join(
                    f"{nm} = {theta[i, j]:+.4f} rad" for j, nm in enumerate(labels))
                text.set_text(angles)
                writer.grab_frame()

    try:
        atomic_write(out, write, suffix)
    finally:
        plt.close(fig)
    return out


def _check_options(out: Path, fps: int, frames: int | None, exaggerate: float | None) -> str:
    """``animate``'s options checked (``ScenarioError`` naming the option); the file suffix."""
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ScenarioError("--out", f"give a file ending in .gif or .mp4, got {out.name!r}")
    if not 1 <= fps <= 120:
        raise ScenarioError("--fps", f"must be between 1 and 120, got {fps}")
    if frames is not None and not 1 <= frames <= MAX_FRAMES:
        raise ScenarioError("--frames", f"must be between 1 and {MAX_FRAMES}, got {frames}")
    if exaggerate is not None and not (np.isfinite(exaggerate) and exaggerate > 0):
        raise ScenarioError("--exaggerate", f"must be a positive number, got {exaggerate}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ScenarioError("--out", "MP4 needs ffmpeg on PATH; write a .gif instead")
    return suffix


def _axes_3d(fig, shapes):
    """The 3-D axes of an arm with a base rotation: (axes, arm line, its shadow on the floor,
    the angle text, the half-width).  Plot axes (X, Y, Z up) = inertial (x, −z, y)."""
    ax = fig.add_subplot(projection="3d")
    pts = np.concatenate(shapes + [np.zeros((1, 3))])
    reach = float(np.abs(pts).max()) * 1.05 or 1.0
    # plot axes (X, Y, Z up) = inertial (x, −z, y): right-handed, vertical up
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_zlim(-reach, reach)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("−z [m]")
    ax.set_zlabel("y (up) [m]")
    ax.view_init(elev=22, azim=-55)
    ax.plot([0], [0], [0], "ko", ms=5)
    ax.plot([0, 0], [0, 0], [-reach, 0], color="0.6", lw=1.0)  # the vertical base axis
    line, = ax.plot([], [], [], "-", lw=2.5)
    shadow, = ax.plot([], [], [], "-", lw=1.0, color="0.75")
    text = ax.text2D(0.02, 0.95, "", transform=ax.transAxes, va="top",
                     family="monospace", fontsize=9)
    return ax, line, shadow, text, reach


def _axes_2d(fig, shapes):
    """The plane axes of a planar arm: (axes, arm line, None, the angle text, half-width)."""
    ax = fig.add_subplot()
    reach = max(float(np.abs(s[:, :2]).max()) for s in shapes) * 1.1 or 1.0
    ax.set_aspect("equal")
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.grid(alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.plot([0], [0], "ko", ms=5)
    line, = ax.plot([], [], "-", lw=2.5)
    text = ax.text(0.02, 0.98, "", transform=ax.transAxes, va="top", family="monospace",
                   fontsize=9)
    return ax, line, None, text, reach
