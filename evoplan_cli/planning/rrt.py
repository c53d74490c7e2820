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

Fewer checks of a segment, the same answer (:class:`CertifiedMotionValidator`, about 7 x fewer collision
checks on paper-ur5 and the same paths to the bit): the segment's states are first checked at
anchors in a *certifying* scene, the planning scene with larger margins (2 cm against the
environment, less for pairs of bodies that are always close). An anchor free there has every pair
farther apart than the planning scene needs by that pair's extra margin; the pair lever arms
(:meth:`Scene.pair_lever_arms`) bound how much each pair's distance changes per state along the
segment, so the neighbouring states within that bound are free in the planning scene without a check.
Only the states of an anchor that is not free are checked one by one.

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
CLEARANCE_WINDOW = 256  # samples tried after each distance query
CLEARANCE_MIN_SKIP = 4  # at most this many samples proven free: check exactly for a while instead
CLEARANCE_EXACT_RUN = 32  # samples then checked one by one before the next distance query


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
    clearance: Scene | None = None,
) -> float | None:
    """The first path parameter s where the spline leaves the joint box or collides, else None.

    Every dense sample is checked on ``scene``'s meshes, except those that ``clearance`` (a scene whose
    bodies contain the meshes, e.g. their convex hulls, with the same pairs) proves free: from a sample
    q_i with pair distances d, a later sample q_j is free when ``pair_lever_arms() . |q_j - q_i|`` stays
    below d - ``CLEARANCE_TOLERANCE_M`` for every pair. Skipping only proven-free samples, the result
    is that of checking every sample.
    """
    s, q = dense_samples(path, scene.geometry_lever_arms(), step_m)
    outside = np.any((q < lower) | (q > upper), axis=1)
    if clearance is None:
        for si, qi, out in zip(s, q, outside):
            if out or not scene.is_valid(qi):
                return float(si)
        return None
    arms = clearance.pair_lever_arms()
    i, exact_until = 0, 0
    while i < len(s):
        if outside[i]:
            return float(s[i])
        if i >= exact_until:
            margin = clearance.pair_distances(q[i]) - CLEARANCE_TOLERANCE_M
            if margin.min() > 0.0:  # q[i] is free; so is every following sample within the margins
                free = np.all(np.abs(q[i + 1 : i + 1 + CLEARANCE_WINDOW] - q[i]) @ arms.T < margin, axis=1)
                stop = i + 1 + (len(free) if free.all() else int(np.argmin(free)))
                if np.any(outside[i + 1 : stop]):
                    return float(s[i + 1 + int(np.argmax(outside[i + 1 : stop]))])
                if stop - i <= CLEARANCE_MIN_SKIP:  # close to contact: check one by one for a while
                    exact_until = stop + CLEARANCE_EXACT_RUN
                i = stop
                continue
            exact_until = i + CLEARANCE_EXACT_RUN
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
    clearance: Scene | None = None,
) -> tuple[JointPath | None, float | None]:
    """The spline through the collision-free ``polyline`` (K, nq), re-checked every ``step_m`` of
    robot motion and refined where it leaves free space: (path, None), or (None, last bad s).
    ``clearance``: see :func:`first_invalid`."""
    for _ in range(MAX_REFINEMENTS + 1):
        path = JointPath(polyline)
        s_bad = first_invalid(scene, path, step_m, lower, upper, clearance)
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
    collision-free in ``scene``; counts every check it makes (``checks``), the planner's budget.

    :meth:`motion_valid` is the planner's motion check: every state of a straight segment at OMPL's
    resolution valid, the same answer as OMPL's ``DiscreteMotionValidator`` (which checks the same
    states), with fewer collision checks through ``certifying`` (see :class:`CertifiedMotionValidator`).
    """

    def __init__(
        self,
        scene: Scene,
        certifying: Scene | None,
        space: JointSubspace,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> None:
        self.is_valid, self.certifying = scene.is_valid, certifying
        self.offset, self.basis_t, self.m = space.offset, space.basis.T, space.dimension
        self.lower, self.upper = lower, upper
        if certifying is not None:  # per pair: the change of distance an anchor free in ``certifying`` allows
            self.spare_m = certifying.pair_margins_m - scene.pair_margins_m - CLEARANCE_TOLERANCE_M
            self.pair_arms = certifying.pair_lever_arms() @ np.abs(space.basis)  # (pairs, m) m/rad, on z
        self.checks = 0

    def joints(self, z: np.ndarray) -> np.ndarray:
        """q (K, nq) of coordinates z (K, m), a row at a time (the same bits whatever K)."""
        q = np.broadcast_to(self.offset, (len(z), len(self.offset))).copy()
        for k in range(self.m):
            q += z[:, k : k + 1] * self.basis_t[k]
        return q

    def inside(self, q: np.ndarray) -> np.ndarray:
        return np.all((q >= self.lower) & (q <= self.upper), axis=-1)

    def valid(self, state: ob.State) -> bool:
        """OMPL's state validity checker (called ~10^3 times a query)."""
        self.checks += 1
        q = self.joints(np.array([state[0 : self.m]]))[0]
        return bool(self.inside(q)) and self.is_valid(q)

    def certified_radius(self, dz: np.ndarray) -> int:
        """How many states of step ``dz`` (m,) away from an anchor free in the certifying scene are proven
        free in the planning scene: no pair's distance changes more than its spare margin."""
        change = self.pair_arms @ dz  # (pairs,) m per state
        moving = change > 0
        if not moving.any():
            return 1 << 30
        return int(np.floor(np.min(self.spare_m[moving] / change[moving])))

    def motion_valid(self, z1: np.ndarray, z2: np.ndarray, n: int) -> bool:
        """Whether z1 + (z2 - z1) k / n is valid for k = 1 .. n (z1 valid, as OMPL assumes).

        The end state first (as OMPL). Then the certifying scene at anchors 2 r + 1 states apart, where r
        states of motion (lever-arm bound) stay within ``certified_m``: an anchor free there proves its r
        neighbours on each side free in the planning scene; the states of an anchor that is not free
        are checked one by one.
        """
        z = z1 + (z2 - z1) * (np.arange(n + 1) / n)[:, None]  # OMPL's interpolation, z1 + (z2 - z1) t
        z[n] = z2  # OMPL checks the end state itself
        q = self.joints(z)
        if not self.inside(q[1:]).all():
            return False
        self.checks += 1
        if not self.is_valid(q[n]):
            return False
        r = self.certified_radius(np.abs(z2 - z1) / n) if self.certifying is not None else 0
        if r < 1:
            for i in bisection_order(n):
                self.checks += 1
                if not self.is_valid(q[i]):
                    return False
            return True
        anchors = np.arange(1 + r, n + r, 2 * r + 1).clip(max=n - 1)
        for a in anchors[np.array(bisection_order(len(anchors) + 1), dtype=int) - 1]:
            self.checks += 1
            if self.certifying.is_valid(q[a]):
                continue
            for i in range(max(a - r, 1), min(a + r, n - 1) + 1):
                self.checks += 1
                if not self.is_valid(q[i]):
                    return False
        return True


class CertifiedMotionValidator(ob.MotionValidator):
    """OMPL's motion check through :meth:`StateChecker.motion_valid`, on OMPL's segment count.

    The certifying scene is the planning scene grown by ``certified_m`` more: a state free there has
    every pair at least that much farther apart than the planning scene needs (robot pairs twice as
    much, as both bodies move), so every state within ``certified_m`` of robot-point motion of it is
    free in the planning scene (less :data:`CLEARANCE_TOLERANCE_M` for coal's accuracy).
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
    certifying: Scene | None = None,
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
    if certifying is not None:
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
    clearance: Scene | None = None,
    certifying: Scene | None = None,
) -> GeometricPlan:
    """Plan from ``start`` to ``goal`` (rad) inside [lower, upper] in ``planning_scene`` (conservative,
    grown by half of ``config.max_motion_step_m``), among the configurations of ``space`` (default
    all; start and goal must lie in it); the spline is verified densely in ``scene`` (skipping the
    samples that ``clearance`` proves free, :func:`first_invalid`). ``certifying``: the planning scene
    grown further, for fewer checks of straight motions (:class:`CertifiedMotionValidator`; the same
    plans as without it)."""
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
    path, s_bad = verified_spline(scene, polyline, config.verify_step_m, lower, upper, clearance)
    if path is None:
        reason = f"spline leaves free space at s = {s_bad:.3f} rad after {MAX_REFINEMENTS} refinements"
        return GeometricPlan("failed", reason, config.planner, solve.time_s, state_checks=solve.checks)
    return GeometricPlan("success", "", config.planner, solve.time_s, path, solve.checks)
