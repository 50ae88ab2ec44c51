"""Cross-checks of a scenario: rules that need several keys, after the schema has validated each.

Called by ``flexsim.scenario.loader.validate`` in this order: ``check_chain`` (links, one input
per actuated coordinate), ``check_initial`` (initial state sizes), ``check_control`` (controller,
reference, sensors, actuators), then ``check_files`` (tables under the scenario's folder).  Each
raises one ``ScenarioError`` naming the key.  The keys each kind of ``input`` or ``reference``
takes are the schema's (``flexsim.scenario.schema``), not checked here; ``check_tip_deflection``
is called by the builders.
"""

from __future__ import annotations

from pathlib import Path

from flexsim.errors import ScenarioError, one_line
from flexsim.model.beam import SHAPE_DEFS
from flexsim.scenario.kind import paper_model
from flexsim.scenario.schema import MAX_COORDINATES, MAX_LINKS, ScenarioSpec, n_joints
from flexsim.scenario.tables import inside_folder


def check_tip_deflection(spec: ScenarioSpec) -> list[float] | None:
    """``initial.tip_deflection`` against the arm: one value per link, not with
    ``initial.modal``, zero on a link without in-plane modes.  Returns the values (None: the
    key is not given); raises ``ScenarioError("initial.tip_deflection", ...)``.  Called by the
    builders (``flexsim.build``, ``flexsim.build_chain.initial_state``)."""
    ini = spec.initial
    w = ini.tip_deflection
    if w is None:
        return None
    key = "initial.tip_deflection"
    if ini.modal is not None:
        raise ScenarioError(key, "give either initial.modal or initial.tip_deflection, not both")
    if len(w) != len(spec.links):
        raise ScenarioError(key, f"needs {len(spec.links)} value(s), one per link [m], got "
                                 f"{len(w)}")
    for j, (v, link) in enumerate(zip(w, spec.links)):
        if v != 0.0 and link.modes == 0:
            raise ScenarioError(key, f"link {j + 1} has no in-plane modes (links[{j}].modes = "
                                     "0): its tip deflection can only be 0")
    return list(w)


def check_chain(spec: ScenarioSpec) -> None:
    """Cross-checks of the chain keys (issue #3); the size caps of an arm (issue #25): at most
    ``MAX_LINKS`` links and ``MAX_COORDINATES`` coordinates (joint angles, ψ and every mode)."""
    if len(spec.links) > MAX_LINKS:
        raise ScenarioError("links", f"at most {MAX_LINKS} links, got {len(spec.links)}")
    n = (len(spec.links) + sum(L.modes + L.modes_out for L in spec.links)
         + (1 if spec.base_rotation else 0))
    if n > MAX_COORDINATES:
        raise ScenarioError("links", f"{n} coordinates (joint angles and modes), more than the "
                                     f"{MAX_COORDINATES} of one arm; use fewer modes per link")
    for j, link in enumerate(spec.links):
        if j == 0 and link.shape and SHAPE_DEFS[link.shape].root == "free":
            raise ScenarioError("links[0].shape", f"{link.shape} functions do not vanish at the "
                                                  "pin of link 1; use pinned-free or clamped-free")
        if (j == 0 and link.shape_out and SHAPE_DEFS[link.shape_out].root == "free"
                and link.modes_out):
            raise ScenarioError("links[0].shape_out", f"{link.shape_out} functions do not vanish "
                                                      "at the pin of link 1")
        if link.modes_out and link.EI_out is None:
            raise ScenarioError(f"links[{j}].EI_out", "required when modes_out > 0")
    p = n_joints(spec)
    if isinstance(spec.input, list) and len(spec.input) != p:
        raise ScenarioError("input", f"the arm has {p} actuated coordinate(s)"
                                     f"{' (ψ first)' if spec.base_rotation else ''}; give one "
                                     f"profile (or null) per coordinate, got {len(spec.input)}")
    if spec.input is not None and not isinstance(spec.input, list) and p > 1:
        raise ScenarioError("input", f"the arm has {p} actuated coordinates"
                                     f"{' (ψ first)' if spec.base_rotation else ''}; give a list "
                                     "of profiles, one per coordinate (null for none)")
    if spec.base_rotation and spec.plane == "horizontal" and "plane" in spec.model_fields_set:
        raise ScenarioError("plane", "with base_rotation the links move in a vertical plane; "
                                     "leave plane out or set it to vertical")


def check_initial(spec: ScenarioSpec) -> None:
    n_joints = len(spec.links)
    n_modes = sum(link.modes + link.modes_out for link in spec.links)
    ini = spec.initial
    for key in ("theta", "theta_dot"):
        if len(getattr(ini, key)) != n_joints:
            raise ScenarioError(f"initial.{key}", f"needs {n_joints} value(s), one per frame "
                                                  f"angle, got {len(getattr(ini, key))}")
    for key in ("modal", "modal_dot"):
        v = getattr(ini, key)
        if v is not None and len(v) != n_modes:
            raise ScenarioError(f"initial.{key}", f"needs {n_modes} value(s), one per elastic "
                                                  f"mode, got {len(v)}")


def check_control(spec: ScenarioSpec) -> None:
    """Cross-checks of the closed-loop keys (issue #4), in this order: the sensors, the keys
    that need a controller, the sampling, each law's own keys, the actuators, the sensors a
    control model needs and one reference per actuated coordinate."""
    _check_sensors(spec)
    if spec.controller is None:
        _check_open_loop_keys(spec)
        return
    _check_loop_timing(spec)
    _check_law_keys(spec)
    _check_actuators(spec)
    _check_model_sensors(spec)
    _check_reference_count(spec)


def _check_sensors(spec: ScenarioSpec) -> None:
    """Each sensor on an existing link: one encoder per joint, a distributed one on the link."""
    for i, sen in enumerate(spec.sensors):
        if sen.link >= len(spec.links):
            raise ScenarioError(f"sensors[{i}].link", f"no link {sen.link}; there are "
                                                     f"{len(spec.links)} (0-based)")
        L = spec.links[sen.link].length
        if sen.kind == "encoder":
            if sen.at is not None:
                raise ScenarioError(f"sensors[{i}].at", "an encoder sits at the joint; "
                                                        "'at' is for distributed sensors")
            if any(s.kind == "encoder" and s.link == sen.link for s in spec.sensors[:i]):
                raise ScenarioError(f"sensors[{i}]", f"a second encoder on joint {sen.link}")
        else:
            if sen.at is None:
                raise ScenarioError(f"sensors[{i}].at", f"required for a {sen.kind} sensor")
            if not 0.0 <= sen.at <= L:
                raise ScenarioError(f"sensors[{i}].at", f"must lie on the link, 0 <= at <= "
                                                        f"{L:g} m, got {sen.at:g}")
            if sen.resolution is not None:
                raise ScenarioError(f"sensors[{i}].resolution", "only for an encoder")


def _check_open_loop_keys(spec: ScenarioSpec) -> None:
    """Without a controller: no reference, sensors or actuators."""
    if spec.reference is not None:
        raise ScenarioError("reference", "only used with a controller")
    if spec.sensors:
        raise ScenarioError("sensors", "only used with a controller (closed-loop runs)")
    if spec.actuators:
        raise ScenarioError("actuators", "only used with a controller (model: full)")


def _check_loop_timing(spec: ScenarioSpec) -> None:
    """A closed loop: a reference, no open-loop input, a sample time that is a whole multiple
    of dt and not longer than the run."""
    c, ref = spec.controller, spec.reference
    if ref is None:
        raise ScenarioError("reference", "required when a controller is given")
    if spec.input is not None:
        raise ScenarioError("input", "a closed-loop run takes its torque from the controller; "
                                     "remove input or controller")
    dt = spec.simulation.dt
    if c.sample_time > spec.simulation.duration:
        raise ScenarioError("controller.sample_time", f"must not exceed simulation.duration "
                                                      f"({spec.simulation.duration:g} s), got "
                                                      f"{c.sample_time:g}")
    ratio = c.sample_time / dt
    if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * max(ratio, 1.0):
        raise ScenarioError("controller.sample_time", f"must be a whole multiple of "
                                                      f"simulation.dt ({dt:g} s), got "
                                                      f"{c.sample_time:g}")


def _check_law_keys(spec: ScenarioSpec) -> None:
    """The keys of the chosen law (weights, gains, omega, lqg, kp/kd, feedforward, zeta): the
    law's record (``flexsim.controllers.laws.check_law_keys``)."""
    from flexsim.controllers.laws import check_law_keys

    check_law_keys(spec)


def _check_actuators(spec: ScenarioSpec) -> None:
    """The damping loop's sensor and the point torquers (full model only)."""
    c = spec.controller
    if c.damping is not None:
        d = c.damping
        if d.sensor >= len(spec.sensors) or spec.sensors[d.sensor].kind == "encoder":
            raise ScenarioError("controller.damping.sensor", f"must index a distributed "
                                                             f"sensor of sensors, got {d.sensor}")
    for i, act in enumerate(spec.actuators):
        if act.link >= len(spec.links):
            raise ScenarioError(f"actuators[{i}].link", f"no link {act.link}; there are "
                                                       f"{len(spec.links)} (0-based)")
        L = spec.links[act.link].length
        if not 0.0 <= act.at <= L:
            raise ScenarioError(f"actuators[{i}].at", f"must lie on the link, 0 <= at <= "
                                                      f"{L:g} m, got {act.at:g}")
    if spec.actuators and c.model != "full":
        raise ScenarioError("actuators", "point torquers along the links are driven by the "
                                         "full model only (controller.model: full, Eq. 30)")


def _check_model_sensors(spec: ScenarioSpec) -> None:
    """The modes and distributed sensors a control model or frame feedback needs."""
    c = spec.controller
    n_dist = sum(s.kind != "encoder" for s in spec.sensors)
    if c.model == "modal" and c.modes is None:
        raise ScenarioError("controller.modes", "required for model 'modal'")
    if c.model == "rigid" and c.feedback_kind == "joint" and c.modes is not None:
        raise ScenarioError("controller.modes", "not used by a rigid model with joint feedback")
    needs = c.model != "rigid" or c.feedback_kind == "frame"
    if needs and n_dist == 0:
        what = (f"model {c.model!r}" if c.model != "rigid"
                else "feedback 'frame' (θ = q − u'(0))")
        raise ScenarioError("sensors", f"{what} needs distributed sensors (slope, deflection "
                                       "or curvature) to estimate the elastic motion")


def _check_reference_count(spec: ScenarioSpec) -> None:
    """One reference per actuated coordinate (a single one for a single coordinate)."""
    ref = spec.reference
    p = n_joints(spec)
    if isinstance(ref, list):
        if len(ref) != p:
            raise ScenarioError("reference", f"the arm has {p} actuated coordinate(s)"
                                             f"{' (ψ first)' if spec.base_rotation else ''}; "
                                             f"give one reference (or null) per coordinate, "
                                             f"got {len(ref)}")
    else:
        if p > 1:
            raise ScenarioError("reference", f"the arm has {p} actuated coordinates"
                                             f"{' (ψ first)' if spec.base_rotation else ''}; "
                                             "give a list of references, one per coordinate "
                                             "(null holds the initial angle)")


def table_files(spec: ScenarioSpec) -> list[tuple[str, str]]:
    """(key, file) of every table the scenario reads: input.file, input[j].file, reference..."""
    out = []
    for top in ("input", "reference"):
        value = getattr(spec, top)
        items = list(enumerate(value)) if isinstance(value, list) else [(None, value)]
        for i, item in items:
            if getattr(item, "file", None) is not None:
                out.append((f"{top}[{i}].file" if i is not None else f"{top}.file", item.file))
    return out


def check_files(spec: ScenarioSpec, base_dir: Path, allow_outside: bool) -> None:
    """Tables lie under the scenario's folder (``..`` and symbolic links resolved), unless
    ``allow_outside``.  (That they are regular files of bounded size is checked on reading.)"""
    for key, file in table_files(spec):
        if not file.strip() or "\x00" in file:
            raise ScenarioError(key, "must be a file name (relative to the scenario's folder)")
        if not allow_outside and not inside_folder(file, base_dir):
            raise ScenarioError(key, f"{one_line(file)} lies outside the scenario's folder "
                                     f"({one_line(base_dir)}); "
                                     "tables are read only from under it unless you pass "
                                     "--allow-outside (allow_outside=True)")


def check_chain_model(spec: ScenarioSpec) -> None:
    """The chain engines' rules on the ``model`` keys (called by the chain's builder and by
    ``flexsim campbell`` on a chain, not at load: a single link may take them): no
    ``softening: false`` (the fully linear model is the single link's), and the combinations of
    ``kinematics / kinetic_energy / orientation_constraints`` that exist, the paper's model or
    the full kinetic energy with either field and either joint model
    (``flexsim.model.chain_nl``)."""
    m = spec.model
    if m.softening is False:
        raise ScenarioError("model.softening", "false (the fully linear model) exists for the "
                                               "single link only; chains keep the softening "
                                               "terms")
    if m.kinetic_energy == "quadratic" and not paper_model(spec):
        key = ("model.kinematics" if m.kinematics == "exact"
               else "model.orientation_constraints")
        raise ScenarioError(key, "the quadratic kinetic energy (Eq. 38) is the paper's "
                                 "truncation of its own second-order field without "
                                 "orientation constraints; use kinetic_energy: full, or "
                                 "kinematics: second-order with orientation_constraints: "
                                 "false")
    if not paper_model(spec) and (not m.stiffening or m.softening is not None):
        raise ScenarioError("model.stiffening" if not m.stiffening else "model.softening",
                            "the stiffening and softening terms are part of the full "
                            "kinetic energy and cannot be dropped; the switches exist for the "
                            "paper's model (kinetic_energy: quadratic)")
