"""Planning a sweep: every case validated and built (``plan_cases``), grouped by structure
(``structure_key``) and stacked into batches along the case axis (``make_batches``).

Execution
---------
Cases are validated and built first (any invalid value: ``ScenarioError`` before a case runs).
Cases of one *structure* are integrated together along the batch axis.

* Single link (structure: mode count, model flags, input kind, dt, steps): the state is held as
  (2N+3, B), each case a column, and Eqs. 54-55 are evaluated with elementwise numpy operations
  only, so a case's arithmetic does not depend on which other cases share its batch (results
  are identical for any batch size, worker count or Dask).
* Chains (structure: link count, in- and out-of-plane mode counts per link, base rotation,
  gravity on/off, payload inertia on/off, input kind per joint, dt, steps): every case's link
  integrals are stacked by ``flexsim.model.chain.chain_model`` (one shared model when all cases
  have the same arm) and ``flexsim.model.chain.rhs`` runs on the (2n+1, B) state; results equal
  ``simulate_chain`` to round-off (1e-12 relative, tested).
* The nonlinear chain (the modal defaults; structure: the arm, the input kind, dt, steps): the
  cases of one arm run as one compiled integration (``flexsim.sweep.kernel._run_nl_batch``),
  each case the bits of its own run; each case's log and summary as ``flexsim run`` makes them.
  One planar link: also the cases whose arms differ only in the data the lanes take per case
  (EI, mass, damping, payload, hub, friction, gravity: ``lanes_key``), in lanes.
* Closed loops: the driver (``flexsim.drivers.closed_loop_chain.run_chain_closed_loop``) holds
  one controller, so the cases that differ in the initial state only form one batch, and for
  the paper's law (Eq. 26) also those that differ in its weights (each case's gains along the
  batch axis); any other case its own (the batches run in parallel); a noisy loop runs alone
  (its seeded noise stream is drawn for the whole batch).  The metrics come from each case's
  log (``closed_loop_chain.finish_log``, ``flexsim.results.summary``), as ``flexsim run``
  computes them.
* Prescribed motion: each case runs alone (``simulate_prescribed``).

A link property that varies gets its own modes and modal integrals (``flexsim.build`` /
``build_chain`` run for every distinct link).  Planning skips the YAML text of each case
(``validate(..., keep_text=False)``) unless ``--keep-histories`` writes the case logs.

Validation once (issue 26)
--------------------------
The first case is validated; where every varied key is a number of
``flexsim.sweep.values.FAST_FIELDS`` the others are checked as arrays and take its spec with
their numbers put in (``flexsim.sweep.values``: which rules are rechecked and how).  A sweep
over a torque profile's numbers and link or payload data on one coordinate is designed as
arrays (``_input_arrays``: an arm per distinct link, the amplitudes with its inertia), and on
the single link stacked straight into batches (``plan_batches``); everything else is built
case by case as above.  ``plan_cases(..., fast=False)`` validates every case (the tests'
reference: the same cases, batches and rows bit for bit, the same errors).
(How a diverging case is isolated: ``flexsim.sweep.kernel``.)
"""

from __future__ import annotations

import copy
import gc
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from flexsim.build import System, build, build_input, input_warnings, link_warnings
from flexsim.build_chain import chain_with_input
from flexsim.controllers.profiles import NoInput, Profile, TableProfile
from flexsim.errors import ScenarioError
from flexsim.model.link_arms import model_rows
from flexsim.model.single_link import SingleLinkModel
from flexsim.scenario import Scenario, apply_override, dump_yaml, one_input, validate
from flexsim.scenario.loader import is_index
from flexsim.sweep.spec import SweepDef

#: cases per batch (peak memory ~ 30 state-sized arrays of this width).  640, not 2,560: a
#: batch's records are fresh memory (~0.14 MB a case of 1,000 steps on the defaults, the
#: rigid arm's beside them), and on Linux a process's first use of that much memory costs
#: the kernel's page work — numpy asks for huge pages, which the kernel may compact memory
#: to find: 1.6 s of system time for 0.7 GB on the 2-core VM (4 KB pages: 0.25 s; pages
#: freed by an earlier batch: 0.05 s).  The 10,000-case seed sweep on the defaults, 2
#: workers: 13.1-16.5 s (3.8-4.2 s system) at 2,560 and 1,280 cases a batch, 11.8-12.1 s
#: (0.5-0.9 s) at 320 and 640; the paper's model's and the estimates' sweeps alike within
#: the noise.  Smaller batches also keep both workers busy on sweeps of a few thousand cases.
DEFAULT_BATCH = 640
HISTORY_BATCH = 64        # cases per batch with --keep-histories (full records are kept)
#: the compiled kernels' lanes (``single_link_numba.LANES``, ``single_link_lanes.LANES``,
#: ``chain_lanes.LANES``): batches are cut in whole blocks of them where they can be, since
#: a block runs all its lanes however few are live (200 cases ran as 256: 28 % of wasted work)
LANE_BLOCK = 64


def lane_aligned(size: int, cap: int) -> int:
    """``size`` cases per batch rounded up to whole ``LANE_BLOCK`` blocks where that stays
    within ``cap``, else down to whole blocks (at least one block; a size below a block is
    kept)."""
    if size <= LANE_BLOCK:
        return size
    up = -(-size // LANE_BLOCK) * LANE_BLOCK
    return up if up <= cap else max(LANE_BLOCK, cap // LANE_BLOCK * LANE_BLOCK)


# ----------------------------------------------------------------------------- planning ---

#: what a case runs: the single link (Eqs. 54-55), a chain, a closed loop, prescribed motion
KINDS = ("single-link", "chain", "closed-loop", "prescribed")


@dataclass(frozen=True)
class Case:
    """One validated, built case: ``system`` is a ``System`` (single link), a
    ``flexsim.build_chain.ChainSystem``, a ``flexsim.drivers.closed_loop_chain.ChainClosedLoop``
    or a ``flexsim.drivers.prescribed.PrescribedSystem`` (``kind`` says which)."""

    index: int
    system: Any
    kind: str = "single-link"


def _build_key(spec) -> str:
    return spec.model_dump_json(exclude={"input", "name", "description", "source"})


def _case_kind(sc: Scenario) -> str:
    """The case's kind of run (``flexsim.system.kind_name``, the one dispatch)."""
    from flexsim.system import kind_name

    return kind_name(sc.spec)


def plan_cases(sweep: SweepDef, indices: list[int] | None = None,
               keep_text: bool = False, fast: bool = True) -> list[Case]:
    """Validate and build every case (or those in ``indices``); raises ``ScenarioError``.

    Single link and chains: the arm is built once per distinct scenario-without-input (so each
    distinct link gets its own modes and integrals; ``build``, ``build_chain``), the input of
    every case from its own values (``inputs.build_input``, ``build_chain.chain_with_input``).
    Closed loops and prescribed motion: every case is built from its own scenario
    (``build_chain_closed_loop``, ``build_prescribed``), identical scenarios once.
    ``keep_text``: keep each case's YAML text (only needed where its log is written).

    The first case is validated as ``flexsim run`` validates it; when every varied key is a
    number ``flexsim.sweep.values`` knows (a profile's times and targets, link data, weights,
    gains), the other cases are checked as arrays and take the first one's validated spec with
    their numbers put in (no pydantic per case; any flagged case is validated on its own, so
    its error is the same).  ``fast=False``: every case validated on its own (the reference
    the tests compare with).
    """
    with _gc_paused():
        return _plan_cases(sweep, indices, keep_text, fast)


@contextmanager
def _gc_paused() -> Iterator[None]:
    """The cyclic garbage collector off while inside (and on again after, if it was on).

    Planning builds ~30 objects per case and keeps them all: the collector's full passes over
    that growing heap cost ~40 % of the planning time of a 10,000-case sweep, and find nothing
    to free (reference counting frees the temporaries)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def case_data(base: dict, keys: tuple[str, ...], values: tuple[Any, ...]) -> dict:
    """The scenario mapping of one case: ``base`` with ``keys`` set to ``values``, as
    ``apply_override`` on a ``copy.deepcopy(base)`` gives it (errors included), but copying
    only the mappings and lists on the keys' paths: the rest is shared with ``base``, which
    validation only reads."""
    data = dict(base)
    for k, v in zip(keys, values):
        node: Any = data
        for part in k.split(".")[:-1]:      # replace each container on the path by a copy
            if isinstance(node, dict):
                child = node.get(part)
                key: Any = part
            elif isinstance(node, list) and is_index(part) and 0 <= int(part) < len(node):
                key = int(part)
                child = node[key]
            else:
                break
            if isinstance(child, dict):
                child = dict(child)
            elif isinstance(child, list):
                child = list(child)
            else:
                break                       # missing or a scalar: apply_override's business
            node[key] = child
            node = child
        apply_override(data, k, copy.deepcopy(v))
    return data


class _Builder:
    """The builds of one planning: the arm once per distinct scenario-without-input, the
    input per case (``plan_cases``)."""

    def __init__(self, keys: tuple[str, ...], keep_text: bool) -> None:
        self.cache: dict[str, System] = {}
        self.built: dict[str, Any] = {}
        self.keep_text = keep_text
        # a sweep over the input alone: every case's scenario-without-input is the base's (no
        # validator derives another key from the input), so its build key is computed once
        self.input_only = all(k == "input" or k.startswith("input.") for k in keys)
        self.link_key: str | None = None
        self.chain_key: str | None = None

    def system(self, sc: Scenario, kind: str) -> Any:
        if kind == "single-link":
            key = self.link_key if self.link_key is not None else _build_key(sc.spec)
            if self.input_only:
                self.link_key = key
            base = self.cache.get(key)
            if base is None:
                base = self.cache[key] = build(sc)
                return base
            torque, theta_f, T = build_input(sc, base.integrals.I_origin)
            warns = tuple(link_warnings(sc.spec) + input_warnings(torque, sc.spec.simulation.dt))
            return replace(base, scenario=sc, torque=torque, theta_final=theta_f,
                           maneuver_time=T, warnings=warns)   # this case's own
        if kind == "chain" and sc.spec.initial.equilibrium != "static":
            # the arm is built once, the input per case
            key = self.chain_key if self.chain_key is not None else _build_key(sc.spec)
            if self.input_only:
                self.chain_key = key
            base = self.built.get(key)
            if base is None:
                system = self.built[key] = _build_other(kind, sc)
                return system
            return chain_with_input(base, sc)
        key = sc.spec.model_dump_json()
        system = self.built.get(key)
        if system is None:
            system = self.built[key] = _build_other(kind, sc)
        elif self.keep_text:
            system = _with_scenario(kind, system, sc)
        return system


def _case_error(sweep: SweepDef, i: int, exc: ScenarioError) -> ScenarioError:
    """A case's error, naming the case and its values."""
    where = ", ".join(f"{k}={lab}" for k, lab in zip(sweep.keys, sweep.labels(i)))
    return ScenarioError(exc.key, f"{exc.message} (sweep case {i}: {where})")


def _validated(sweep: SweepDef, i: int, keep_text: bool) -> Scenario:
    """Case ``i`` validated on its own (``flexsim.scenario.validate``)."""
    data = case_data(sweep.base, sweep.keys, sweep.cases[i])
    return validate(data, sweep.base_dir, sweep.name, keep_text=keep_text,
                    allow_outside=sweep.allow_outside)


@dataclass(frozen=True)
class _Fast:
    """The cases of a sweep whose varied keys are numbers (``flexsim.sweep.values``): the
    validated first case, the leaves, the values as columns, the cases to validate alone."""

    first: int
    scenario: Scenario
    leaves: list
    tree: dict                     # ``values.update_tree`` of the leaves
    columns: list[np.ndarray]      # per leaf, (len(order),) float64
    suspect: np.ndarray            # (len(order),) bool
    position: dict[int, int]       # case index -> row of the columns
    rows: list[tuple[float, ...]]  # the columns' rows as Python floats

    def spec(self, i: int) -> Any:
        from flexsim.sweep.values import case_spec

        return case_spec(self.scenario.spec, self.tree, self.rows[self.position[i]])


def _fast_plan(sweep: SweepDef, order: list[int], keep_text: bool) -> _Fast | None:
    """Validate the first case of ``order`` (raising its error) and, when every varied key is
    a number ``flexsim.sweep.values`` knows, check the values of the others as arrays; None
    where the sweep is planned case by case."""
    from flexsim.sweep.values import number_array, resolve, suspects, update_tree

    if not order:
        return None
    first = order[0]
    try:
        sc = _validated(sweep, first, keep_text)
    except ScenarioError as exc:
        raise _case_error(sweep, first, exc) from None
    leaves = resolve(sc.spec, sweep.keys)
    if leaves is None:
        return None
    cols, bads = [], []
    for j in range(len(leaves)):
        x, bad = number_array([sweep.cases[i][j] for i in order])
        cols.append(x)
        bads.append(bad)
    sus = suspects(leaves, cols, bads, sc.spec)
    sus[0] = False
    return _Fast(first, sc, leaves, update_tree(leaves), cols, sus,
                 {i: r for r, i in enumerate(order)}, list(zip(*[c.tolist() for c in cols])))


def case_specs(sweep: SweepDef, order: list[int]) -> list[Any]:
    """The validated spec of each case of ``order`` as ``plan_cases`` validates it (the first
    case's with the others' numbers put in where ``_fast_plan`` checked them, else each
    validated on its own): what a finished case's estimates read, without a build."""
    plan = _fast_plan(sweep, order, False) if order else None
    out = []
    for r, i in enumerate(order):
        if plan is None or plan.suspect[r]:
            try:
                out.append(_validated(sweep, i, False).spec)
            except ScenarioError as exc:
                raise _case_error(sweep, i, exc) from None
        else:
            out.append(plan.scenario.spec if i == plan.first else plan.spec(i))
    return out


def _plan_cases(sweep: SweepDef, indices: list[int] | None, keep_text: bool,
                fast: bool = True) -> list[Case]:
    order = list(range(len(sweep.cases))) if indices is None else list(indices)
    plan = _fast_plan(sweep, order, keep_text) if fast else None
    cases = None if plan is None else _input_cases(sweep, order, plan, keep_text)
    return cases if cases is not None else _each_case(sweep, order, plan, keep_text)


def _each_case(sweep: SweepDef, order: list[int], plan: _Fast | None,
               keep_text: bool) -> list[Case]:
    """Every case built on its own (its scenario validated, or the first one's with its
    numbers put in where ``plan`` checked them)."""
    from flexsim.sweep.values import case_scenario

    builder = _Builder(sweep.keys, keep_text)
    same_kind = plan is not None and all(leaf.is_input for leaf in plan.leaves)
    kind0 = _case_kind(plan.scenario) if plan is not None else None
    out = []
    for r, i in enumerate(order):
        try:
            if plan is None or plan.suspect[r]:
                sc = _validated(sweep, i, keep_text)
            elif i == plan.first:
                sc = plan.scenario
            else:
                sc = case_scenario(plan.scenario, plan.spec(i), _text(sweep, i, keep_text))
            kind = kind0 if same_kind and not plan.suspect[r] else _case_kind(sc)
            system = builder.system(sc, kind)
        except ScenarioError as exc:
            raise _case_error(sweep, i, exc) from None
        out.append(Case(i, system, kind))
    return out


def _text(sweep: SweepDef, i: int, keep_text: bool) -> str:
    """Case ``i``'s YAML text as ``validate`` keeps it (empty unless ``keep_text``)."""
    return dump_yaml(case_data(sweep.base, sweep.keys, sweep.cases[i])) if keep_text else ""


# ------------------------------------------ sweeps over a torque profile's numbers and arms ---

@dataclass(frozen=True)
class _Inputs:
    """The arms and designed torque profiles of a sweep over numbers (``_input_arrays``), one
    entry per planned case: A and T as ``inputs.build_input`` / ``inputs._joint_profile``
    compute them case by case (the same elementwise operations, so the same bits), θ_f (NaN:
    none) and where a switching time is off the step grid."""

    kind: str
    arms: list                     # per distinct arm: the system its first case built
    arm_warnings: list             # per arm: a later case's warnings but the input's
    arm: np.ndarray                # (n,) the arm of each case
    builds: np.ndarray             # (n,) bool: the case that built its arm (its own system)
    A: np.ndarray
    T: np.ndarray
    theta_final: np.ndarray
    off_grid: np.ndarray           # (n,) bool
    first_off: np.ndarray          # (n,) the first switching time off the grid (where one is)
    #: single links built at once (``_link_arms``): every arm's data, ``arms`` then holds the
    #: first arm's system alone (``_single_link_batches`` reads no other)
    link: Any = None


def _arms(plan: _Fast, n: int) -> tuple[list[int], np.ndarray]:
    """(the row of each distinct arm's first case, the arm of every row): cases with the
    same link and payload numbers, bit for bit, share an arm (as their scenarios without
    input are the same: ``_build_key``)."""
    cols = [c for leaf, c in zip(plan.leaves, plan.columns) if not leaf.is_input]
    if not cols:
        return [0], np.zeros(n, int)
    rows = np.ascontiguousarray(np.stack(cols, axis=1))
    # each row as one opaque value (its bytes: -0.0 and 0.0 differ, as the scenarios' do)
    v = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).ravel()
    _, first, inverse = np.unique(v, return_index=True, return_inverse=True)
    rank = np.empty(first.size, int)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)   # by first appearance
    return np.sort(first).tolist(), rank[inverse.ravel()]


#: the link data the single link's arms are built from at once (``_link_arms``)
LINK_FIELDS = ("length", "mass_per_length", "EI")


def _link_arms(plan: _Fast, firsts: list[int], first: System) -> Any:
    """Every distinct arm of a single-link sweep over ``links[0]``'s length, mass per length
    and EI in one evaluation (``flexsim.model.link_arms``: the integrals, the closed form's
    data and the highest frequency, scaled from the dimensionless link), or None where an arm
    fails a check of ``build_single_link`` (non-finite integrals, the RK4 limit: the cases are
    then built one by one, so that the first error is raised).  ``first`` is the first arm's
    own build; every arm shares its initial state (no ``initial.tip_deflection``)."""
    from flexsim.model.link_arms import link_arms
    from flexsim.model.tableau import RK4_IMAG_LIMIT
    from flexsim.scenario import check_tip_deflection

    spec = plan.scenario.spec
    if first.modes.unit is None or (check_tip_deflection(spec) is not None and first.modes.n):
        return None
    link = spec.links[0]
    col = {leaf.field: c for leaf, c in zip(plan.leaves, plan.columns) if not leaf.is_input}
    rows = np.array(firsts)
    L, m, EI = (col[name][rows] if name in col else np.full(rows.size, float(getattr(link, name)))
                for name in LINK_FIELDS)
    arms = link_arms(first.modes.unit, L, m, EI, spec.model.stiffening, spec.model.softening)
    for a in vars(arms.integrals).values():
        if not np.all(np.isfinite(a)):
            return None
    if first.modes.n and np.any(spec.simulation.dt * arms.omega_max > RK4_IMAG_LIMIT):
        return None
    return arms


def _chain_arms(plan: _Fast, firsts: list[int]) -> tuple[list, list[float]] | None:
    """The distinct arms of a sweep over ``links[0]``'s length, mass per length and EI on a
    one-link nonlinear chain (the defaults): the first case's build, the others scaled from
    it at once (``flexsim.build_chain.scaled_arms``), each with the first case's input, and
    the inertia of each arm's design (``rigid_mass``, once per rigid arm); None where that
    does not apply or an arm fails its checks (built one by one then)."""
    from flexsim.build_chain import rigid_mass, scaled_arms

    first = _build_other("chain", plan.scenario)
    rigid = first.rigid_model
    if rigid.n != 1 or np.any(rigid.gravity):          # not joint_inputs' scalar design
        return None
    link = plan.scenario.spec.links[0]
    col = {leaf.field: c for leaf, c in zip(plan.leaves, plan.columns) if not leaf.is_input}
    rows = np.array(firsts[1:])
    L, m, EI = (col[name][rows] if name in col else np.full(rows.size, float(getattr(link, name)))
                for name in LINK_FIELDS)
    rest = scaled_arms(first, L, m, EI)
    if rest is None:
        return None
    arms = [first, *rest]
    by_rigid: dict[int, float] = {}            # (arms of one length and mass: one)
    for a in arms:
        if id(a.rigid_model) not in by_rigid:
            by_rigid[id(a.rigid_model)] = rigid_mass(plan.scenario.spec, a.rigid_model)[0, 0]
    return arms, [by_rigid[id(a.rigid_model)] for a in arms]


def _one_arm(kind: str, sc: Scenario) -> tuple[Any, float, tuple[str, ...]] | None:
    """A sweep's arm built from its first case (``_input_arrays``): the system, the inertia
    the rest-to-rest design reads and the arm's warnings; None for a chain whose rigid arm
    is not one coordinate without gravity (not ``joint_inputs``' scalar design)."""
    from flexsim.build_chain import arm_warnings, rigid_mass

    if kind == "single-link":
        system = build(sc)
        return system, system.integrals.I_origin, tuple(link_warnings(sc.spec))
    system = _build_other(kind, sc)
    rigid = system.rigid_model
    if rigid.n != 1 or np.any(rigid.gravity):
        return None
    return system, rigid_mass(sc.spec, rigid)[0, 0], tuple(arm_warnings(sc.spec))


def _input_arrays(plan: _Fast, order: list[int], sweep: SweepDef,
                  keep_text: bool, at_once: bool = False) -> _Inputs | None:
    """The arms and profiles of a sweep over ``input``'s numbers and link or payload data on
    one coordinate without gravity (the single link, or a one-link chain: the closed-form
    design), or None (planned case by case, ``_each_case``): other keys, a flagged case, a
    table or prescribed input, arms of different kinds, or any error (a case's error is then
    raised case by case, in the order of the cases).  ``at_once``: the single link's arms in
    one evaluation (``_link_arms``: no system per arm, so not for kept logs); a one-link
    nonlinear chain's arms are scaled from the first at once either way (``_chain_arms``)."""
    from flexsim.build_chain import arm_warnings
    from flexsim.controllers.profiles import design_amplitude
    from flexsim.scenario.schema import TorqueProfileInput
    from flexsim.sweep.values import case_scenario

    spec = plan.scenario.spec
    kind = _case_kind(plan.scenario)
    inp = one_input(spec)
    if (plan.suspect.any() or kind not in ("single-link", "chain")
            or not isinstance(inp, TorqueProfileInput) or spec.initial.equilibrium == "static"
            or not all(leaf.is_input or leaf.path[0] in ("links", "payload")
                       for leaf in plan.leaves)):
        return None
    n = len(order)
    firsts, arm = _arms(plan, n)
    arms, inertia, warns = [], [], []
    link = None
    scaled = len(firsts) > 1 and all(leaf.is_input or (leaf.path[:2] == ("links", 0)
                                                       and leaf.field in LINK_FIELDS)
                                     for leaf in plan.leaves)
    chain_arms = scaled and kind == "chain"         # (each case keeps its system either way)
    at_once = at_once and scaled and kind == "single-link"
    builds = None
    try:
        if at_once:          # the first arm built, the others with it at array speed
            arms = [build(plan.scenario)]
            link = _link_arms(plan, firsts, arms[0])
            if link is None:
                return None
            inertia = link.integrals.I_origin
            warns = [tuple(link_warnings(spec))] * len(firsts)
        elif chain_arms:     # the first arm built, the others scaled from it at once
            got = _chain_arms(plan, firsts)
            if got is not None:
                arms, inertia = got
                warns = [tuple(arm_warnings(spec))] * len(firsts)
                builds = np.arange(n) == 0      # (the others: the first case's input put in)
        for r in ([] if at_once or builds is not None else firsts):
            i = order[r]
            sc = (plan.scenario if r == 0 else
                  case_scenario(plan.scenario, plan.spec(i), _text(sweep, i, keep_text)))
            one = _one_arm(kind, sc) if _case_kind(sc) == kind else None
            if one is None:
                return None
            arms.append(one[0])
            inertia.append(one[1])
            warns.append(one[2])
    except ScenarioError:
        return None
    col = {leaf.field: c for leaf, c in zip(plan.leaves, plan.columns) if leaf.is_input}

    def value(name: str) -> np.ndarray:
        return col[name] if name in col else np.full(n, float(getattr(inp, name)))

    T = value("maneuver_time")
    if inp.amplitude is not None:
        A, theta = value("amplitude"), np.full(n, np.nan)
    else:
        theta = value("theta_final")
        A = design_amplitude(inp.profile, np.array(inertia, dtype=float)[arm], theta, T)
    if not np.all(np.isfinite(A)):
        return None
    dt = spec.simulation.dt
    bp = np.stack([0.5 * T, T], axis=-1) if inp.profile == "bang-bang" else T[:, None]
    off = np.abs(bp / dt - np.round(bp / dt)) > 1e-6          # (input_warnings, _off_grid)
    first_off = bp[np.arange(n), np.argmax(off, axis=1)]
    if builds is None:
        builds = np.zeros(n, bool)
        builds[firsts] = True
    return _Inputs(kind, arms, warns, arm, builds, A, T, theta, off.any(axis=1), first_off, link)


def _input_cases(sweep: SweepDef, order: list[int], plan: _Fast, keep_text: bool,
                 ins: _Inputs | None = None) -> list[Case] | None:
    """The cases of a sweep over numbers (``_input_arrays``) as ``_each_case`` builds them:
    the system of each case's arm with the case's scenario, profile, target, maneuver time and
    warnings (the case that built the arm: that system itself)."""
    from flexsim.sweep.values import case_scenario

    ins = ins or _input_arrays(plan, order, sweep, keep_text)
    if ins is None:
        return None
    chain = ins.kind == "chain"
    if chain:
        from flexsim.build_chain import JointInputs
    prof = one_input(plan.scenario.spec).profile
    A, Ts, theta = ins.A.tolist(), ins.T.tolist(), ins.theta_final.tolist()
    out = []
    for r, i in enumerate(order):
        a = int(ins.arm[r])
        if ins.builds[r]:
            out.append(Case(i, ins.arms[a], ins.kind))
            continue
        sc = case_scenario(plan.scenario, plan.spec(i), _text(sweep, i, keep_text))
        th = None if math.isnan(theta[r]) else theta[r]
        T = Ts[r]
        tq = Profile(prof, np.array([A[r]]), np.array([T]))
        arm = ins.arm_warnings[a]
        warns = ((*arm, f"input: switching time {float(ins.first_off[r]):g} s is not a "
                        "multiple of dt; RK4 loses accuracy in that step")
                 if ins.off_grid[r] else arm)
        if chain:
            system = _fast_replace(ins.arms[a], scenario=sc, torque=JointInputs((tq,)),
                                   theta_final=(th,), maneuver_time=T, warnings=warns)
        else:
            system = _fast_replace(ins.arms[a], scenario=sc, torque=tq, theta_final=th,
                                   maneuver_time=T, warnings=warns)
        out.append(Case(i, system, ins.kind))
    return out


#: the off-grid warning of ``inputs.input_warnings`` / ``inputs._off_grid`` as a sweep counts it
OFF_GRID = "input: switching time not a multiple of dt; RK4 loses accuracy in that step"

_FIELDS: dict[type, tuple[str, ...]] = {}


def _fast_replace(obj: Any, **changes: Any) -> Any:
    """``dataclasses.replace`` of a frozen dataclass without ``__post_init__`` (its fields
    copied, ``changes`` set; caches kept in ``__dict__`` are not carried over)."""
    import dataclasses

    cls = type(obj)
    names = _FIELDS.get(cls)
    if names is None:
        assert not hasattr(cls, "__post_init__"), cls
        names = _FIELDS[cls] = tuple(f.name for f in dataclasses.fields(cls))
    d = obj.__dict__
    new = object.__new__(cls)
    nd = d.copy() if len(d) == len(names) else {k: d[k] for k in names}
    nd.update(changes)
    object.__setattr__(new, "__dict__", nd)
    return new


def count_warnings(per_case: list[tuple[str, ...]]) -> list[str]:
    """The sweep's warnings: each case's own (a switching time off the grid counted by kind,
    not by its time), each counted once per case, in the order they first appear."""
    if not per_case:
        return []
    groups: dict[tuple[str, ...], int] = {}
    for w in per_case:                       # identical sets counted together, in order
        groups[w] = groups.get(w, 0) + 1
    out: dict[str, int] = {}
    for ws, k in groups.items():
        mine = {w.split(":")[0] + ": " + ("switching time not a multiple of dt; RK4 loses "
                                          "accuracy in that step" if "switching" in w
                                          else w.split(":", 1)[-1].strip())
                for w in ws}
        for w in sorted(mine):
            out[w] = out.get(w, 0) + k
    return [f"{w} ({n} of {len(per_case)} cases)" for w, n in out.items()]


def plan_batches(sweep: SweepDef, indices: list[int], batch_size: int, keep: bool = False,
                 keep_text: bool = False) -> tuple[list[str], list[AnyBatch]]:
    """``count_warnings`` and ``make_batches(plan_cases(...))`` of the cases ``indices``:
    what ``flexsim.sweep.execute`` runs.  A single-link sweep over ``input``'s numbers and
    link data without kept logs (``keep``) is stacked straight from the arrays
    (``_input_arrays``, an arm built per distinct link), no object per case; the batches are
    those ``make_batches`` makes of its cases, bit for bit."""
    with _gc_paused():
        return _plan_batches(list(indices), sweep, batch_size, keep, keep_text)


def _plan_batches(order: list[int], sweep: SweepDef, batch_size: int, keep: bool,
                  keep_text: bool) -> tuple[list[str], list[AnyBatch]]:
    plan = _fast_plan(sweep, order, keep_text)
    ins = None if plan is None else _input_arrays(plan, order, sweep, keep_text, at_once=not keep)
    if ins is not None and ins.kind == "single-link" and not keep:
        return _single_link_batches(plan, order, ins, batch_size)
    cases = None if ins is None else _input_cases(sweep, order, plan, keep_text, ins)
    if cases is not None:
        # the cases of one arm share its structure (``structure_key`` of its first case: the
        # arm, profile kind and grid), so it is taken once per arm, not per case
        key = [structure_key(Case(-1, s, ins.kind)) for s in ins.arms]
        groups: dict[tuple, list[Case]] = {}
        for a, c in zip(ins.arm.tolist(), cases):
            groups.setdefault(key[a], []).append(c)
        batches = [b for g in groups.values() for b in _split(g, batch_size, keep)]
    else:
        cases = _each_case(sweep, order, plan, keep_text)
        batches = make_batches(cases, batch_size, keep)
    return count_warnings([c.system.warnings for c in cases]), batches


def _single_link_batches(plan: _Fast, order: list[int], ins: _Inputs, batch_size: int,
                         ) -> tuple[list[str], list[AnyBatch]]:
    """``make_batches`` of the single-link cases of ``ins`` (one structure: the mode count,
    model flags, profile kind and grid are the first case's), stacked from the arrays."""
    # (a case that built its arm has its own input's warnings, the same count: ``count_warnings``)
    per_case = [tuple(ins.arms[a].warnings) if b and a < len(ins.arms) else
                (*ins.arm_warnings[a], OFF_GRID) if o else ins.arm_warnings[a]
                for a, b, o in zip(ins.arm.tolist(), ins.builds.tolist(),
                                   ins.off_grid.tolist())]
    n = len(order)
    ids = np.array(order)
    prof = one_input(plan.scenario.spec).profile
    if ins.link is not None:       # every arm's data in one model, one initial state
        n_arms = len(ins.arm_warnings)
        x0 = np.repeat(ins.arms[0].x0, n_arms, axis=0)
        length = ins.link.model.length
    else:
        x0 = np.concatenate([s.x0 for s in ins.arms])
        length = np.array([float(s.model.length[0]) for s in ins.arms])
    n_chunks = math.ceil(n / batch_size)
    size = math.ceil(n / n_chunks)
    s0 = ins.arms[0]
    out: list[AnyBatch] = []
    for j in range(0, n, size):
        sl = slice(j, min(j + size, n))
        arm = ins.arm[sl]
        if ins.link is None:
            model = _stack_models([ins.arms[a].model for a in arm.tolist()])
        else:           # one arm: leading size 1, as ``_stack_models`` gives its shared model
            model = model_rows(ins.link.model, arm[:1] if np.all(arm == arm[0]) else arm)
        out.append(Batch(
            case_ids=ids[sl].copy(),
            model=model,
            torque=Profile(prof, ins.A[sl].copy(), ins.T[sl].copy()), x0=x0[arm],
            dt=s0.dt, n_steps=s0.n_steps, record_every=s0.record_every,
            theta_final=ins.theta_final[sl].copy(), maneuver_time=ins.T[sl].copy(),
            length=length[arm]))
    return count_warnings(per_case), out


def _build_other(kind: str, sc: Scenario) -> Any:
    """The kind's build, with ``initial.equilibrium: static`` started as ``flexsim run``
    starts it (``flexsim.system._build``)."""
    from flexsim.system import _build, run_kind

    return _build(run_kind(sc), sc)[0]


#: where each kind of run keeps its integrated plant system (the one with ``scenario``)
_PLANT_FIELD = {"closed-loop": "system", "prescribed": "system"}


def _with_scenario(kind: str, system: Any, sc: Scenario) -> Any:
    """The same built system under another (equal) scenario object (its own name/text)."""
    name = _PLANT_FIELD.get(kind)
    if name is None:
        return replace(system, scenario=sc)
    return replace(system, **{name: replace(getattr(system, name), scenario=sc)})


def case_plant(case: Case) -> Any:
    """The integrated system of a case (the plant of a closed loop or a prescribed run)."""
    if hasattr(case.system, "plant_system"):   # a closed loop: its plant (exact or modal)
        return case.system.plant_system
    name = _PLANT_FIELD.get(case.kind)
    return case.system if name is None else getattr(case.system, name)


def _input_key(tq: Any) -> tuple:
    if isinstance(tq, Profile):
        return ("profile", tq.kind)
    if isinstance(tq, TableProfile):
        return ("table", tq.time.tobytes(), tq.torque.tobytes())
    return ("none",)


def _group_key(case: Case) -> tuple:
    """Closed loops and prescribed runs: cases that differ in the initial state only share one
    controller (or law) and so one batch of closed loops; a noisy closed loop runs alone (its
    seeded noise stream is drawn for the whole batch), and a reference that holds a coordinate
    at its initial angle (``null``) belongs to the controller."""
    from flexsim.drivers.closed_loop_chain import HoldReference

    spec = case_plant(case).scenario.spec
    cl = case.system
    # (law lqg: its estimator starts from the case's own initial state, so it runs alone too)
    alone = case.kind != "closed-loop" or cl.noisy or getattr(cl, "lqg", None) is not None
    holds = () if alone else tuple(float(r.start[0]) for r in cl.references
                                   if isinstance(r, HoldReference))
    exclude: dict = {"initial": True, "name": True, "description": True, "source": True}
    if not alone and gains_batch(cl):
        # the paper's law: cases that differ in its weights too share one batch, each with
        # its own gains along the batch axis (``flexsim.sweep.kernel._run_group``)
        exclude["controller"] = {"weights": True}
    return (case.kind, case.index if alone else (spec.model_dump_json(exclude=exclude), holds))


def gains_batch(cl: Any) -> bool:
    """Whether a closed loop's cases may differ in their controller weights within one batch:
    the pointwise-optimal law (Eq. 26) with its gains from the weights alone."""
    return getattr(cl, "po_gains", None) is not None and cl.user_law is None


def lanes_key(system: Any) -> tuple | None:
    """What the cases of a nonlinear-chain batch share where their arm is one planar link
    whose data the lanes take per case (``flexsim.model.single_link_lanes.shared_key`` of
    the arm and of its rigid arm: EI, mass, damping, payload, hub, friction and gravity may
    differ; the length, the modes and the field may not); None for other arms, which batch
    per arm."""
    nl, rigid = getattr(system, "nl", None), getattr(system, "rigid_nl", None)
    one = _arm_key(nl) if nl is not None else None
    two = _arm_key(rigid) if rigid is not None else None
    return None if one is None or two is None else (one, two)


def _arm_key(m: Any) -> tuple | None:
    """``single_link_lanes.shared_key`` of a planar link's arm, or None; kept on the arm (a
    sweep's cases of one arm ask for it once each)."""
    key = m.__dict__.get("_lanes_key", False)
    if key is False:
        from flexsim.model.chain_nl import _planar

        one = _planar(m)
        if one is not None:
            from flexsim.model.single_link_lanes import shared_key

            key = shared_key(*one)
        else:
            key = None
        object.__setattr__(m, "_lanes_key", key)     # frozen: a cache, not a field
    return key


def structure_key(case: Case | System) -> tuple:
    """Cases with equal keys are integrated together in one batch."""
    if not isinstance(case, Case):
        case = Case(-1, case)
    system = case.system
    if case.kind not in ("chain", "single-link"):
        return _group_key(case)
    if case.kind == "chain" and getattr(system, "nl", None) is not None:
        if system.scenario.spec.initial.equilibrium == "static":
            return ("chain-nl", case.index)
        # the nonlinear chain: cases of one arm, input kind and grid in one batch
        # (``flexsim.sweep.kernel._run_nl_batch``); of one planar link, cases whose arms
        # differ only in the data the lanes take per case (``lanes_key``) as well
        inputs = (tuple(_input_key(p) for p in system.torque.profiles), system.dt,
                  system.n_steps, system.record_every)
        lk = lanes_key(system)
        if lk is not None:
            return ("chain-nl-planar", lk, *inputs)
        return ("chain-nl", _build_key(system.scenario.spec), *inputs)
    if case.kind == "chain":
        m = system.model
        return ("chain", tuple((L.N_y, L.N_z) for L in m.links), m.base_rotation,
                bool(np.any(m.gravity)), bool(np.any(m.links[-1].J_payload)),
                tuple(_input_key(p) for p in system.torque.profiles), system.dt,
                system.n_steps, system.record_every)
    m = system.model
    return ("single-link", m.n_modes, m.stiffening, m.softening, _input_key(system.torque),
            system.dt, system.n_steps, system.record_every)


@dataclass(frozen=True)
class Batch:
    """A picklable unit of work: cases of one structure, as arrays along the batch axis."""

    case_ids: np.ndarray          # (B,) sweep case indices
    model: SingleLinkModel        # leading size 1 (shared link) or B
    torque: Profile | TableProfile | NoInput
    x0: np.ndarray                # (B, 2N+3)
    dt: float
    n_steps: int
    record_every: int
    theta_final: np.ndarray       # (B,) NaN where none
    maneuver_time: np.ndarray     # (B,) NaN where none
    length: np.ndarray            # (B,)
    systems: tuple[System, ...] | None = None   # only with --keep-histories
    #: the kept logs carry the monitors' report and labels (``flexsim run``'s); an estimate's
    #: variant (``flexsim.sweep.estimates``) needs its datasets only
    monitors: bool = True

    @property
    def size(self) -> int:
        return len(self.case_ids)


@dataclass(frozen=True)
class ChainBatch:
    """Chain cases of one structure stacked along the batch axis (per-case link integrals)."""

    case_ids: np.ndarray          # (B,)
    model: Any                    # flexsim.model.chain.ChainModel, leading size B
    rigid_model: Any              # the same arms without modes (for histories)
    torque: Any                   # JointInputs, each profile (B,)
    x0: np.ndarray                # (B, 2n+1)
    dt: float
    n_steps: int
    record_every: int
    theta_final: np.ndarray       # (B, p) target per actuated coordinate [rad], NaN: none
    maneuver_time: np.ndarray     # (B,) longest maneuver [s], NaN: none
    length: np.ndarray            # (B, l) link lengths [m]
    names: tuple[str, ...]        # coordinate names: psi?, theta1, theta2, ...
    systems: tuple[Any, ...] | None = None

    @property
    def size(self) -> int:
        return len(self.case_ids)


@dataclass(frozen=True)
class GroupBatch:
    """Closed-loop or prescribed cases run with their own driver (see ``_group_key``)."""

    case_ids: np.ndarray
    kind: str
    systems: tuple[Any, ...]
    keep: bool = False
    #: the summary columns of each case (False: only ``diverged``, an estimate's variant,
    #: whose log is what is read: ``flexsim.sweep.estimates``)
    metrics: bool = True

    @property
    def size(self) -> int:
        return len(self.case_ids)


AnyBatch = Batch | ChainBatch | GroupBatch


def _stack_models(models: list[SingleLinkModel]) -> SingleLinkModel:
    first = models[0]
    if all(m is first for m in models):
        return first
    kw = {}
    for name in ("length", "I1", "m", "k", "h", "f", "dphi0", "phi_tip", "G_tip", "S", "m_inv",
                 "g", "c"):
        kw[name] = np.concatenate([getattr(m, name) for m in models])
    return replace(first, **kw)


def _stack_profile(profiles: list[Any], B: int) -> Any:
    p0 = profiles[0]
    if isinstance(p0, Profile):
        return Profile(p0.kind, np.concatenate([p.A for p in profiles]),
                       np.concatenate([p.T for p in profiles]))
    if isinstance(p0, TableProfile):
        return TableProfile(p0.time, p0.torque, B)
    return NoInput(B)


def make_chain_batch(cases: list[Case], keep_histories: bool = False) -> ChainBatch:
    """Stack chain cases of one structure: ``chain_model`` over every case's link integrals."""
    from flexsim.build_chain import JointInputs
    from flexsim.model.chain import chain_model

    systems = [c.system for c in cases]
    s0 = systems[0]
    B = len(cases)
    m0 = s0.model
    grav = np.array([float(s.model.gravity[0]) for s in systems])
    if all(_same_arm(s, s0) for s in systems[1:]):      # one arm: leading size 1 (shared)
        model, rigid = m0, s0.rigid_model
    else:
        model = chain_model([list(s.integrals) for s in systems], m0.base_rotation, grav)
        rigid = chain_model([[_rigid_link(I) for I in s.integrals] for s in systems],
                            m0.base_rotation, grav) if keep_histories else None
    torque = JointInputs(tuple(_stack_profile([s.torque.profiles[i] for s in systems], B)
                               for i in range(len(s0.torque.profiles))))
    nan = float("nan")
    return ChainBatch(
        case_ids=np.array([c.index for c in cases]), model=model, rigid_model=rigid,
        torque=torque, x0=np.concatenate([s.x0 for s in systems]), dt=s0.dt,
        n_steps=s0.n_steps, record_every=s0.record_every,
        theta_final=np.array([[nan if v is None else v for v in s.theta_final]
                              for s in systems]).reshape(B, len(s0.joint_names)),
        maneuver_time=np.array([nan if s.maneuver_time is None else s.maneuver_time
                                for s in systems]),
        length=np.array([[float(L.L[0]) for L in s.model.links] for s in systems]),
        names=tuple(s0.joint_names), systems=tuple(systems) if keep_histories else None)


def _same_arm(a: Any, b: Any) -> bool:
    """Two chain systems with equal link integrals and gravity (one model serves both)."""
    import dataclasses

    if a.integrals is b.integrals:
        return True
    if float(a.model.gravity[0]) != float(b.model.gravity[0]):
        return False
    for Ia, Ib in zip(a.integrals, b.integrals):
        for f in dataclasses.fields(Ia):
            if not np.array_equal(getattr(Ia, f.name), getattr(Ib, f.name)):
                return False
    return True


def _rigid_link(I: Any) -> Any:
    """A link's integrals without its modes (the rigid arm of the histories)."""
    z = np.zeros(0)
    zz = np.zeros((0, 0))
    return replace(I, N_y=0, N_z=0, t=z, f=z, m=zz, e=zz, h=zz, k=zz, c=zz,
                   dirs=np.zeros((0, 3)), phi_B=z, phi_E=z, slope_B=z, slope_E=z, G_B=zz, G_E=zz)


def make_batch(cases: list[Case], keep_histories: bool = False) -> AnyBatch:
    """Stack cases of one structure into a batch."""
    kind = cases[0].kind
    if kind == "chain" and getattr(cases[0].system, "nl", None) is None:
        return make_chain_batch(cases, keep_histories)
    if kind != "single-link":   # closed loops, prescribed runs, the nonlinear chain
        return GroupBatch(np.array([c.index for c in cases]), kind,
                          tuple(c.system for c in cases), keep_histories)
    systems = [c.system for c in cases]
    s0 = systems[0]
    B = len(cases)
    nan = float("nan")
    return Batch(
        case_ids=np.array([c.index for c in cases]),
        model=_stack_models([s.model for s in systems]),
        torque=_stack_profile([s.torque for s in systems], B),
        x0=np.concatenate([s.x0 for s in systems]), dt=s0.dt, n_steps=s0.n_steps,
        record_every=s0.record_every,
        theta_final=np.array([nan if s.theta_final is None else s.theta_final for s in systems]),
        maneuver_time=np.array([nan if s.maneuver_time is None else s.maneuver_time
                                for s in systems]),
        length=np.array([float(s.model.length[0]) for s in systems]),
        systems=tuple(systems) if keep_histories else None)


def make_batches(cases: list[Case], batch_size: int, keep_histories: bool = False
                 ) -> list[AnyBatch]:
    """Group cases by structure, then split each group into batches of at most batch_size."""
    groups: dict[tuple, list[Case]] = {}
    for c in cases:
        groups.setdefault(structure_key(c), []).append(c)
    out = []
    for group in groups.values():
        out += _split(group, batch_size, keep_histories)
    return out


def _split(group: list[Case], batch_size: int, keep_histories: bool) -> list[AnyBatch]:
    """Cases of one structure in batches of at most ``batch_size``, of equal sizes in whole
    lane blocks (``lane_aligned``; the last batch takes the rest)."""
    n_chunks = math.ceil(len(group) / batch_size)
    size = lane_aligned(math.ceil(len(group) / n_chunks), batch_size)
    return [make_batch(group[j:j + size], keep_histories) for j in range(0, len(group), size)]
