"""Draw docs/frames.png: flexsim's frames, angles and signs (README, "Frames, angles and signs").

Run from the repository root: ``python docs/frames_figure.py [OUT.png]``.  Everything drawn is
flexsim's convention (``flexsim/model/exact.py``, "Joints and chain"; ``flexsim.results.labels``):

* inertial x–y is the plane of motion (x to the right, y up when the plane is vertical), joint
  axes along z (out of the page); gravity g along −y;
* ``theta`` (``initial.theta``, ``theta_final``, the log's ``theta``) are *absolute* frame angles,
  each from the inertial x axis, counter-clockwise positive; the encoders ``q`` are the joint
  angles, link j relative to the end of link j−1;
* a positive joint torque T_j turns link j counter-clockwise (and reacts on link j−1);
* ``tip_deflection`` is the tip's distance from the link's frame axis, counter-clockwise side
  positive: the mean axis (pinned-free, free-free functions) or the root tangent (clamped ones,
  the defaults), as the log's ``tip_deflection_frame`` says;
* with ``base_rotation`` the base angle ψ turns the plane of motion about the vertical y axis.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Arc, FancyArrowPatch  # noqa: E402

OUT = Path(__file__).resolve().parent / "frames.png"


def _arrow(ax, a, b, **kw):
    kw.setdefault("arrowstyle", "-|>")
    kw.setdefault("mutation_scale", 12)
    kw.setdefault("lw", 1.2)
    ax.add_patch(FancyArrowPatch(a, b, **kw))


def _angle(ax, centre, r, a0, a1, text, color, dx=0.0, dy=0.0):
    """Arc from angle a0 to a1 [rad] with an arrow head at a1 and its label."""
    ax.add_patch(Arc(centre, 2 * r, 2 * r, theta1=np.degrees(min(a0, a1)),
                     theta2=np.degrees(max(a0, a1)), color=color, lw=1.1))
    end = np.array(centre) + r * np.array([np.cos(a1), np.sin(a1)])
    tang = np.sign(a1 - a0) * np.array([-np.sin(a1), np.cos(a1)])
    _arrow(ax, end - 0.02 * tang, end, color=color, mutation_scale=10)
    mid = 0.5 * (a0 + a1)
    ax.text(centre[0] + (r + 0.09) * np.cos(mid) + dx, centre[1] + (r + 0.09) * np.sin(mid) + dy,
            text, color=color, fontsize=11, ha="center", va="center")


def draw(out: Path = OUT) -> Path:
    fig, ax = plt.subplots(figsize=(8.6, 6.0))
    th1, th2, L1, L2 = np.radians(35.0), np.radians(75.0), 1.5, 1.1
    o = np.array([0.0, 0.0])
    e1 = np.array([np.cos(th1), np.sin(th1)])
    n1 = np.array([-np.sin(th1), np.cos(th1)])
    e2 = np.array([np.cos(th2), np.sin(th2)])
    n2 = np.array([-np.sin(th2), np.cos(th2)])
    # inertial axes
    _arrow(ax, (-0.3, 0), (2.25, 0), color="k")
    _arrow(ax, (0, -0.3), (0, 2.45), color="k")
    ax.text(2.28, -0.02, "x (inertial)", fontsize=10, va="center")
    ax.text(0.04, 2.48, "y (up; gravity along −y)", fontsize=10)
    ax.plot([0], [0], "o", ms=7, mfc="white", mec="k", zorder=5)
    ax.text(-0.12, -0.33, "z ⊙ (joint axes, out of the page)", fontsize=9, ha="right")
    _arrow(ax, (-0.55, 1.7), (-0.55, 1.25), color="C3", lw=1.6)
    ax.text(-0.5, 1.78, "g", color="C3", fontsize=12)
    # link 1: frame axis (dashed) and the deflected centre line
    s = np.linspace(0.0, 1.0, 60)
    w1 = 0.12 * (3 * s**2 - s**3) / 2.0           # a clamped shape, tip deflection 0.12
    ax.plot(*np.stack([o + L1 * e1 * 1.08, o]).T, "--", color="0.55", lw=1.0)
    p1 = o + np.outer(L1 * s, e1) + np.outer(w1, n1)
    ax.plot(p1[:, 0], p1[:, 1], color="C0", lw=3.0)
    tip1 = p1[-1]
    foot1 = o + L1 * e1
    _arrow(ax, foot1, tip1, color="C2", arrowstyle="<|-|>", mutation_scale=8, lw=1.0)
    ax.text(*(foot1 + np.array([0.12, -0.22])), "w₁ = tip_deflection\n(> 0: to the counter-"
            "clockwise side\nof the frame axis)", color="C2", fontsize=8.5, va="top")
    ax.text(*(o + 0.76 * L1 * e1 - 0.05 * n1), "link 1 frame axis (root tangent: clamped "
            "functions;\nmean axis: pinned-free / free-free)", color="0.35", fontsize=7.5,
            ha="center", va="top", rotation=np.degrees(th1), rotation_mode="anchor")
    # link 2 from link 1's tip
    w2 = 0.06 * (3 * s**2 - s**3) / 2.0
    p2 = tip1 + np.outer(L2 * s, e2) + np.outer(w2, n2)
    ax.plot(p2[:, 0], p2[:, 1], color="C0", lw=3.0)
    ax.plot(*np.stack([tip1, tip1 + 0.9 * L2 * e2]).T, "--", color="0.55", lw=1.0)
    slope = np.arctan(0.12 * 3.0 / (2.0 * L1))      # link 1's end tangent (w1'(L))
    t1 = np.array([np.cos(th1 + slope), np.sin(th1 + slope)])
    ax.plot(*np.stack([tip1, tip1 + 0.55 * t1]).T, ":", color="0.55", lw=1.0)
    ax.plot(*np.stack([tip1, tip1 + np.array([0.55, 0.0])]).T, ":", color="0.55", lw=1.0)
    ax.plot([tip1[0]], [tip1[1]], "o", ms=6, mfc="white", mec="k", zorder=5)
    ax.text(*(p2[-1] + np.array([0.05, 0.02])), "tip (payload)", fontsize=9)
    # angles
    _angle(ax, o, 0.45, 0.0, th1, "θ₁", "C1", dx=0.03)
    _angle(ax, tip1, 0.42, 0.0, th2, "θ₂ (absolute)", "C1", dx=0.32, dy=-0.05)
    _angle(ax, tip1, 0.27, th1 + slope, th2, "q₂", "C4", dx=0.02, dy=0.04)
    ax.text(*(tip1 + np.array([-0.95, 0.42])), "q₂ = encoder 2: link 2 from the\nend "
            "tangent of link 1", color="C4", fontsize=8.5)
    # torques (counter-clockwise positive)
    ax.add_patch(Arc(o, 0.28, 0.28, theta1=200, theta2=330, color="C3", lw=1.3))
    a = np.radians(330)
    _arrow(ax, 0.14 * np.array([np.cos(a - 0.3), np.sin(a - 0.3)]),
           0.14 * np.array([np.cos(a), np.sin(a)]), color="C3", mutation_scale=10)
    ax.text(0.2, -0.24, "T₁ > 0", color="C3", fontsize=10)
    ax.add_patch(Arc(tip1, 0.22, 0.22, theta1=120, theta2=250, color="C3", lw=1.3))
    b = np.radians(250)
    _arrow(ax, tip1 + 0.11 * np.array([np.cos(b - 0.3), np.sin(b - 0.3)]),
           tip1 + 0.11 * np.array([np.cos(b), np.sin(b)]), color="C3", mutation_scale=10)
    ax.text(*(tip1 + np.array([-0.42, -0.12])), "T₂ > 0", color="C3", fontsize=10)
    # base rotation about the vertical
    ax.add_patch(Arc((0, 2.05), 0.5, 0.16, theta1=200, theta2=340, color="C5", lw=1.3))
    c = np.radians(340)
    _arrow(ax, (0.25 * np.cos(c - 0.25), 2.05 + 0.08 * np.sin(c - 0.25)),
           (0.25 * np.cos(c), 2.05 + 0.08 * np.sin(c)), color="C5", mutation_scale=10)
    ax.text(-0.3, 2.22, "ψ (base_rotation):\nthe plane turns\nabout y", color="C5",
            fontsize=9, ha="right")
    ax.set_title("flexsim: frames, angles and signs (all counter-clockwise positive about z)",
                 fontsize=11)
    ax.set_aspect("equal")
    ax.set_xlim(-0.9, 3.4)
    ax.set_ylim(-0.45, 2.7)
    ax.axis("off")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(draw(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT))
