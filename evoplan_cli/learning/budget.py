"""The timing and observation of the learned method ``shear-budget`` (``train.method: shear-budget``).

One :class:`ShearBudgetPlan` per episode. It is the executor's timing source and the observation's
preview at once, and it reads only what the controller may read:

1. At rest (:meth:`ShearBudgetPlan.sense` with the settle readings) it identifies the load from the
   measured F/T readings (mass and lateral centre of mass, :func:`~evoplan_cli.baselines.identify.identify_at_rest`,
   the identification of ``identify-oracle``) and builds the transfer's
   :class:`~evoplan_cli.timing.budget.BudgetRetimer` for that identified rigid load.
2. At waypoint k the policy picks a budget fraction f (action a: ``actions.scale(a)``, e.g. 1.0 ... 0.55
   of the violation limit); segment k -> k+1 is then the time-optimal retiming under the joint limits
   and |F_x|, |F_y| <= f x limit on the identified load, carried over from the current path velocity
   and stoppable for the rest of the path. On a compliant cup the policy learns the margin the cup's
   overshoot needs; a budget in newtons of the identified load reaches every (transfer, mass) the
   oracle can make safe (unlike an acceleration scale).
   With ``train.shaper`` (:class:`Shaping`) the retimed motion passes through an input shaper tuned at
   the lateral mode of the nominal cup (the recipe's FMU parameters, not the plant's true ones) for the
   identified mass (:class:`~evoplan_cli.timing.budget.ShapedBudget`): the cup is barely excited, so a
   budget near 1 holds on the compliant cup too, and the policy learns the residual margin for the
   stiffness it is not told. The shaped motion is re-timed against its own rigid shear on the identified
   load, so a budget holds on the rigid strut too.
   With ``train.stiffness_test`` the first segment's readings are compared with the rigid prediction
   (:mod:`~evoplan_cli.learning.compliance`); where they show a stiff strut, the rest of the path is
   timed unshaped at the full budget, whatever the action (the identify-then-optimise motion, safe on a
   rigid strut: a compliant cup's margin is what the smaller budgets and the shaper are for).
3. Observation (:data:`plan_names`): the paper's 24 sensor features, then the identified mass (kg), the
   peak |F_x|, |F_y| the sensor measured during the last segment and the peak the plan predicted for
   it (N; their ratio is the cup's overshoot), and two blocks of one value per action: the time cost
   of segment k under each budget, (tau_k - tau_k^original) / T_original, and its predicted peak shear
   on the identified load, N; with ``train.stiffness_test`` the verdict after the scalars, 1 for a stiff
   strut (every action then times the same full-budget segment).

The true payload and the plant's parameters never enter: only the transfer, the arm's kinematics, the
limit and the measured readings do.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from evoplan_cli.baselines.compliant_oracle import CupModel, Modes
from evoplan_cli.baselines.identify import identify_at_rest
from evoplan_cli.cell import Cell
from evoplan_cli.learning.compliance import is_stiff, residual_ratio
from evoplan_cli.learning.preview import PREVIEW_BLOCKS, feature_names
from evoplan_cli.plant import FEATURE_NAMES, Payload, Plant
from evoplan_cli.simulation.plant_interface import TickReadings
from evoplan_cli.timing.actions import ActionSpace
from evoplan_cli.timing.budget import BudgetRetimer, ShapedBudget, ShapedState, ShapedStep
from evoplan_cli.timing.parameterize import Trajectory, path_grid
from evoplan_cli.timing.retime import Segment
from evoplan_cli.timing.shaping import Shaper, range_shaper, zv_shaper
from evoplan_cli.timing.shear import ShearConstraint, ShearProfile
from evoplan_cli.timing.transfer import Transfer

MIN_SHAPED_MASS_KG = 0.1  # below it the shaper is tuned for this mass (a light object barely loads the cup)
RANGE_SHAPERS = 3  # ZV shapers of ``range``: both ends and the middle (geometric) of the stiffness range
PLAN_BLOCKS = 2  # blocks of one value per action: time cost, predicted peak shear
SHAPED_CHECK_PER_SEGMENT = 200  # grid intervals per segment of the shaped motion's rigid-shear check
PLAN_SCALARS = ("identified_mass_kg", "last_segment_measured_peak_n", "last_segment_planned_peak_n")
STIFF_NAME = "strut_stiff"  # the stiffness test's verdict (train.stiffness_test)


def plan_names(actions: ActionSpace, stiffness_test: bool = False) -> tuple[str, ...]:
    """Names of the observation of ``shear-budget``: the 24 sensor features, the scalars (with the stiffness
    test's verdict), the blocks."""
    percents = [actions.percent(a) for a in range(len(actions))]
    return (
        *FEATURE_NAMES,
        *PLAN_SCALARS,
        *((STIFF_NAME,) if stiffness_test else ()),
        *(f"budget_time_cost_at_{c}" for c in percents),
        *(f"budget_plan_shear_at_{c}_n" for c in percents),
    )


def observation_layout(
    method: str, plan_preview: bool, actions: ActionSpace, stiffness_test: bool = False
) -> tuple[tuple[str, ...], int]:
    """The observation's feature names of a learned ``method`` and its blocks of one value per action."""
    if method == "shear-budget":
        return plan_names(actions, stiffness_test), PLAN_BLOCKS
    return feature_names(plan_preview, actions), PREVIEW_BLOCKS if plan_preview else 0


@dataclass(frozen=True)
class Shaping:
    """How ``shear-budget`` shapes its motion (``train.shaper``): ``kind`` none, zv, zvd (tuned at the nominal
    cup's lateral mode for the identified mass) or range (ZV shapers at both ends and the geometric middle of
    ``stiffness_range``, factors on the nominal stiffness, convolved); ``cup``: the nominal cup (the recipe's
    FMU parameters); ``stiffness_test``: drop the shaper where the first segment shows a stiff strut."""

    kind: str
    cup: CupModel | None
    stiffness_range: tuple[float, float] = (0.3, 3.0)
    stiffness_test: bool = False

    def shaper(self, mass_kg: float) -> Shaper | None:
        """The shaper for an identified mass (kg), None for ``none``."""
        if self.kind == "none":
            return None
        if self.cup is None:
            raise ValueError("shaping needs the nominal cup")
        modes = Modes.of(self.cup, max(mass_kg, MIN_SHAPED_MASS_KG))
        omega, zeta = modes.omega[0], modes.zeta[0]
        if self.kind == "zv":
            return zv_shaper(omega, zeta)
        if self.kind == "zvd":
            return zv_shaper(omega, zeta, 1)
        low, high = (omega * np.sqrt(f) for f in self.stiffness_range)
        return range_shaper(float(low), float(high), zeta, RANGE_SHAPERS)

    def to_dict(self) -> dict:
        """For ``model.pt``: the kind, the nominal cup's values (or None), the stiffness range and test."""
        cup = None if self.cup is None else {f.name: getattr(self.cup, f.name) for f in fields(self.cup)}
        range_ = list(self.stiffness_range)
        return {"kind": self.kind, "cup": cup, "stiffness_range": range_, "stiffness_test": self.stiffness_test}

    @classmethod
    def from_dict(cls, values: dict) -> "Shaping":
        """From ``model.pt`` (a model saved before the stiffness test has none)."""
        cup = None if values["cup"] is None else CupModel(**values["cup"])
        low, high = values["stiffness_range"]
        return cls(str(values["kind"]), cup, (float(low), float(high)), bool(values.get("stiffness_test", False)))

    @classmethod
    def of(cls, cell: Cell) -> "Shaping":
        """The shaping a recipe's ``train.shaper`` asks for, with the nominal cup of its ``plant``."""
        train = cell.recipe.train
        if train.shaper == "none":
            return NO_SHAPING
        cup, stiffness_range = cell.cup_model(cell.recipe.plant), tuple(train.shaper_stiffness_range)
        return cls(train.shaper, cup, stiffness_range, train.stiffness_test)


NO_SHAPING = Shaping("none", None)


class ShearBudgetPlan:
    """Timing source and preview of one ``shear-budget`` episode on ``transfer`` (module docstring).

    ``kinematics``: the arm model (forward kinematics only); ``limit_n``: the violation limit the
    budget fractions are of, N; ``planned_segment_times`` (K-1,) s: the original timing's segments;
    ``dt``: the control tick, s (the stiffness test's sensor model).
    """

    def __init__(
        self,
        transfer: Transfer,
        kinematics: Plant,
        limit_n: float,
        actions: ActionSpace,
        planned_segment_times: np.ndarray,
        shaping: Shaping = NO_SHAPING,
        *,
        dt: float,
    ) -> None:
        self.transfer, self.kinematics, self.limit_n, self.dt = transfer, kinematics, float(limit_n), float(dt)
        self.shaping = shaping
        self.shaped: ShapedBudget | None = None
        self._state: ShapedState | None = None  # the shaped motion at the next knot
        self._shaped_options: tuple[int, dict[float, ShapedStep]] | None = None
        self.fractions = tuple(float(f) for f in actions.scales)
        self.planned_segment_times = np.asarray(planned_segment_times, dtype=float)
        self.planned_time = float(self.planned_segment_times.sum())
        self.n_segments = len(self.planned_segment_times)
        self.identified: Payload | None = None
        self.retimer: BudgetRetimer | None = None
        self.shear: ShearConstraint | None = None
        self.fine: ShearProfile | None = None  # the identified load's shear on a fine grid
        self._rest_force: np.ndarray | None = None  # (n, 2) lateral readings at rest, N
        self.stiff_ratio: float | None = None  # the stiffness test's statistic after segment 0
        self.stiff = False  # the verdict: from waypoint 1 the full budget, unshaped
        self._planned_peak = 0.0  # predicted peak of the segment being executed, N
        self._last = (0.0, 0.0)  # (measured, planned) peak shear of the last executed segment, N
        self._options: tuple[int, float, dict[float, Segment]] | None = None  # (k, sdot, segment per fraction)

    def sense(self, readings: TickReadings, s: np.ndarray, sdot: np.ndarray, sddot: np.ndarray) -> None:
        """The rest readings (first call: identify the load), then each executed segment's with its ticks'
        commanded path state (s rad, sdot rad/s, sddot rad/s^2)."""
        if self.retimer is None:
            self._identify(readings)
            return
        measured = float(np.abs(readings.measured_force[:, :2]).max()) if len(readings.force) else 0.0
        self._last = (measured, self._planned_peak)
        if self.shaping.stiffness_test and self.shaped is not None and self.stiff_ratio is None:
            self._test_stiffness(readings, s, sdot, sddot)

    def _identify(self, rest: TickReadings) -> None:
        """Identify the load at rest and build the transfer's retimer (and shaped motion) for it."""
        self.identified = identify_at_rest(
            self.kinematics, self.transfer.q_start, rest.measured_force, rest.measured_torque
        )
        self._rest_force = rest.measured_force[:, :2]
        grid = path_grid(self.transfer.path, self.transfer.grid_per_segment)
        body = self.kinematics.payload_body(self.identified)
        self.shear = ShearConstraint.on_grid(self.kinematics, grid, body)
        self.retimer = BudgetRetimer(self.transfer, self.shear, self.limit_n)
        shaper = self.shaping.shaper(self.identified.mass_kg)
        if shaper is not None:
            self.fine = ShearProfile.on_path(self.kinematics, self.transfer.path, body, SHAPED_CHECK_PER_SEGMENT)
            self.shaped = ShapedBudget(self.retimer, shaper, self.fine)
            self._state = self.shaped.start()

    def _test_stiffness(self, readings: TickReadings, s: np.ndarray, sdot: np.ndarray, sddot: np.ndarray) -> None:
        """After segment 0: the stiffness test; where it shows a stiff strut and the shaped motion's state at
        waypoint 1 is one the unshaped full budget can still stop from, the rest is timed unshaped."""
        assert self.fine is not None and self.identified is not None and self._state is not None
        a, b, c = self.fine.coefficients(s)
        predicted = a * sddot[:, None] + b * (sdot**2)[:, None] + c
        self.stiff_ratio = residual_ratio(readings.measured_force[:, :2], predicted, self._rest_force, self.dt)
        if not is_stiff(self.stiff_ratio, self.identified.mass_kg):
            return
        unshaped = BudgetRetimer(self.transfer, self.shear, self.limit_n)
        if self._state.x > unshaped.controllable(1.0)[unshaped.grid.knot_index[1]]:
            return
        self.stiff, self.shaped, self.retimer, self._options = True, None, unshaped, None

    def findings(self) -> dict:
        """What the plan found, for the evaluation's row: the identified mass, kg, and the stiffness test's
        verdict (where the test ran)."""
        found = {} if self.identified is None else {"identified_mass_kg": self.identified.mass_kg}
        return found | ({"stiff_strut": self.stiff} if self.stiff_ratio is not None else {})

    def _options_at(self, k: int, sdot: float) -> dict[float, Segment]:
        """Segment k from ``sdot`` under every budget (cached for the current waypoint)."""
        if self.retimer is None:
            raise RuntimeError("ShearBudgetPlan: sense() the rest readings before the first segment")
        if self._options is None or self._options[:2] != (k, sdot):
            if self.stiff:  # every action times the full budget
                full = self.retimer.segment(k, sdot, 1.0)
                self._options = (k, sdot, dict.fromkeys(self.fractions, full))
            else:
                self._options = (k, sdot, {f: self.retimer.segment(k, sdot, f) for f in self.fractions})
        return self._options[2]

    def _shaped_at(self, k: int) -> dict[float, ShapedStep]:
        """Shaped segment k under every budget, from the shaped motion's state at knot k (cached for k)."""
        assert self.shaped is not None and self._state is not None
        if self._shaped_options is None or self._shaped_options[0] != k:
            if self._state.k != k:
                raise RuntimeError(f"ShearBudgetPlan: the shaped motion is at knot {self._state.k}, not {k}")
            self._shaped_options = (k, {f: self.shaped.step(self._state, f) for f in self.fractions})
        return self._shaped_options[1]

    def _shaped_step(self, k: int, fraction: float) -> ShapedStep:
        options = self._shaped_at(k)
        if fraction in options:
            return options[fraction]
        assert self.shaped is not None and self._state is not None
        return self.shaped.step(self._state, fraction)

    def _segment(self, k: int, sdot: float, fraction: float) -> Segment:
        options = self._options_at(k, sdot) if fraction in self.fractions else {}
        if fraction in options:
            return options[fraction]
        assert self.retimer is not None
        return self.retimer.segment(k, sdot, fraction)

    def segment(self, k: int, sdot_k: float, scale: float) -> Segment:
        """The executor's segment k from ``sdot_k`` (rad/s) under the budget fraction ``scale``."""
        if self.shaped is not None:
            step = self._shaped_step(k, float(scale))
            self._state, self._planned_peak = step.after, step.planned_peak_n
            return step.piece
        piece = self._segment(k, float(sdot_k), float(scale))
        assert self.shear is not None
        self._planned_peak = self.shear.segment_peak(piece)
        return piece

    def features(self, k: int, sdot: float, rest_force: np.ndarray) -> np.ndarray:
        """The values after the 24 sensor features at waypoint k from path velocity ``sdot`` (rad/s);
        ``rest_force`` is not used (the load was identified from every rest reading)."""
        assert self.identified is not None and self.shear is not None
        if self.shaped is not None:
            steps = [self._shaped_at(k)[f] for f in self.fractions]
            pieces: list[Trajectory] = [step.piece for step in steps]
            peaks = [step.planned_peak_n for step in steps]
        else:
            options = self._options_at(k, float(sdot))
            pieces = [options[f] for f in self.fractions]
            peaks = [self.shear.segment_peak(p) for p in pieces]
        cost = [(p.duration - self.planned_segment_times[k]) / self.planned_time for p in pieces]
        verdict = [float(self.stiff)] if self.shaping.stiffness_test else []
        return np.array([self.identified.mass_kg, *self._last, *verdict, *cost, *peaks])

    def advance(self, k: int, sdot: float, scale: float) -> float:
        """The path velocity at waypoint k+1 after segment k under budget fraction ``scale``, rad/s."""
        if self.shaped is not None:
            return float(self._shaped_step(k, float(scale)).piece.sdot_grid[-1])
        return self._segment(k, float(sdot), float(scale)).sdot_end
