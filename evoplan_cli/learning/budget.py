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
3. Observation (:data:`plan_names`): the paper's 24 sensor features, then the identified mass (kg), the
   peak |F_x|, |F_y| the sensor measured during the last segment and the peak the plan predicted for
   it (N; their ratio is the cup's overshoot), and two blocks of one value per action: the time cost
   of segment k under each budget, (tau_k - tau_k^original) / T_original, and its predicted peak shear
   on the identified load, N.

The true payload and the plant's parameters never enter: only the transfer, the arm's kinematics, the
limit and the measured readings do.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from evoplan_cli.baselines.compliant_oracle import CupModel, Modes
from evoplan_cli.baselines.identify import identify_at_rest
from evoplan_cli.cell import Cell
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


def plan_names(actions: ActionSpace) -> tuple[str, ...]:
    """Names of the observation of ``shear-budget``: the 24 sensor features, the scalars, the blocks."""
    percents = [actions.percent(a) for a in range(len(actions))]
    return (
        *FEATURE_NAMES,
        *PLAN_SCALARS,
        *(f"budget_time_cost_at_{c}" for c in percents),
        *(f"budget_plan_shear_at_{c}_n" for c in percents),
    )


def observation_layout(method: str, plan_preview: bool, actions: ActionSpace) -> tuple[tuple[str, ...], int]:
    """The observation's feature names of a learned ``method`` and its blocks of one value per action."""
    if method == "shear-budget":
        return plan_names(actions), PLAN_BLOCKS
    return feature_names(plan_preview, actions), PREVIEW_BLOCKS if plan_preview else 0


@dataclass(frozen=True)
class Shaping:
    """How ``shear-budget`` shapes its motion (``train.shaper``): ``kind`` none, zv, zvd (tuned at the nominal
    cup's lateral mode for the identified mass) or range (ZV shapers at both ends and the geometric middle of
    ``stiffness_range``, factors on the nominal stiffness, convolved); ``cup``: the nominal cup (the recipe's FMU parameters)."""

    kind: str
    cup: CupModel | None
    stiffness_range: tuple[float, float] = (0.3, 3.0)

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
        """For ``model.pt``: the kind, the nominal cup's values (or None) and the stiffness range."""
        cup = None if self.cup is None else {f.name: getattr(self.cup, f.name) for f in fields(self.cup)}
        return {"kind": self.kind, "cup": cup, "stiffness_range": list(self.stiffness_range)}

    @classmethod
    def from_dict(cls, values: dict) -> "Shaping":
        cup = None if values["cup"] is None else CupModel(**values["cup"])
        low, high = values["stiffness_range"]
        return cls(str(values["kind"]), cup, (float(low), float(high)))

    @classmethod
    def of(cls, cell: Cell) -> "Shaping":
        """The shaping a recipe's ``train.shaper`` asks for, with the nominal cup of its ``plant``."""
        train = cell.recipe.train
        if train.shaper == "none":
            return NO_SHAPING
        return cls(train.shaper, cell.cup_model(cell.recipe.plant), tuple(train.shaper_stiffness_range))


NO_SHAPING = Shaping("none", None)


class ShearBudgetPlan:
    """Timing source and preview of one ``shear-budget`` episode on ``transfer`` (module docstring).

    ``kinematics``: the arm model (forward kinematics only); ``limit_n``: the violation limit the
    budget fractions are of, N; ``planned_segment_times`` (K-1,) s: the original timing's segments.
    """

    def __init__(
        self,
        transfer: Transfer,
        kinematics: Plant,
        limit_n: float,
        actions: ActionSpace,
        planned_segment_times: np.ndarray,
        shaping: Shaping = NO_SHAPING,
    ) -> None:
        self.transfer, self.kinematics, self.limit_n = transfer, kinematics, float(limit_n)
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
        self._planned_peak = 0.0  # predicted peak of the segment being executed, N
        self._last = (0.0, 0.0)  # (measured, planned) peak shear of the last executed segment, N
        self._options: tuple[int, float, dict[float, Segment]] | None = None  # (k, sdot, segment per fraction)

    def sense(self, readings: TickReadings) -> None:
        """The rest readings (first call: identify the load), then each executed segment's."""
        if self.retimer is None:
            self.identified = identify_at_rest(
                self.kinematics, self.transfer.q_start, readings.measured_force, readings.measured_torque
            )
            grid = path_grid(self.transfer.path, self.transfer.grid_per_segment)
            self.shear = ShearConstraint.on_grid(self.kinematics, grid, self.kinematics.payload_body(self.identified))
            self.retimer = BudgetRetimer(self.transfer, self.shear, self.limit_n)
            shaper = self.shaping.shaper(self.identified.mass_kg)
            if shaper is not None:
                body = self.kinematics.payload_body(self.identified)
                fine = ShearProfile.on_path(self.kinematics, self.transfer.path, body, SHAPED_CHECK_PER_SEGMENT)
                self.shaped = ShapedBudget(self.retimer, shaper, fine)
                self._state = self.shaped.start()
            return
        measured = float(np.abs(readings.measured_force[:, :2]).max()) if len(readings.force) else 0.0
        self._last = (measured, self._planned_peak)

    def _options_at(self, k: int, sdot: float) -> dict[float, Segment]:
        """Segment k from ``sdot`` under every budget (cached for the current waypoint)."""
        if self.retimer is None:
            raise RuntimeError("ShearBudgetPlan: sense() the rest readings before the first segment")
        if self._options is None or self._options[:2] != (k, sdot):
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
        return np.array([self.identified.mass_kg, *self._last, *cost, *peaks])

    def advance(self, k: int, sdot: float, scale: float) -> float:
        """The path velocity at waypoint k+1 after segment k under budget fraction ``scale``, rad/s."""
        if self.shaped is not None:
            return float(self._shaped_step(k, float(scale)).piece.sdot_grid[-1])
        return self._segment(k, float(sdot), float(scale)).sdot_end
