"""Execution of a timed trajectory on a plant at the control rate (1 kHz by default).

The motion is streamed one path segment at a time (paper Fig. 4): at each waypoint k the controller
reads the 24 sensor features and picks the acceleration scale of segment k -> k+1; the timing source
(the windowed retimer, or a fixed trajectory for the baselines) returns that segment; its ticks are
interpolated, optionally passed through a joint servo model, and evaluated by the plant (without a servo,
a plant with ``step_on_path`` gets the ticks' path states and returns their joint states too: the rigid
plant evaluates the whole segment from per-path series, see :mod:`~evoplan_cli.simulation.path_wrench`). Events: a
segment *violates* when |F_x| or |F_y| of the physical strut force exceeds ``violation_n``; the object
*drops* at the first tick beyond ``drop_n`` (or when the plant reports it detached) and the run ends there.

Before the motion the arm rests ``settle_s`` at the start: those readings give the observation at
waypoint 0 and the static wrench used for payload identification; they are not part of the transfer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from evoplan_cli.plant import Payload
from evoplan_cli.recipe import ExecutionSection, LimitsSection, ServoSection
from evoplan_cli.simulation.observation import sensor_features
from evoplan_cli.simulation.plant_interface import StrutPlant, TickReadings
from evoplan_cli.simulation.servo import ServoState
from evoplan_cli.timing.parameterize import Trajectory
from evoplan_cli.timing.retime import Retimer


@dataclass(frozen=True)
class ExecutionSettings:
    """How the executor runs a transfer: the recipe's ``execution`` and ``limits`` sections (their
    defaults are the only ones), built with :meth:`from_sections`."""

    rate_hz: float  # control rate
    violation_n: float  # |F_x| or |F_y| above this is a violation (paper: +-15 N)
    drop_n: float  # above this the object falls (paper: -25 N)
    settle_s: float  # rest before the motion: static readings for observation 0 / identification
    feature_mask: tuple[str, ...]  # feature groups zeroed in the policy's observation (e.g. ("accel",))
    servo: ServoSection | None  # None: ideal tracking

    @classmethod
    def from_sections(
        cls, execution: ExecutionSection = ExecutionSection(), limits: LimitsSection = LimitsSection()
    ) -> "ExecutionSettings":
        return cls(
            rate_hz=execution.rate_hz,
            violation_n=limits.violation_n,
            drop_n=limits.drop_n,
            settle_s=execution.settle_s,
            feature_mask=tuple(execution.feature_mask),
            servo=execution.servo,
        )

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz


class TimingSource(Protocol):
    """The motion's timing, one path segment at a time (time of each piece starts at 0)."""

    n_segments: int

    def segment(self, k: int, sdot_k: float, scale: float) -> Trajectory: ...


@runtime_checkable
class SensingTiming(Protocol):
    """A timing source that also reads the sensors (e.g. the shear-budget plan identifies the load at
    rest): ``sense`` is called with the rest readings before the first segment, then with each
    executed segment's readings, each with the commanded path state of its ticks (s rad, sdot rad/s,
    sddot rad/s^2; at rest s = 0 and both rates 0)."""

    n_segments: int

    def segment(self, k: int, sdot_k: float, scale: float) -> Trajectory: ...

    def sense(self, readings: TickReadings, s: np.ndarray, sdot: np.ndarray, sddot: np.ndarray) -> None: ...


class FixedTiming:
    """A precomputed trajectory cut at the path knots; the controller's scale is ignored."""

    def __init__(self, trajectory: Trajectory) -> None:
        self.trajectory = trajectory
        self._knots = trajectory.knot_index
        self.n_segments = len(self._knots) - 1

    def segment(self, k: int, sdot_k: float, scale: float) -> Trajectory:
        return self.trajectory.piece(int(self._knots[k]), int(self._knots[k + 1]))


class RetimedTiming:
    """The windowed retimer: segment k re-timed from the current path velocity at the chosen scale."""

    def __init__(self, retimer: Retimer) -> None:
        self.retimer = retimer
        self.n_segments = retimer.n_segments

    def segment(self, k: int, sdot_k: float, scale: float) -> Trajectory:
        return self.retimer.segment(k, sdot_k, scale)


#: A controller maps (waypoint index, the 24 unmasked sensor features there) to the acceleration scale of the next segment.
Controller = Callable[[int, np.ndarray], float]


def full_speed(k: int, observation: np.ndarray) -> float:
    return 1.0


@dataclass
class Episode:
    """One executed transfer. Tick arrays are (n, ...) at the control rate from t = 0 (motion start)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    readings: TickReadings
    observations: np.ndarray  # (K_decided, 24) unmasked sensor features at each waypoint where a scale was chosen
    scales: np.ndarray  # (K_decided,) acceleration scale applied to segment k
    segment_violated: np.ndarray  # (K_decided,) bool
    waypoint_times: np.ndarray  # (K_decided,) s, time each decision was taken
    dropped: bool
    rest_readings: TickReadings  # the settle period before the motion
    rest_q: np.ndarray
    extra: dict = field(default_factory=dict)

    @property
    def executed_time_s(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    @property
    def peak_shear(self) -> np.ndarray:
        """(2,) peak |F_x|, |F_y| in N over the run."""
        return np.abs(self.readings.force[:, :2]).max(axis=0) if len(self.t) else np.zeros(2)

    @property
    def violations(self) -> int:
        return int(self.segment_violated.sum())


@dataclass(frozen=True)
class Outcome:
    """What a run comes to without its ticks (:meth:`Execution.outcome`): per decision whether the segment
    violated and when it was taken (s), whether the object dropped, the executed time (s, the last tick's)
    and the peak |F_x|, |F_y| (2,) N over the run."""

    segment_violated: np.ndarray
    waypoint_times: np.ndarray
    dropped: bool
    executed_time_s: float
    peak_shear: np.ndarray


def _concat(parts: list[TickReadings]) -> TickReadings:
    return TickReadings(*(np.concatenate([getattr(p, f) for p in parts]) for f in TickReadings.__dataclass_fields__))


def _slice(readings: TickReadings, stop: int) -> TickReadings:
    return TickReadings(*(getattr(readings, f)[:stop] for f in TickReadings.__dataclass_fields__))


def rest_readings(
    plant: StrutPlant,
    payload: Payload,
    q_start: np.ndarray,
    settings: ExecutionSettings,
    seed: int,
    last_only: bool = False,
) -> TickReadings:
    """Reset the plant and read it while the arm rests ``settings.settle_s`` at ``q_start``; ``last_only``:
    only the last of those ticks where the plant offers ``rest_last`` (its sensors advanced as over all)."""
    plant.reset(payload, q_start, seed)
    n_rest = max(1, int(round(settings.settle_s / settings.dt)))
    rest_last = getattr(plant, "rest_last", None) if last_only else None
    if rest_last is not None:
        return rest_last(np.asarray(q_start, dtype=float), n_rest)
    rest_q = np.repeat(np.asarray(q_start, dtype=float)[None], n_rest, axis=0)
    zero = np.zeros_like(rest_q)
    return plant.step(rest_q, zero, zero)


class Execution:
    """One transfer in progress, advanced one waypoint at a time (what a learning environment steps).

    After construction the arm has rested at ``q_start``; ``observation`` is the 24 unmasked sensor features
    (:func:`~evoplan_cli.simulation.observation.sensor_features`) at the current waypoint ``k``.
    ``step(scale)`` runs segment k -> k+1 at that acceleration scale and returns whether it violated
    the force limit; ``done`` is set at the last waypoint or on a drop.

    ``keep_ticks=False`` (a learning environment): no ticks are kept, so there is :meth:`outcome` but no
    :meth:`episode`, and a plant with ``last_on_path`` reads only each segment's last tick (the violation
    and drop checks still see every tick's force); the observations are the same.
    """

    def __init__(
        self,
        timing: TimingSource,
        plant: StrutPlant,
        payload: Payload,
        q_start: np.ndarray,
        settings: ExecutionSettings,
        seed: int = 0,
        keep_ticks: bool = True,
    ) -> None:
        self.timing, self.plant, self.settings, self.keep_ticks = timing, plant, settings, keep_ticks
        self._sensing = timing if isinstance(timing, SensingTiming) else None
        self._last_only = not keep_ticks and self._sensing is None  # a sensing timing reads every tick
        self.rest = rest_readings(plant, payload, q_start, settings, seed, self._last_only)
        self.rest_q = np.repeat(np.asarray(q_start, dtype=float)[None], len(self.rest.force), axis=0)
        self.servo = ServoState(settings.servo, q_start, settings.dt) if settings.servo is not None else None
        self.k, self.dropped = 0, False
        self._tick, self._t_knot, self._sdot = 0, 0.0, 0.0
        self._peak, self._t_last = np.zeros(2), 0.0  # peak |F_x|, |F_y| (N) and the last tick's time (s) so far
        self._parts: list[TickReadings] = []
        self._states: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []  # t, q, qd, qdd
        self._decisions: list[tuple[np.ndarray, float, bool, float]] = []  # observation, scale, violated, time
        self.observation = sensor_features(self.rest, self.rest_q, np.zeros_like(self.rest_q))
        if self._sensing is not None:
            rest = np.zeros(len(self.rest.force))
            self._sensing.sense(self.rest, rest, rest, rest)

    @property
    def done(self) -> bool:
        return self.dropped or self.k >= self.timing.n_segments

    @property
    def time_s(self) -> float:
        """Time of the current waypoint k from the motion start (where segment k starts), s."""
        return self._t_knot

    def step(self, scale: float) -> bool:
        """Execute segment k at acceleration ``scale``; True if its strut shear exceeded the violation limit."""
        settings, dt = self.settings, self.settings.dt
        piece = self.timing.segment(self.k, self._sdot, float(scale))
        last = self.k == self.timing.n_segments - 1
        t_end = self._t_knot + piece.duration
        n_end = int(np.ceil(t_end / dt - 1e-9)) + (1 if last else 0)  # the last segment includes its end
        t = np.arange(self._tick, max(n_end, self._tick)) * dt
        s, sdot, sddot = piece.path_state(t - self._t_knot)
        on_path = getattr(self.plant, "step_on_path", None) if self.servo is None else None
        last_on_path = getattr(self.plant, "last_on_path", None) if self._last_only and on_path is not None else None
        lean = last_on_path(piece.path, s, sdot, sddot, settings.drop_n) if last_on_path and len(t) else None
        if lean is not None:  # no tick beyond the drop limit: the last tick's readings only
            lateral, (readings, q, qd, qdd) = lean
            shear, fallen = np.abs(lateral).max(axis=1), np.zeros(len(t), dtype=bool)
        else:
            if on_path is not None and len(t):
                readings, q, qd, qdd = on_path(piece.path, s, sdot, sddot)
            else:
                q, qd, qdd = piece.joint_state(s, sdot, sddot)
                if self.servo is not None:
                    q, qd, qdd = self.servo.track(q, qd, qdd)
                    if last:
                        q, qd, qdd, t = self._settle(q, qd, qdd, t)
                readings = self.plant.step(q, qd, qdd) if len(t) else _slice(self.rest, 0)
            lateral = readings.force[:, :2]
            shear = np.abs(lateral).max(axis=1)
            fallen = (shear > settings.drop_n) | ~readings.attached
        violated = bool(np.any(shear > settings.violation_n))
        self._decisions.append((self.observation, float(scale), violated, self._t_knot))
        if np.any(fallen):
            stop = int(np.argmax(fallen)) + 1
            readings, t, q, qd, qdd = _slice(readings, stop), t[:stop], q[:stop], qd[:stop], qdd[:stop]
            lateral = lateral[:stop]
            self.dropped = True
        if len(t):
            self._peak = np.maximum(self._peak, np.abs(lateral).max(axis=0))
            self._t_last = float(t[-1])
        if self.keep_ticks:
            self._parts.append(readings)
            self._states.append((t, q, qd, qdd))
        if self._sensing is not None:
            n = len(readings.force)
            pad = max(0, n - len(s))  # the servo's settling ticks after the last segment: at rest at its end
            s_n, sdot_n, sddot_n = (
                np.pad(s, (0, pad), mode="edge")[:n],
                np.pad(sdot, (0, pad))[:n],
                np.pad(sddot, (0, pad))[:n],
            )
            self._sensing.sense(readings, s_n, sdot_n, sddot_n)
        if len(t):
            self.observation = sensor_features(readings, q, qd)
        self.k += 1
        self._tick, self._t_knot, self._sdot = n_end, t_end, float(piece.sdot_grid[-1])
        return violated

    def _settle(self, q, qd, qdd, t):
        """After the last segment the servo catches up with the stopped reference: those ticks count."""
        q2, qd2, qdd2 = self.servo.settle()
        t2 = t[-1] + self.settings.dt * np.arange(1, len(q2) + 1) if len(t) else np.zeros(0)
        return np.vstack([q, q2]), np.vstack([qd, qd2]), np.vstack([qdd, qdd2]), np.concatenate([t, t2])

    def outcome(self) -> Outcome:
        """The run so far without its ticks."""
        violated = [decision[2] for decision in self._decisions]
        return Outcome(
            segment_violated=np.array(violated, dtype=bool),
            waypoint_times=np.array([decision[3] for decision in self._decisions], dtype=float),
            dropped=self.dropped,
            executed_time_s=self._t_last,
            peak_shear=self._peak.copy(),
        )

    def episode(self) -> Episode:
        """The run so far with its ticks (``keep_ticks`` runs only)."""
        if not self.keep_ticks:
            raise ValueError("this run keeps no ticks: use outcome()")
        t, q, qd, qdd = (np.concatenate(parts) for parts in zip(*self._states))
        obs, scales, violated, times = zip(*self._decisions)
        return Episode(
            t=t,
            q=q,
            qd=qd,
            qdd=qdd,
            readings=_concat(self._parts),
            observations=np.array(obs),
            scales=np.array(scales),
            segment_violated=np.array(violated),
            waypoint_times=np.array(times),
            dropped=self.dropped,
            rest_readings=self.rest,
            rest_q=self.rest_q,
        )


def execute(
    timing: TimingSource,
    plant: StrutPlant,
    payload: Payload,
    q_start: np.ndarray,
    settings: ExecutionSettings,
    controller: Controller = full_speed,
    seed: int = 0,
) -> Episode:
    """Run the motion from rest at ``q_start`` (rad) with ``payload``; ``controller`` picks each segment's scale."""
    run = Execution(timing, plant, payload, q_start, settings, seed)
    while not run.done:
        run.step(controller(run.k, run.observation))
    return run.episode()
