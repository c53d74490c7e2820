"""Joint-space RRT through OMPL (paper III-C), and the dense check of the spline that is executed.

One query: start and goal configurations -> OMPL planner (RRTConnect by default) in the planning
scene -> shortcut simplification -> interpolation to a waypoint count ->
:class:`~evoplan_cli.timing.path.JointPath` (C2 cubic spline through the waypoints) -> dense re-check
of that spline against the exact meshes. Where the spline cuts a corner of the polyline into an
obstacle, the polyline is subdivided there and the spline rebuilt.

Motion validity. :meth:`Scene.geometry_lever_arms` bounds how far any robot or payload point moves
for a joint step, ``|dp| <= arms . |dq| <= ||arms|| ||dq||``. OMPL checks straight segments at a
joint-space resolution (L2) of ``max_motion_step_m / ||arms||``, so no point moves more than
``max_motion_step_m`` (default 5 mm) between checks, and the planning scene (convex hulls of the
links, see :class:`~evoplan_cli.planning.scene.Workcell`) is grown by half of that: the whole
segment between two checked states is then collision-free for the exact meshes too.

Fewer checks of a segment, the same answer (:class:`CertifiedMotionValidator`; on paper-ur5 about a
seventh of the collision checks and the same paths to the bit): the segment's states are first checked
at anchors in a *certifying* scene, the planning scene with larger margins (2 cm against the
environment, less for pairs of bodies that are always close). An anchor free there has every pair
farther apart than the planning scene needs by that pair's extra margin; the pair lever arms
(:meth:`Scene.pair_lever_arms`) bound how much each pair's distance changes per state along the
segment, so the neighbouring states within that bound are free in the planning scene without a check.
Around an anchor that is not free, a second certifying scene (5 mm) does the same on closer anchors;
what neither proves free is checked state by state.

Level tool (``planning.tool_orientation: level``): the query runs on the coordinates z of the
level-tool set q = offset + B z (:mod:`~evoplan_cli.planning.level`), with the lever arms |B|^T arms
per coordinate; every polyline and spline it gives keeps the tool level.

Simplification: ``reduceVertices`` then ``ropeShortcutPath`` (both deterministic given OMPL's seed);
on this cell they give paths as short as ``SimpleSetup.simplifySolution`` at about a third of its
collision checks.

Determinism: OMPL's global seed is reset before each query, and a query stops at a budget of state
checks (``planning.max_checks``, every collision check the planner makes counted) rather than at a time: the same
recipe and seed give the same path, or the same failure, on any machine and under any load, for the
single-threaded planners (RRTConnect, RRT, and RRTstar, InformedRRTstar, which optimise until the
budget stops them); PRM and PRMstar grow their roadmap in a thread of their own, so theirs still
depends on the machine's timing. The wall-clock limit ``planning.time_limit_s`` stays only as a
generous safety net for a stalled machine; a query it stops says so in its reason. All OMPL objects
stay local to a query: nanobind reports objects still alive at interpreter exit as leaks, and its
switch to silence that (``nb::set_leak_warnings``) is not exposed by the ``ompl`` module.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from evoplan_cli.planning.level import JointSubspace
from evoplan_cli.planning.scene import Scene
from evoplan_cli.recipe import PlanningSection
from evoplan_cli.timing.path import JointPath

ou.setLogLevel(ou.LOG_NONE)

MAX_REFINEMENTS = 8
CLEARANCE_TOLERANCE_M = 1e-4  # distances below this count as contact (coal's distance accuracy is far finer)
CLEARANCE_WINDOW = 64  # samples tried after each sample proven free by a certifying scene
CLEARANCE_EXACT_RUN = 16  # samples checked one by one after one that no certifying scene proves free
BOX_SLACK_RAD = 1e-9  # ends of a segment this far inside the joint box: every interpolated state is inside too


@dataclass(frozen=True)
class GeometricPlan:
    """Result of one query. On failure ``reason`` says why and ``path`` is None."""

    status: str  # "success" or "failed"
    reason: str
    planner: str
    solve_time_s: float
    path: JointPath | None = None  # the verified spline; its waypoints (K, nq) rad
    state_checks: int = 0  # the planner's state-validity checks until it stopped (``planning.max_checks`` at most)


@dataclass(frozen=True)
class SolveStats:
    """What the planner spent on one query: wall time (s) and state-validity checks."""

    time_s: float
    checks: int


def dense_samples(path: JointPath, lever_arms: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Path parameters s (K,) and configurations q (K, nq) such that no robot point moves more than
    ``step_m`` (m) between neighbours, by the lever-arm bound on each chord."""
    n = int(np.ceil(path.length * np.linalg.norm(lever_arms) / step_m)) + 2
    while True:
        s = np.linspace(0.0, path.length, n)
        q = path.evaluate(s)[0]
        largest = float(np.max(np.abs(np.diff(q, axis=0)) @ lever_arms))
        if largest <= step_m:
            return s, q
        n = int(np.ceil(n * 1.2 * largest / step_m))


def first_invalid(
    scene: Scene,
    path: JointPath,
    step_m: float,
    lower: np.ndarray,
    upper: np.ndarray,
    certifying: Sequence[Scene] = (),
) -> float | None:
    """The first path parameter s where the spline leaves the joint box or collides, else None.

    Every dense sample is checked on ``scene``'s meshes, except those that ``certifying`` proves free:
    scenes whose bodies contain the meshes (their convex hulls) with the same pairs and larger margins,
    tried coarsest first. A sample q_i free in one of them has every pair farther apart than its margin
    there, so a later sample q_j is free when ``pair_lever_arms() . |q_j - q_i|`` stays below that margin
    (less ``CLEARANCE_TOLERANCE_M``) for every pair. Skipping only proven-free samples, the result is that
    of checking every sample.
    """
    s, q = dense_samples(path, scene.geometry_lever_arms(), step_m)
    outside = np.any((q < lower) | (q > upper), axis=1)
    if not certifying:
        for si, qi, out in zip(s, q, outside):
            if out or not scene.is_valid(qi):
                return float(si)
        return None
    arms = certifying[0].pair_lever_arms()
    levels = [
        (level.is_valid, level.pair_margins_m - scene.pair_margins_m - CLEARANCE_TOLERANCE_M) for level in certifying
    ]
    i, exact_until = 0, 0
    while i < len(s):
        if outside[i]:
            return float(s[i])
        if i >= exact_until:
            for is_valid, margin in levels:
                if is_valid(q[i]):  # q[i] is free; so is every following sample within the margins
                    free = np.all(np.abs(q[i + 1 : i + 1 + CLEARANCE_WINDOW] - q[i]) @ arms.T < margin, axis=1)
                    stop = i + 1 + (len(free) if free.all() else int(np.argmin(free)))
                    if np.any(outside[i + 1 : stop]):
                        return float(s[i + 1 + int(np.argmax(outside[i + 1 : stop]))])
                    i = stop
                    break
            else:  # close to contact: check one by one for a while
                exact_until = i + CLEARANCE_EXACT_RUN
            if i >= exact_until:
                continue
        if not scene.is_valid(q[i]):
            return float(s[i])
        i += 1
    return None


def subdivide_around(waypoints: np.ndarray, knots: np.ndarray, s: float) -> np.ndarray:
    """Insert the midpoints of the three polyline segments around parameter s (they lie on the
    collision-free polyline, so the spline through them hugs it more closely there)."""
    k = int(np.clip(np.searchsorted(knots, s) - 1, 0, len(waypoints) - 2))
    segments = range(max(k - 1, 0), min(k + 2, len(waypoints) - 1))
    midpoints = {j: 0.5 * (waypoints[j] + waypoints[j + 1]) for j in segments}
    rows = []
    for j, w in enumerate(waypoints):
        rows.append(w)
        if j in midpoints:
            rows.append(midpoints[j])
    return np.array(rows)


def verified_spline(
    scene: Scene,
    polyline: np.ndarray,
    step_m: float,
    lower: np.ndarray,
    upper: np.ndarray,
    certifying: Sequence[Scene] = (),
) -> tuple[JointPath | None, float | None]:
    """The spline through the collision-free ``polyline`` (K, nq), re-checked every ``step_m`` of
    robot motion and refined where it leaves free space: (path, None), or (None, last bad s).
    ``certifying``: see :func:`first_invalid`."""
    for _ in range(MAX_REFINEMENTS + 1):
        path = JointPath(polyline)
        s_bad = first_invalid(scene, path, step_m, lower, upper, certifying)
        if s_bad is None:
            return path, None
        polyline = subdivide_around(polyline, path.knots, s_bad)
    return None, s_bad


def _space(lower: np.ndarray, upper: np.ndarray) -> ob.RealVectorStateSpace:
    space = ob.RealVectorStateSpace(len(lower))
    bounds = ob.RealVectorBounds(len(lower))
    for i, (lo, hi) in enumerate(zip(lower, upper)):
        bounds.setLow(i, float(lo))
        bounds.setHigh(i, float(hi))
    space.setBounds(bounds)
    return space


def _state(space: ob.RealVectorStateSpace, q: np.ndarray) -> ob.State:
    state = space.allocState()
    for i, value in enumerate(q):
        state[i] = float(value)
    return state


@lru_cache(maxsize=4096)
def bisection_order(n: int) -> tuple[int, ...]:
    """Indices 1 .. n - 1 in the order OMPL's ``DiscreteMotionValidator`` checks a segment of n intervals:
    the middle first, then the middles of the halves, breadth first."""
    order, queue = [], deque([(1, n - 1)] if n >= 2 else [])
    while queue:
        first, last = queue.popleft()
        mid = (first + last) // 2
        order.append(mid)
        if first < mid:
            queue.append((first, mid - 1))
        if last > mid:
            queue.append((mid + 1, last))
    return tuple(order)


class StateChecker:
    """State validity of the planner's coordinates z (``space``): inside the joint box [lower, upper] and
    collision-free in ``scene``; counts every collision check it makes (``checks``, the planner's budget).

    :meth:`motion_valid` is the planner's motion check: whether every state of a straight segment at
    OMPL's resolution is valid, the answer of OMPL's ``DiscreteMotionValidator`` (which checks the same
    states), with fewer collision checks through the ``certifying`` scenes, coarsest first (see
    :class:`CertifiedMotionValidator`).
    """

    def __init__(
        self,
        scene: Scene,
        certifying: Sequence[Scene],
        space: JointSubspace,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> None:
        self.is_valid, self.certifying = scene.is_valid, [level.is_valid for level in certifying]
        self.offset, self.basis_t, self.m = space.offset, space.basis.T, space.dimension
        self.lower, self.upper = lower, upper
        # per level and pair: the change of distance a state free in that scene allows (m)
        self.spare_m = np.array(
            [level.pair_margins_m - scene.pair_margins_m - CLEARANCE_TOLERANCE_M for level in certifying]
        )
        self.pair_arms = scene.pair_lever_arms() @ np.abs(space.basis)  # (pairs, m) m/rad, on z
        self.checks = 0

    def joints(self, z: np.ndarray) -> np.ndarray:
        """q (K, nq) of coordinates z (K, m), a row at a time (the same bits whatever K)."""
        q = self.offset + z[:, :1] * self.basis_t[0]
        for k in range(1, self.m):
            q += z[:, k : k + 1] * self.basis_t[k]
        return q

    def inside(self, q: np.ndarray) -> np.ndarray:
        return np.all((q >= self.lower) & (q <= self.upper), axis=-1)

    def valid(self, state: ob.State) -> bool:
        """OMPL's state validity checker (called ~10^3 times a query)."""
        self.checks += 1
        q = self.joints(np.array([state[0 : self.m]]))[0]
        return bool(self.inside(q)) and self.is_valid(q)

    def certified_radii(self, dz: np.ndarray) -> list[int]:
        """Per certifying scene: how many states of step ``dz`` (m,) rad away from a state free there are
        proven free in the planning scene (no pair's distance changes more than its spare margin)."""
        change = self.pair_arms @ dz  # (pairs,) m per state
        moving = change > 0
        if not moving.any():
            return [1 << 30] * len(self.certifying)
        return [int(np.floor(np.min(spare[moving] / change[moving]))) for spare in self.spare_m]

    def motion_valid(self, z1: np.ndarray, z2: np.ndarray, n: int) -> bool:
        """Whether z1 + (z2 - z1) k / n is valid for k = 1 .. n (z1 valid, as OMPL assumes).

        The end state first (as OMPL), then the joint box (:meth:`segment_inside`), then the states
        1 .. n - 1 by :meth:`range_valid`; without certifying scenes, every state in OMPL's order.
        """
        dz = z2 - z1

        def states(k: np.ndarray) -> np.ndarray:  # OMPL's interpolation, z1 + (z2 - z1) t, t = k / n
            return self.joints(z1 + dz * (k / n)[:, None])

        q1, q2 = self.joints(np.array([z1, z2]))  # OMPL checks the end state itself, not z1 + (z2 - z1) 1
        self.checks += 1
        if not (self.inside(q2) and self.is_valid(q2)) or not self.segment_inside(q1, q2, n, states):
            return False
        radii = self.certified_radii(np.abs(dz) / n)
        if not self.certifying or radii[0] < 1:
            return self.all_valid(states(np.array(bisection_order(n), dtype=int)))
        return self.range_valid(1, n - 1, 0, radii, states)

    def all_valid(self, q: np.ndarray) -> bool:
        """Every state of q (K, nq) free in the planning scene, checked in order until one is not."""
        for qi in q:
            self.checks += 1
            if not self.is_valid(qi):
                return False
        return True

    def range_valid(self, lo: int, hi: int, level: int, radii: list[int], states: Callable) -> bool:
        """States lo .. hi of a segment free in the planning scene, by the certifying scene ``level`` at
        anchors 2 r + 1 states apart (r = ``radii[level]``): an anchor free there proves its r neighbours on
        each side free; an anchor that is not is checked in the planning scene (most such anchors lie
        in an obstacle) and, once every anchor is, its neighbours by the next finer level, or one by one."""
        if lo > hi:
            return True
        r = radii[level] if level < len(radii) else 0
        if r < 1:
            return self.all_valid(states(np.arange(lo, hi + 1)))
        anchors = np.arange(lo + r, hi + r + 1, 2 * r + 1).clip(max=hi)
        anchors = anchors[np.array(bisection_order(len(anchors) + 1), dtype=int) - 1]
        uncertified = []
        for a, qa in zip(anchors, states(anchors)):
            self.checks += 1
            if self.certifying[level](qa):
                continue
            self.checks += 1
            if not self.is_valid(qa):
                return False
            uncertified.append(a)
        return all(
            self.range_valid(max(a - r, lo), a - 1, level + 1, radii, states)
            and self.range_valid(a + 1, min(a + r, hi), level + 1, radii, states)
            for a in uncertified
        )

    def segment_inside(self, q1: np.ndarray, q2: np.ndarray, n: int, states: Callable) -> bool:
        """Every state 1 .. n - 1 of the segment q1 -> q2 inside the joint box: the box is convex, so
        when both ends are inside by more than :data:`BOX_SLACK_RAD` (far above the interpolation's
        rounding) so is every state; otherwise each state of ``states`` is tested."""
        if min((np.minimum(q1, q2) - self.lower).min(), (self.upper - np.maximum(q1, q2)).min()) > BOX_SLACK_RAD:
            return True
        return bool(self.inside(states(np.arange(1, n))).all())


class CertifiedMotionValidator(ob.MotionValidator):
    """OMPL's motion check through :meth:`StateChecker.motion_valid`, on OMPL's segment count.

    A certifying scene is the planning scene with larger pair margins: a state free there has every pair
    farther apart than the planning scene needs by at least the difference (less
    :data:`CLEARANCE_TOLERANCE_M` for coal's accuracy), and the pair lever arms bound how much each pair's
    distance changes per state of the segment, so the states within that many steps are free in the
    planning scene too.
    """

    def __init__(self, info: ob.SpaceInformation, space: ob.RealVectorStateSpace, checker: StateChecker) -> None:
        super().__init__(info)
        self.space, self.checker = space, checker

    def checkMotion(self, s1: ob.State, s2: ob.State) -> bool:
        m = self.checker.m
        n = self.space.validSegmentCount(s1, s2)
        return self.checker.motion_valid(np.array(s1[0:m]), np.array(s2[0:m]), n)


def solve_polyline(
    planning_scene: Scene,
    start: np.ndarray,
    goal: np.ndarray,
    config: PlanningSection,
    lower: np.ndarray,
    upper: np.ndarray,
    seed: int,
    space: JointSubspace,
    certifying: Sequence[Scene] = (),
) -> tuple[np.ndarray | None, SolveStats, str]:
    """OMPL query in the planning scene, on the coordinates of ``space``: the simplified,
    interpolated polyline (K, nq) or None, the solver's time and checks and, for None, the reason (which
    condition stopped the planner: ``config.max_checks`` state checks or the ``config.time_limit_s``
    wall-clock safety net, and OMPL's status)."""
    ou.RNG.setSeed(int(seed) + 1)  # OMPL seeds must be > 0
    m = space.dimension
    arms = space.lever_arms(planning_scene.geometry_lever_arms())
    ompl_space = _space(*space.bounds(lower, upper))
    setup = og.SimpleSetup(ompl_space)

    checker = StateChecker(planning_scene, certifying, space, lower, upper)
    setup.setStateValidityChecker(checker.valid)
    info = setup.getSpaceInformation()
    resolution = config.max_motion_step_m / np.linalg.norm(arms)  # coordinate step (L2) per check
    info.setStateValidityCheckingResolution(resolution / ompl_space.getMaximumExtent())  # OMPL: fraction of the extent
    if certifying:
        info.setMotionValidator(CertifiedMotionValidator(info, ompl_space, checker))
    setup.setStartAndGoalStates(
        _state(ompl_space, space.coordinates(start)), _state(ompl_space, space.coordinates(goal))
    )
    setup.setPlanner(getattr(og, config.planner)(info))
    budget = ob.PlannerTerminationCondition(lambda: checker.checks >= config.max_checks)
    safety_net = ob.timedPlannerTerminationCondition(config.time_limit_s)
    status = setup.solve(ob.plannerOrTerminationCondition(budget, safety_net))
    checks = checker.checks
    solve = SolveStats(setup.getLastPlanComputationTime(), checks)
    if not setup.haveExactSolutionPath():
        if checks >= config.max_checks:
            return None, solve, f"no path within {config.max_checks} state checks ({status.asString().lower()})"
        stop = f"the {config.time_limit_s:g} s wall-clock safety net" if safety_net() else "the planner"
        return None, solve, f"no path: stopped by {stop} after {checks} state checks ({status.asString().lower()})"
    path = setup.getSolutionPath()
    simplifier = setup.getPathSimplifier()
    simplifier.reduceVertices(path)
    simplifier.ropeShortcutPath(path)
    path.interpolate(config.n_waypoints)
    polyline = np.array([path.getState(i)[0:m] for i in range(path.getStateCount())])
    return space.joints(polyline), solve, ""


def plan_joint_path(
    scene: Scene,
    planning_scene: Scene,
    start: np.ndarray,
    goal: np.ndarray,
    config: PlanningSection,
    lower: np.ndarray,
    upper: np.ndarray,
    seed: int,
    space: JointSubspace | None = None,
    certifying: Sequence[Scene] = (),
) -> GeometricPlan:
    """Plan from ``start`` to ``goal`` (rad) inside [lower, upper] in ``planning_scene`` (conservative,
    grown by half of ``config.max_motion_step_m``), among the configurations of ``space`` (default
    all; start and goal must lie in it); the spline is verified densely in ``scene`` (skipping the
    samples that the certifying scenes and the planning scene prove free, :func:`first_invalid`).
    ``certifying``: the planning scene with larger margins, coarsest first, for fewer checks of straight
    motions (:class:`CertifiedMotionValidator`) and of the spline; the same plans as without them."""
    for name, q in (("start", start), ("goal", goal)):
        if np.any(q < lower) or np.any(q > upper):
            return GeometricPlan("failed", f"{name} configuration outside the planning box", config.planner, 0.0)
        if not planning_scene.is_valid(q):
            pairs = ", ".join(f"{a} / {b}" for a, b in planning_scene.colliding_pairs(q)[:3])
            return GeometricPlan("failed", f"{name} configuration in collision ({pairs})", config.planner, 0.0)
    space = space if space is not None else JointSubspace.full(len(start))
    polyline, solve, reason = solve_polyline(planning_scene, start, goal, config, lower, upper, seed, space, certifying)
    if polyline is None:
        return GeometricPlan("failed", reason, config.planner, solve.time_s, state_checks=solve.checks)
    levels = [*certifying, planning_scene] if certifying else []
    path, s_bad = verified_spline(scene, polyline, config.verify_step_m, lower, upper, levels)
    if path is None:
        reason = f"spline leaves free space at s = {s_bad:.3f} rad after {MAX_REFINEMENTS} refinements"
        return GeometricPlan("failed", reason, config.planner, solve.time_s, state_checks=solve.checks)
    return GeometricPlan("success", "", config.planner, solve.time_s, path, solve.checks)
