"""`oracle-compliant`: the time-optimal timing along a path for a known payload on the compliant cup.

The FMU plant (``fmus/suction_gripper``) carries the object on spring-dampers: in the sensor frame the
object's centre is displaced by d and loads the sensor with F_o = K d + C d', where

    m d'' + C d' + K d = F_r(t),        K = diag(k_lat, k_lat, k_ax),  C = diag(c_lat, c_lat, c_ax),

and F_r = -m (s + dw x c + w x (w x c)) is the force the object would exert if it were rigid: with
the mount motion linear in sddot and sdot^2 along the path, F_r = a sddot + b sdot^2 + c
(:func:`~evoplan_cli.timing.shear.path_force`). The strut stays rigid on the sensor, so the executor's
shear is F_xy = F_strut,xy + F_o,xy. The cup's tilt mode loads only the torque, so it is left out; so
are the FMU's frame-rotation terms in d (m (dw x d + w x (w x d) + 2 w x d'), a fraction of a
percent of K d at the meander's rates: :mod:`tests.test_compliant_oracle` bounds the whole model
error against the FMU). Each axis is one mode, in force units y = (k d, sqrt(k m) d') (N), with
F_o = y_1 + 2 zeta y_2.

The optimal-control problem (multiple shooting over the path parameter): on the path grid s_i the
decision variables are x_i = sdot^2, the cup states Y_i (6,) and a hold envelope E_i (2,); u_i = sddot
is constant on each interval, so sdot is linear in time there. Each interval is cut into equal time
steps (at most :data:`STEP_S`, counted on the joint-limited timing, so every payload on a path shares
one CasADi build); F_r is exact at the interval's ends and middle, interpolated quadratically in s
between, and held linear in time over a step (first-order hold), which the mode integrates in closed
form (:func:`mode_transition`: exact for any step, however long the slow intervals at rest are).

The executor holds its inputs over each 1 ms tick, so a jump of u reaches the cup up to a tick early:
a pulse that rings the mode with at most ``hold_factor`` times the jump of the rigid shear
(:meth:`Modes.hold_factor`), decaying with the mode's damping. E carries the sum of those bounds
(jumps J_i >= |jump| as slack variables). Then

    minimise   T = sum_i 2 Delta_i / (sqrt(x_i) + sqrt(x_{i+1}))
    subject to Y_{i+1} = the mode's response over interval i,  Y_0 = at rest (quasi-static, as the FMU starts)
               E_{i+1} = E_i exp(-zeta omega tau_i) + hold_factor J_{i+1},  E_0 = hold_factor J_0
               the joint velocity and acceleration rows of the rigid ``oracle``
               |F_strut,x + F_o,x| + E_x, |F_strut,y + F_o,y| + E_y <= (1 - margin) F_limit   at every step point
               |F_o,xy| <= (1 - margin) mu (F_suction - F_o,z)                               (the seal, every step point)
               the ring-down after the stop: |F_xy(rest)| + sqrt(1 + 4 zeta^2) |Y_N - Y_rest| + E_N <= F_limit

(the last because y's norm, the mode's energy, only decays once the arm rests; the executor stops
measuring at the last tick, a real cup would not). The margin (:data:`COMPLIANT_MARGIN`) covers the
peaks between step points and the FMU's smooth half-tick lag. IPOPT (CasADi) is warm-started from the
rigid oracle's timing with the cup states simulated along it. The problem is not convex: its optimum
is local, a bound that the tests check against known feasible timings.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields
from functools import lru_cache
from typing import Mapping

import casadi as ca
import numpy as np

from evoplan_cli.baselines.oracle import (
    _EPS,
    IPOPT_OPTIONS,
    OracleError,
    at_ends,
    duration_of,
    oracle_trajectory,
)
from evoplan_cli.errors import InputError
from evoplan_cli.plant import Payload, Plant
from evoplan_cli.timing.parameterize import Trajectory, path_grid
from evoplan_cli.timing.reachability import velocity_bound
from evoplan_cli.timing.shear import path_force
from evoplan_cli.timing.transfer import Transfer

COMPLIANT_MARGIN = (
    0.03  # planned 3 % under the force limit and the seal: covers the step points and the FMU's held inputs
)
STEP_S = 0.0025  # s: the longest time step planned (the cup rings at 14-28 Hz: 18-36 steps per period)
STEP_SLACK = 1.2  # steps are counted on the warm start's interval times, which the optimum may stretch


@dataclass(frozen=True)
class CupModel:
    """The FMU's cup and seal parameters (SI), named as in ``fmus/suction_gripper/modelDescription.xml``."""

    stiffness_lateral: float  # N/m, sensor x and y
    damping_lateral: float  # N s/m
    stiffness_axial: float  # N/m, sensor z
    damping_axial: float  # N s/m
    suction_force: float  # N: the seal opens when the pull F_o,z exceeds it
    friction_coefficient: float  # the shear |F_o,xy| may reach friction_coefficient (suction_force - pull)

    @classmethod
    def from_parameters(cls, values: Mapping[str, float], where: str) -> "CupModel":
        """The model from the FMU's parameter values by name; :class:`InputError` naming ``where``
        (the plant section) if one is missing or a stiffness is not positive."""
        missing = [f.name for f in fields(cls) if f.name not in values]
        if missing:
            raise InputError(
                f"{where}: oracle-compliant needs the cup parameter '{missing[0]}' of fmus/suction_gripper"
            )
        model = cls(**{f.name: float(values[f.name]) for f in fields(cls)})
        if not (model.stiffness_lateral > 0 and model.stiffness_axial > 0):
            raise InputError(f"{where}: oracle-compliant needs positive cup stiffnesses")
        return model


def mode_transition(h: ca.SX, omega: ca.SX, zeta: ca.SX, underdamped: bool) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The exact step of one mode y' = A y + B F over a time h (s) with F linear from F_a to F_b:
    y(h) = Phi y(0) + g_a F_a + g_b F_b; returns Phi (2, 2), g_a, g_b (2, 1).

    A = omega [[0, 1], [-1, -2 zeta]], B = (0, omega) in the force units of the module docstring;
    ``omega`` natural frequency (rad/s), ``zeta`` damping ratio, ``underdamped`` whether zeta < 1
    (cos/sin, else cosh/sinh). Works on numbers too (CasADi DM).
    """
    sigma = zeta * omega
    if underdamped:
        w = omega * ca.sqrt(1.0 - zeta**2)
        even, odd = ca.cos(w * h), ca.sin(w * h) / w
    else:
        w = omega * ca.sqrt(ca.fmax(zeta**2 - 1.0, 1e-12))
        even, odd = ca.cosh(w * h), ca.sinh(w * h) / w
    a = omega * ca.vertcat(ca.horzcat(0.0, 1.0), ca.horzcat(-1.0, -2.0 * zeta))
    eye = ca.DM.eye(2)
    phi = ca.exp(-sigma * h) * (even * eye + odd * (a + sigma * eye))
    a_inv = ca.vertcat(ca.horzcat(-2.0 * zeta, -1.0), ca.horzcat(1.0, 0.0)) / omega
    b = ca.vertcat(0.0, omega)
    held = ca.mtimes(a_inv, phi - eye)  # int_0^h e^{A t} dt
    g_b = ca.mtimes(ca.mtimes(a_inv, held - h * eye), b) / h  # the ramp part: int e^{A (h - t)} t / h dt B
    return phi, ca.mtimes(held, b) - g_b, g_b


@dataclass(frozen=True)
class Modes:
    """The three modes of an object of ``mass`` (kg) on ``cup``: natural frequencies (rad/s) and
    damping ratios, lateral (x, y) then axial (z)."""

    omega: tuple[float, float]
    zeta: tuple[float, float]

    @classmethod
    def of(cls, cup: CupModel, mass: float) -> "Modes":
        def mode(k: float, c: float) -> tuple[float, float]:
            return math.sqrt(k / mass), c / (2.0 * math.sqrt(k * mass))

        (w_lat, z_lat), (w_ax, z_ax) = (
            mode(cup.stiffness_lateral, cup.damping_lateral),
            mode(cup.stiffness_axial, cup.damping_axial),
        )
        return cls((w_lat, w_ax), (z_lat, z_ax))

    @property
    def underdamped(self) -> tuple[bool, bool]:
        return self.zeta[0] < 1.0, self.zeta[1] < 1.0

    def hold_factor(self, tick_s: float) -> float:
        """How much of a jump of the rigid lateral force the executor's held inputs can add to the cup
        force: a jump applied up to ``tick_s`` early is a pulse of that width, to which the mode rings
        with at most min(omega tick, 2) sqrt(1 + 4 zeta^2) / sqrt(1 - zeta^2) of its height (the root
        only when underdamped), decaying as exp(-zeta omega t)."""
        omega, zeta = self.omega[0], self.zeta[0]
        damped = math.sqrt(1.0 - zeta**2) if zeta < 1.0 else 1.0
        return min(omega * tick_s, 2.0) * math.sqrt(1.0 + 4.0 * zeta**2) / damped

    @property
    def parameters(self) -> np.ndarray:
        return np.array([*self.omega, *self.zeta])


@lru_cache(maxsize=128)
def _interval(steps: int, underdamped: tuple[bool, bool]) -> ca.Function:
    """One grid interval in ``steps`` equal time steps: (Y_i (6,), x_i, x_{i+1}, Delta_i, the rigid force
    coefficients at s_i, the interval's middle and s_{i+1} (3, 15: a, b, c of the object (3 axes each),
    then of the strut (x, y each)), modes (4,)) -> (Y_{i+1}, F_o (steps+1, 3), the shear F_xy of strut +
    cup (steps+1, 2), the time from s_i (steps+1,)) at the steps+1 points.

    With u constant, sdot is linear in time: at step k, sdot_k = sdot_i + (sdot_{i+1} - sdot_i) k / M, and
    s_k - s_i = Delta_i (sdot_k^2 - x_i) / (x_{i+1} - x_i); the coefficients there are interpolated
    quadratically through the interval's three points.
    """
    y0, x0, x1, delta = ca.SX.sym("y", 6), ca.SX.sym("x0"), ca.SX.sym("x1"), ca.SX.sym("delta")
    coef, modes = ca.SX.sym("coef", 3, 15), ca.SX.sym("modes", 4)
    omega, zeta = [modes[0], modes[0], modes[1]], [modes[2], modes[2], modes[3]]
    u = (x1 - x0) / (2.0 * delta)
    v0, v1 = ca.sqrt(x0 + _EPS), ca.sqrt(x1 + _EPS)
    h = 2.0 * delta / (v0 + v1) / steps
    y = [y0[2 * j : 2 * j + 2] for j in range(3)]
    transitions = [mode_transition(h, omega[j], zeta[j], underdamped[min(j, 1)]) for j in (0, 2)]

    def rigid(k: int) -> tuple[ca.SX, ca.SX]:
        """The object's and the strut's rigid force (1, 3) and (1, 2) at step point k."""
        fraction = k / steps
        phi = (2.0 * v0 * fraction + (v1 - v0) * fraction**2) / (v0 + v1)  # (s_k - s_i) / Delta_i
        weights = ((1.0 - phi) * (1.0 - 2.0 * phi), 4.0 * phi * (1.0 - phi), phi * (2.0 * phi - 1.0))
        c = sum(w * coef[r, :] for r, w in enumerate(weights))
        x = (v0 + (v1 - v0) * fraction) ** 2
        return c[0:3] * u + c[3:6] * x + c[6:9], c[9:11] * u + c[11:13] * x + c[13:15]

    def cup_force() -> ca.SX:
        return ca.horzcat(*(y[j][0] + 2.0 * zeta[j] * y[j][1] for j in range(3)))

    forcing = [rigid(k) for k in range(steps + 1)]
    forces = [cup_force()]
    for k in range(steps):
        for j in range(3):
            phi, g_a, g_b = transitions[min(j // 2, 1)]
            y[j] = ca.mtimes(phi, y[j]) + g_a * forcing[k][0][j] + g_b * forcing[k + 1][0][j]
        forces.append(cup_force())
    force = ca.vertcat(*forces)
    shear = force[:, 0:2] + ca.vertcat(*(strut for _, strut in forcing))
    times = h * ca.DM(np.arange(steps + 1))
    return ca.Function("cup_interval", [y0, x0, x1, delta, coef, modes], [ca.vertcat(*y), force, shear, times])


@dataclass(frozen=True)
class CompliantPath:
    """A transfer's path data for the compliant problem: the grid, and the rigid forces of the object
    and of the strut at the ends and the middle of every interval (:meth:`coefficients`)."""

    transfer: Transfer
    s: np.ndarray  # (N+1,) rad
    dq: np.ndarray  # (N+1, nq)
    ddq: np.ndarray  # (N+1, nq)
    fine: np.ndarray  # (2N+1, 15): object a, b, c (3 axes each), strut a, b, c (x, y) on the 2-fold grid

    @classmethod
    def of(cls, kinematics: Plant, transfer: Transfer, payload: Payload) -> "CompliantPath":
        grid = path_grid(transfer.path, transfer.grid_per_segment)
        fine = path_grid(transfer.path, transfer.grid_per_segment * 2)
        strut = path_force(kinematics, fine, kinematics.payload_body(Payload(0.0)))
        whole = path_force(kinematics, fine, kinematics.payload_body(payload))
        obj = [w - s for w, s in zip(whole, strut)]  # the force is linear in the body's inertia
        table = np.hstack([*obj, *(part[:, :2] for part in strut)])
        return cls(transfer, grid.s, grid.dq_ds, grid.d2q_ds2, table)

    @property
    def n(self) -> int:
        return len(self.s) - 1

    def steps_for(self, x: np.ndarray) -> tuple[int, ...]:
        """The time steps of each interval along x = sdot^2 (N+1,): at most :data:`STEP_S` long with
        :data:`STEP_SLACK` to spare, at least 2."""
        sdot = np.sqrt(np.maximum(x, 0.0))
        with np.errstate(divide="ignore"):
            interval_time = 2.0 * np.diff(self.s) / (sdot[:-1] + sdot[1:])
        counts = np.ceil(STEP_SLACK * np.minimum(interval_time, 1.0) / STEP_S)
        return tuple(int(c) for c in np.maximum(counts, 2))

    def coefficients(self) -> np.ndarray:
        """(N, 3, 15) the table at the start, middle and end of each interval."""
        index = 2 * np.arange(self.n)[:, None] + np.arange(3)[None, :]
        return self.fine[index]

    def jump_coefficients(self) -> np.ndarray:
        """(N+1, 2) d F_xy / d u of strut + object at the grid points: the rigid shear's jump per jump of u."""
        return self.fine[::2, 0:2] + self.fine[::2, 9:11]

    def rest_state(self, end: bool = False) -> np.ndarray:
        """(6,) the cup at rest, quasi-static (k d = F_r, d' = 0), at the start (or the end)."""
        y = np.zeros(6)
        y[0::2] = self.fine[-1 if end else 0, 6:9]
        return y

    def rest_shear(self) -> np.ndarray:
        """(2,) |F_xy| of strut and object at rest at the end, N."""
        return np.abs(self.fine[-1, 6:8] + self.fine[-1, 13:15])


@dataclass(frozen=True)
class CupResponse:
    """The planned force along a timing: at the M+1 points of every interval (interval-major, the grid
    points twice), the time (P,) s, the shear F_xy of strut + cup (P, 2), the cup's force F_o (P, 3) and
    the bound (P, 2) on what the executor's held inputs may add to the shear, N; ``states`` (N+1, 6) the
    cup states Y_i at the grid points."""

    t: np.ndarray
    shear: np.ndarray
    cup_force: np.ndarray
    hold_bound: np.ndarray
    states: np.ndarray

    def peak_with_hold(self) -> float:
        """max over the points and axes of |F_xy| + the hold bound, N."""
        return float((np.abs(self.shear) + self.hold_bound).max())


def cup_response(
    path: CompliantPath, modes: Modes, x: np.ndarray, steps: tuple[int, ...], tick_s: float = 0.0
) -> CupResponse:
    """Simulate the cup along x = sdot^2 (N+1,) on the grid with the model of the OCP (module docstring),
    in ``steps`` time steps per interval, with the hold bound of an executor ticking at ``tick_s``."""
    coefficients, ds = path.coefficients(), np.diff(path.s)
    u = np.diff(x) / (2.0 * ds)
    jumps = modes.hold_factor(tick_s) * np.abs(path.jump_coefficients() * np.diff(u, prepend=0.0, append=0.0)[:, None])
    sigma = modes.omega[0] * modes.zeta[0]
    states, t0, envelope = [path.rest_state()], 0.0, jumps[0]
    times, forces, shears, bounds = [], [], [], []
    for i in range(path.n):
        interval = _interval(steps[i], modes.underdamped)
        values = interval(states[-1], x[i], x[i + 1], ds[i], coefficients[i], modes.parameters)
        y, force, shear, tau = (np.asarray(v) for v in values)
        tau = tau.ravel()
        decayed = np.exp(-sigma * tau)[:, None] * envelope
        times.append(t0 + tau)
        forces.append(force)
        shears.append(shear)
        bounds.append(decayed)
        states.append(y.ravel())
        t0, envelope = t0 + float(tau[-1]), decayed[-1] + jumps[i + 1]
    return CupResponse(np.concatenate(times), np.vstack(shears), np.vstack(forces), np.vstack(bounds), np.array(states))


@lru_cache(maxsize=4)
def _solver(nq: int, steps: tuple[int, ...], underdamped: tuple[bool, bool]) -> ca.Function:
    """IPOPT over (x (N+1), Y (6, N+1), E (2, N+1)), ``steps`` time steps in each of the N intervals;
    parameters in the order of :func:`solve_compliant`."""
    n = len(steps)
    x, y, e = ca.SX.sym("x", n + 1), ca.SX.sym("Y", 6, n + 1), ca.SX.sym("E", 2, n + 1)
    jump = ca.SX.sym("J", n + 1, 2)  # >= |the rigid shear's jump| at each grid point, N
    ds, dq, ddq = ca.SX.sym("ds", n), ca.SX.sym("dq", n + 1, nq), ca.SX.sym("ddq", n + 1, nq)
    coef = ca.SX.sym("coef", 3 * n, 15)
    modes, seal = ca.SX.sym("modes", 4), ca.SX.sym("seal", 2)  # seal: mu (1 - margin), F_suction
    rest_end, jump_coef, hold = ca.SX.sym("rest_end", 6), ca.SX.sym("jump_coef", n + 1, 2), ca.SX.sym("hold")
    u = (x[1:] - x[:-1]) / (2.0 * ds)
    u_around = ca.vertcat(0.0, u, 0.0)  # at rest before the start and after the end
    jumped = jump_coef * ca.repmat(u_around[1:] - u_around[:-1], 1, 2)  # (N+1, 2)
    jumps = hold * jump
    sigma = modes[0] * modes[2]
    defects, upper, lower, reserve = [e[:, 0] - jumps[0, :].T], [], [], []
    for i in range(n):
        interval = _interval(steps[i], underdamped)
        y_next, force, shear, tau = interval(y[:, i], x[i], x[i + 1], ds[i], coef[3 * i : 3 * i + 3, :], modes)
        envelope = ca.exp(-sigma * tau) @ e[:, i].T  # (steps+1, 2)
        defects += [y[:, i + 1] - y_next, e[:, i + 1] - envelope[-1, :].T - jumps[i + 1, :].T]
        upper.append(ca.vec(shear + envelope))
        lower.append(ca.vec(shear - envelope))
        reserve.append(seal[0] * (seal[1] - force[:, 2]) - ca.sqrt(force[:, 0] ** 2 + force[:, 1] ** 2 + _EPS))
    deviation = y[:, n] - rest_end
    ring = ca.sqrt(1.0 + 4.0 * modes[2] ** 2) * ca.vertcat(
        ca.sqrt(deviation[0] ** 2 + deviation[1] ** 2 + _EPS), ca.sqrt(deviation[2] ** 2 + deviation[3] ** 2 + _EPS)
    )
    nlp = {
        "x": ca.vertcat(x, ca.vec(y), ca.vec(e), ca.vec(jump)),
        "p": ca.vertcat(ds, ca.vec(dq), ca.vec(ddq), ca.vec(coef), modes, seal, rest_end, ca.vec(jump_coef), hold),
        "f": duration_of(x, ds),
        "g": ca.vertcat(
            *defects,
            at_ends(dq, ddq, u, x),
            ca.vertcat(*upper),
            ca.vertcat(*lower),
            ca.vertcat(*reserve),
            ring + e[:, n],
            ca.vec(jump - jumped),
            ca.vec(jump + jumped),
        ),
    }
    return ca.nlpsol("oracle_compliant", "ipopt", nlp, IPOPT_OPTIONS | {"ipopt.max_iter": 3000})


@dataclass(frozen=True)
class CompliantSolution:
    s: np.ndarray  # (N+1,) rad
    x: np.ndarray  # (N+1,) sdot^2
    duration_s: float
    solve_time_s: float
    status: str
    iterations: int
    response: CupResponse  # the planned force along the solution


def solve_compliant(
    path: CompliantPath,
    modes: Modes,
    cup: CupModel,
    force_limit_n: float,
    tick_s: float,
    x_guess: np.ndarray,
    steps: tuple[int, ...],
    margin: float = COMPLIANT_MARGIN,
) -> CompliantSolution:
    """Solve the problem of the module docstring from ``x_guess`` (N+1,) (the cup simulated along it)
    in ``steps`` time steps per interval; the executor holds its inputs for ``tick_s``."""
    tr, n = path.transfer, path.n
    x_max = velocity_bound(path.dq, tr.velocity_limit)
    x_guess = np.clip(x_guess, 0.0, x_max)
    y_guess = cup_response(path, modes, x_guess, steps).states
    free = np.full(10 * (n + 1), -np.inf)
    lbx, ubx = np.concatenate([np.zeros(n + 1), free]), np.concatenate([x_max, -free])
    lbx[0] = ubx[0] = lbx[n] = ubx[n] = 0.0
    lbx[n + 1 : n + 7] = ubx[n + 1 : n + 7] = path.rest_state()
    limit = (1.0 - margin) * force_limit_n
    acc = np.tile(np.repeat(tr.acceleration_limit, n), 2)
    n_points = sum(steps) + n
    lbg = np.concatenate(
        [
            np.zeros(8 * n + 2),
            -acc,
            np.full(2 * n_points, -np.inf),
            np.full(2 * n_points, -limit),
            np.zeros(n_points),
            np.full(2, -np.inf),
            np.zeros(4 * (n + 1)),
        ]
    )
    ubg = np.concatenate(
        [
            np.zeros(8 * n + 2),
            acc,
            np.full(2 * n_points, limit),
            np.full(2 * n_points, np.inf),
            np.full(n_points, np.inf),
            force_limit_n - path.rest_shear(),
            np.full(4 * (n + 1), np.inf),
        ]
    )
    params = np.concatenate(
        [
            np.diff(path.s),
            path.dq.T.ravel(),
            path.ddq.T.ravel(),
            path.coefficients().reshape(3 * n, 15).T.ravel(),
            modes.parameters,
            [(1.0 - margin) * cup.friction_coefficient, cup.suction_force],
            path.rest_state(end=True),
            path.jump_coefficients().T.ravel(),
            [modes.hold_factor(tick_s)],
        ]
    )
    solver = _solver(tr.path.nq, steps, modes.underdamped)
    start = time.perf_counter()
    e_guess = np.zeros(4 * (n + 1))
    result = solver(
        x0=np.concatenate([x_guess, y_guess.T.ravel(), e_guess]), p=params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg
    )
    solve_time = time.perf_counter() - start
    x = np.clip(np.asarray(result["x"]).ravel()[: n + 1], 0.0, x_max)
    ds = np.diff(path.s)
    return CompliantSolution(
        s=path.s,
        x=x,
        duration_s=float(np.sum(2.0 * ds / (np.sqrt(x[:-1]) + np.sqrt(x[1:])))),
        solve_time_s=solve_time,
        status=str(solver.stats()["return_status"]),
        iterations=int(solver.stats()["iter_count"]),
        response=cup_response(path, modes, x, steps, tick_s),
    )


def compliant_oracle_trajectory(
    kinematics: Plant,
    transfer: Transfer,
    payload: Payload,
    cup: CupModel | None,
    force_limit_n: float,
    tick_s: float,
    margin: float = COMPLIANT_MARGIN,
) -> tuple[Trajectory, dict]:
    """The compliant limit's trajectory for ``payload`` on ``cup`` and what it found (solve time,
    status, planned peak shear), for an executor that holds its inputs for ``tick_s``. Without a cup
    (the rigid strut) or an object, the rigid ``oracle``.

    Warm-started from the rigid oracle's timing, with the time steps counted on the joint-limited
    timing (the same problem for every payload on a path: one CasADi build per path);
    :class:`OracleError` if IPOPT does not converge.
    """
    rigid, rigid_solution = oracle_trajectory(kinematics, transfer, kinematics.payload_body(payload), force_limit_n)
    if cup is None or payload.mass_kg <= 0.0:
        return rigid, {"oracle_solve_time_s": rigid_solution.solve_time_s, "cup": "rigid"}
    path = CompliantPath.of(kinematics, transfer, payload)
    modes = Modes.of(cup, payload.mass_kg)
    steps = path.steps_for(transfer.original().x_grid)
    solution = solve_compliant(path, modes, cup, force_limit_n, tick_s, rigid.x_grid, steps, margin)
    if solution.status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        raise OracleError(f"oracle-compliant: IPOPT returned {solution.status}")
    x = solution.x
    trajectory = Trajectory(transfer.path, path.s, x, np.diff(x) / (2.0 * np.diff(path.s)))
    found = {
        "oracle_solve_time_s": rigid_solution.solve_time_s + solution.solve_time_s,
        "cup": "compliant",
        "planned_peak_shear_n": float(np.abs(solution.response.shear).max()),
        "planned_peak_with_hold_n": solution.response.peak_with_hold(),
        "ipopt_iterations": solution.iterations,
    }
    return trajectory, found
