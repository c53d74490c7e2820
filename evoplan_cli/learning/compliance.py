"""The stiffness test of ``shear-budget`` (``train.stiffness_test``): does the F/T reading follow the rigid
prediction, or does the cup ring?

During the first segment the plan knows the motion it commanded and the load it identified at rest, so
it predicts the lateral force a rigid strut would show at every tick: F = a(s) sddot + b(s) sdot^2 + c(s)
(:class:`~evoplan_cli.timing.shear.ShearProfile`). On a rigid strut the reading is that prediction
through the sensor's first-order low-pass plus white noise; on a compliant cup the object lags the
mount and rings at the cup's lateral mode (about 10-35 Hz over 0.3-3 x the nominal stiffness), which
the prediction does not contain. The test statistic is the residual reading - low-passed prediction,
averaged over :data:`SMOOTHING_TICKS` (white noise shrinks by sqrt of that, the cup's slow mode hardly),
as an RMS over both lateral axes, over the same average of the noise alone: the noise's standard
deviation measured at rest, over sqrt(:data:`SMOOTHING_TICKS`). The sensor's cutoff is not known to the
controller: the residual is the smallest over :data:`SENSOR_CUTOFFS_HZ`. A ratio near 1 is a stiff strut.

The verdict is "stiff" only where the test has the power to see the stiffest, best-damped cup of the
training range (3 x stiffness, 2 x damping, 0.4 N noise, measured on the meander: ratio >= 1.39 from
2.5 kg, against 1.02-1.08 on the rigid strut): an identified mass of at least :data:`MIN_MASS_KG` and a
ratio of at most :data:`MAX_RESIDUAL_RATIO`. Below that mass the limit is not what slows the motion.
"""

from __future__ import annotations

import numpy as np

from evoplan_cli.simulation.sensors import LowPass

SMOOTHING_TICKS = 10  # moving average of the residual, ticks
SENSOR_CUTOFFS_HZ = (50.0, 75.0, 100.0, 150.0, 200.0)  # candidate F/T low-pass cutoffs (and none)
MAX_RESIDUAL_RATIO = 1.25  # a residual at most this many times the noise's is a stiff strut
MIN_MASS_KG = 2.5  # below it the test cannot tell a stiff cup from the rigid strut


def _smoothed_rms(values: np.ndarray) -> float:
    """RMS over every channel of the moving average of (n, c) ``values`` over :data:`SMOOTHING_TICKS`."""
    n = len(values) - SMOOTHING_TICKS + 1
    if n < 1:
        return float("inf")
    total = np.cumsum(np.vstack([np.zeros((1, values.shape[1])), values]), axis=0)
    average = (total[SMOOTHING_TICKS:] - total[:n]) / SMOOTHING_TICKS
    return float(np.sqrt(np.mean(average**2)))


def noise_floor(rest_force: np.ndarray) -> float:
    """The statistic's value for noise alone, N: the (n, 2) lateral readings at rest (constant true force)
    give the noise's standard deviation, over sqrt(:data:`SMOOTHING_TICKS`)."""
    rest = np.asarray(rest_force, dtype=float)
    return float(np.sqrt(np.mean((rest - rest.mean(axis=0)) ** 2)) / np.sqrt(SMOOTHING_TICKS))


def residual_ratio(measured: np.ndarray, predicted: np.ndarray, rest_force: np.ndarray, dt: float) -> float:
    """The test statistic (module docstring) of one segment: ``measured`` and ``predicted`` (n, 2) lateral
    forces at its ticks (N, sensor frame; the sensor settled on ``predicted[0]`` at the segment's start),
    ``rest_force`` (m, 2) the readings at rest, ``dt`` the tick (s). inf where it cannot be evaluated (fewer
    ticks than :data:`SMOOTHING_TICKS`, no noise at rest)."""
    measured, predicted = np.asarray(measured, dtype=float), np.asarray(predicted, dtype=float)
    floor = noise_floor(rest_force)
    if floor <= 0.0:
        return float("inf")
    candidates = [predicted]
    for cutoff in SENSOR_CUTOFFS_HZ:
        sensor = LowPass(cutoff, dt, channels=predicted.shape[1])
        sensor.reset(predicted[0])
        candidates.append(sensor(predicted))
    return min(_smoothed_rms(measured - lagged) for lagged in candidates) / floor


def is_stiff(ratio: float, identified_mass_kg: float) -> bool:
    """The verdict: a stiff strut where the test has the power to tell (module docstring)."""
    return identified_mass_kg >= MIN_MASS_KG and ratio <= MAX_RESIDUAL_RATIO
