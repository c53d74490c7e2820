"""Time-optimal timing under general linear path constraints by reachability analysis (TOPP-RA).

Along a path with x = sdot^2 and u = sddot, constant on each grid interval i (x_{i+1} = x_i + 2 Delta_i u_i),
every constraint of the problems here is linear in (u, x) at a grid point: the joint accelerations
q' u + q'' x and the strut shear a u + b x + c (:mod:`~evoplan_cli.timing.shear`). Imposed at both ends
of an interval (the end point's row rewritten with x_i: alpha = coef_u + 2 Delta coef_x, beta = coef_x),
interval i carries rows ``lower_m <= alpha_m u_i + beta_m x_i <= upper_m``. With u eliminated, each row
bounds x_{i+1} between two parallel lines in x_i,

    x_{i+1} = g_m x_i + p,   g_m = 1 - 2 Delta beta_m / alpha_m,   p in [2 Delta lower_m / alpha_m, 2 Delta upper_m / alpha_m],

so the set of x_i from which interval i can be crossed is cut by pairs of lines (closed form, vectorised
over every interval at once), and the two passes of TOPP-RA (Pham & Pham 2018) reduce to minima of a few
lines per grid point:

- backward pass (controllable sets): X_N = x_end and X_i = min(S_i, min_{g_m > 0} (X_{i+1} - p_low_m) / g_m),
  with S_i the static bound of x_i (velocity limit, pure state rows, where a lower line crosses an upper
  one, where x_{i+1} >= 0 stops being reachable). Every set contains rest, since the rows hold at
  u = x = 0 (checked: otherwise the problem is infeasible, e.g. gravity alone exceeds a force limit);
- forward pass (greedy from x_start): x_{i+1} = min(X_{i+1}, min_m (g_m x_i + p_up_m)).

The greedy profile is the time-optimal one when every upper line rises with x_i (g_m >= 0); a row with
g_m < 0 makes the step non-monotone and the profile can dip below the optimum there (tested against
IPOPT on the same grid, :mod:`~evoplan_cli.baselines.oracle`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ALPHA_MIN = 1e-9  # |alpha| below this makes a row a pure state bound lower <= beta x <= upper
EPS = 1e-9  # (rad/s)^2 under the square roots of the time in the barrier problem (as in the IPOPT problem)
MAX_ITERATIONS = 60  # interior point iterations of the polish


class InfeasiblePath(ValueError):
    """No timing along the path satisfies the rows (a row excludes rest, or x_start is not controllable)."""


@dataclass(frozen=True)
class IntervalRows:
    """The rows ``lower <= alpha u_i + beta x_i <= upper`` of every grid interval: (N, M) arrays, with
    ``delta`` (N,) the interval lengths in rad; u in rad/s^2, x in (rad/s)^2."""

    delta: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def at_both_ends(
        cls, delta: np.ndarray, coef_u: np.ndarray, coef_x: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> "IntervalRows":
        """Rows ``lower <= coef_u sddot + coef_x sdot^2 <= upper`` given at the N+1 grid points ((N+1, K)
        arrays), imposed on each interval at its start and at its end: (N, 2K) rows."""
        d = delta[:, None]
        return cls(
            delta=delta,
            alpha=np.hstack([coef_u[:-1], coef_u[1:] + 2.0 * d * coef_x[1:]]),
            beta=np.hstack([coef_x[:-1], coef_x[1:]]),
            lower=np.hstack([lower[:-1], lower[1:]]),
            upper=np.hstack([upper[:-1], upper[1:]]),
        )


def _static_bound(rows: IntervalRows, x_bound: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """S_i (N,) and the lines of every row: slope g, lower and upper intercepts (N, M), +-inf for state rows."""
    d = rows.delta[:, None]
    moving = np.abs(rows.alpha) >= ALPHA_MIN
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.where(moving, rows.alpha, 1.0)
        g = np.where(moving, 1.0 - 2.0 * d * rows.beta / alpha, 0.0)
        first, second = 2.0 * d * rows.lower / alpha, 2.0 * d * rows.upper / alpha
        p_low = np.where(moving, np.minimum(first, second), -np.inf)
        p_up = np.where(moving, np.maximum(first, second), np.inf)
        beta = np.where(moving, 0.0, rows.beta)
        state = np.where(beta > 0.0, rows.upper / beta, np.where(beta < 0.0, rows.lower / beta, np.inf)).min(axis=1)
        # a lower line k above an upper line j beyond their crossing: (g_k - g_j) x <= p_up_j - p_low_k
        slope = g[:, :, None] - g[:, None, :]
        gap = p_up[:, None, :] - p_low[:, :, None]
        crossing = np.where(slope > 0.0, gap / slope, np.inf).min(axis=(1, 2))
        nonnegative = np.where(g < 0.0, p_up / -g, np.inf).min(axis=1)  # x_{i+1} >= 0 stays reachable
    bound = np.minimum.reduce([x_bound[:-1], state, crossing, nonnegative])
    return bound, g, p_low, p_up


def velocity_bound(dq: np.ndarray, velocity_limit: np.ndarray) -> np.ndarray:
    """(N+1,) the largest x = sdot^2 under the joint velocity limits (nq,) rad/s at each grid point,
    ``dq`` (N+1, nq) = q'(s) there."""
    return np.min((velocity_limit / np.maximum(np.abs(dq), 1e-12)) ** 2, axis=1)


class Bands:
    """The rows of every interval as bands of lines in (x_i, x_{i+1}) and their controllable curve.

    ``g``, ``p_low``, ``p_up`` (N, M): x_{i+1} lies in [g x_i + p_low, g x_i + p_up] for every row (+-inf
    intercepts for pure state rows); ``x_max`` (list, N+1): the backward pass, the largest x at each grid
    point from which the path still comes to rest at its end under the rows and ``x_bound`` (N+1,)."""

    def __init__(self, rows: IntervalRows, x_bound: np.ndarray) -> None:
        static, g, p_low, p_up = _static_bound(rows, x_bound)
        self.g, self.p_low, self.p_up = g, p_low, p_up
        rising = g > 0.0
        with np.errstate(divide="ignore"):
            w = np.where(rising, 1.0 / np.where(rising, g, 1.0), 0.0)
        # only rising lower lines bound x_i through X_{i+1}; falling ones hold at rest, hence everywhere
        back_rows = [list(zip(pl[r].tolist(), wi[r].tolist())) for pl, wi, r in zip(p_low, w, rising)]
        n = len(rows.delta)
        x_max = [0.0] * (n + 1)
        bound = 0.0
        for i in range(n - 1, -1, -1):
            lowest = static[i]
            for p, wk in back_rows[i]:
                candidate = (bound - p) * wk
                if candidate < lowest:
                    lowest = candidate
            bound = max(lowest, 0.0)
            x_max[i] = bound
        self.x_max = x_max

    def highest(self, i: int, x: float) -> float:
        """The largest x_{i+1} the rows of interval i allow from x_i = x (not clipped to ``x_max``)."""
        return float((self.g[i] * x + self.p_up[i]).min())

    def lowest(self, i: int, x: float) -> float:
        """The smallest x_{i+1} the rows of interval i allow from x_i = x."""
        return float((self.g[i] * x + self.p_low[i]).max())

    def step(self, i: int, x: float) -> float:
        """The greedy (time-optimal) x_{i+1} from x_i = x <= x_max[i]."""
        return max(0.0, min(self.x_max[i + 1], self.highest(i, x)))


def excludes_rest(rows: IntervalRows) -> None:
    """:class:`InfeasiblePath` if a row does not hold at u = x = 0."""
    if np.any(rows.lower > 0.0) or np.any(rows.upper < 0.0):
        i, m = np.argwhere((rows.lower > 0.0) | (rows.upper < 0.0))[0]
        raise InfeasiblePath(f"row {m} of interval {i} excludes rest")


def reachability_profile(
    rows: IntervalRows, x_bound: np.ndarray, x_start: float = 0.0
) -> tuple[np.ndarray, np.ndarray, bool]:
    """The greedy x = sdot^2 (N+1,) from ``x_start`` to rest at the end under ``rows`` and ``x_bound``
    (N+1,) (the velocity bound of x at each grid point), and whether it is certified time-optimal: no
    falling upper line (g < 0) bounds any step, so the profile is pointwise the highest feasible one.
    :class:`InfeasiblePath` if no profile exists."""
    excludes_rest(rows)
    bands = Bands(rows, x_bound)
    g, p_up, x_max = bands.g, bands.p_up, bands.x_max
    if x_start > x_max[0] * (1.0 + 1e-12):
        raise InfeasiblePath(f"x_start {x_start:g} above the controllable bound {x_max[0]:g}")
    moving = np.isfinite(p_up)
    upward = [list(zip(gi[m].tolist(), pi[m].tolist())) for gi, pi, m in zip(g, p_up, moving & (g >= 0.0))]
    falling = [list(zip(gi[m].tolist(), pi[m].tolist())) for gi, pi, m in zip(g, p_up, moving & (g < 0.0))]
    n = len(rows.delta)
    x, certified = [min(x_start, x_max[0])], True
    for i in range(n):
        xi, highest = x[-1], x_max[i + 1]
        for gj, pj in upward[i]:
            candidate = gj * xi + pj
            if candidate < highest:
                highest = candidate
        for gj, pj in falling[i]:
            candidate = gj * xi + pj
            if candidate < highest:
                highest, certified = candidate, False
        x.append(max(highest, 0.0))
    return np.array(x), np.array(x_max), certified


class _Tridiagonal:
    """LU factors of a symmetric positive definite tridiagonal matrix (Thomas algorithm, Python floats):
    ``diagonal`` (n,), ``off`` (n-1,) the entries beside it."""

    def __init__(self, diagonal: list[float], off: list[float]) -> None:
        self.off, self.ratio, inverse = off, [0.0] * len(off), [1.0 / diagonal[0]]
        for k, coupling in enumerate(off):
            ratio = coupling * inverse[k]
            self.ratio[k] = ratio
            inverse.append(1.0 / (diagonal[k + 1] - ratio * coupling))
        self.inverse = inverse

    def solve(self, rhs: list[float]) -> np.ndarray:
        """The solution (n,) for ``rhs`` (n,), which is overwritten."""
        y = rhs
        for k, ratio in enumerate(self.ratio):
            y[k + 1] -= ratio * y[k]
        y[-1] *= self.inverse[-1]
        off, inverse = self.off, self.inverse
        for k in range(len(y) - 2, -1, -1):
            y[k] = (y[k] - off[k] * y[k + 1]) * inverse[k]
        return np.array(y)


def _may_bind(rows: IntervalRows, x_max: np.ndarray) -> np.ndarray:
    """(N, 2M) whether each upper, then each lower, row bound can be reached by a feasible (u_i, x_i).

    Every feasible point lies in the box 0 <= x_i <= X_i (the controllable bounds ``x_max``) and
    U_i^- <= u_i <= U_i^+, with U_i the intersection over the rows of the u each allows for some x in
    [0, X_i]; a bound that the row's extreme over that box does not reach never binds."""
    x = x_max[:-1, None]
    moving = np.abs(rows.alpha) >= ALPHA_MIN
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.where(moving, rows.alpha, 1.0)
        ends = [(bound - rows.beta * at) / alpha for bound in (rows.lower, rows.upper) for at in (0.0, x)]
    low = np.where(moving, np.minimum.reduce(ends), -np.inf).max(axis=1, keepdims=True)
    high = np.where(moving, np.maximum.reduce(ends), np.inf).min(axis=1, keepdims=True)
    linear = [rows.alpha * low, rows.alpha * high]
    state = [np.zeros_like(rows.beta), rows.beta * x]
    top = np.maximum(*linear) + np.maximum(*state)
    bottom = np.minimum(*linear) + np.minimum(*state)
    slack = 1e-9 * (np.abs(rows.upper) + np.abs(rows.lower))
    return np.hstack([top >= rows.upper - slack, bottom <= rows.lower + slack])


class _ConvexProblem:
    """The problem on the grid with x_0 = x_start and x_N = 0 fixed: minimise
    T(x) = sum 2 Delta / (sqrt(x_i + EPS) + sqrt(x_{i+1} + EPS)) subject to ``e0 x_i + e1 x_{i+1} <= h``
    (K,) on interval ``index`` (K,): every interval row with u eliminated, as an upper and a negated
    lower row, and the bounds 0 <= x_i <= x_bound_i, less the rows that cannot bind (:func:`_may_bind`)."""

    def __init__(self, rows: IntervalRows, x_bound: np.ndarray, x_max: np.ndarray, x_start: float) -> None:
        n, m = rows.alpha.shape
        d = 2.0 * rows.delta[:, None]
        c0, c1 = rows.beta - rows.alpha / d, rows.alpha / d
        inner = np.arange(1, n)
        index = np.concatenate([np.repeat(np.arange(n), 2 * m), inner, inner])
        e0 = np.concatenate([np.hstack([c0, -c0]).ravel(), -np.ones(n - 1), np.ones(n - 1)])
        e1 = np.concatenate([np.hstack([c1, -c1]).ravel(), np.zeros(2 * (n - 1))])
        h = np.concatenate([np.hstack([rows.upper, -rows.lower]).ravel(), np.zeros(n - 1), x_bound[1:-1]])
        keep = np.concatenate([_may_bind(rows, np.asarray(x_max, dtype=float)).ravel(), np.ones(n - 1, bool)])
        keep = np.concatenate([keep, x_max[1:-1] >= x_bound[1:-1] * (1.0 - 1e-9)])
        self.index, self.e0, self.e1, self.h = index[keep], e0[keep], e1[keep], h[keep]
        self.n, self.delta, self.x_start = n, rows.delta, x_start

    def full(self, z: np.ndarray) -> np.ndarray:
        """x (N+1,) with the fixed ends."""
        return np.concatenate(([self.x_start], z, [0.0]))

    def rows(self, x: np.ndarray) -> np.ndarray:
        """G x (K,) for a full x (N+1,)."""
        return self.e0 * x[self.index] + self.e1 * x[self.index + 1]

    def transpose(self, v: np.ndarray) -> np.ndarray:
        """G^T v (N-1,) for row values v (K,), on the free points."""
        size = self.n + 1
        full = np.bincount(self.index, self.e0 * v, size) + np.bincount(self.index + 1, self.e1 * v, size)
        return full[1:-1]

    def normal(self, weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Diagonal (N-1,) and off-diagonal (N-2,) of G^T diag(weight) G on the free points."""
        size = self.n + 1
        e0w = self.e0 * weight
        diagonal = np.bincount(self.index, self.e0 * e0w, size) + np.bincount(
            self.index + 1, self.e1 * self.e1 * weight, size
        )
        off = np.bincount(self.index, self.e1 * e0w, self.n)
        return diagonal[1:-1], off[1:-1]

    def duration(self, x: np.ndarray) -> float:
        return float(np.sum(2.0 * self.delta / (np.sqrt(x[:-1] + EPS) + np.sqrt(x[1:] + EPS))))

    def time_derivatives(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gradient (N-1,), Hessian diagonal (N-1,) and off-diagonal (N-2,) of T."""
        root = np.sqrt(self.full(z) + EPS)
        a, b = root[:-1], root[1:]
        inv = 1.0 / (a + b)
        scale = self.delta * inv * inv  # dT/dx_i = -Delta / (S^2 sqrt(x_i + EPS)) on each interval
        grad = -(scale / a)[1:] - (scale / b)[:-1]
        curve_a, curve_b = scale * (inv + 0.5 / a) / (a * a), scale * (inv + 0.5 / b) / (b * b)
        return grad, curve_a[1:] + curve_b[:-1], (scale * inv / (a * b))[1:-1]


def _fraction_to_boundary(value: np.ndarray, change: np.ndarray) -> float:
    """The largest step length (at most 1) keeping ``value + length * change`` (value > 0) nonnegative."""
    shrink = float(np.max(-change / value))
    return 1.0 if shrink <= 1.0 else 1.0 / shrink


def polish(
    rows: IntervalRows, x_bound: np.ndarray, x_max: np.ndarray, x: np.ndarray, tolerance: float = 1e-10
) -> tuple[np.ndarray, int, bool]:
    """The optimum of the convex problem near a feasible profile ``x`` (N+1,) (the greedy one), by a
    primal-dual interior point method from 0.99 x (strictly inside when every row holds strictly at rest
    and x > 0 between the ends): Newton steps on the tridiagonal normal equations, the centring of
    Mehrotra's predictor, an Armijo line search on the barrier function. Stops when the duality gap is
    below ``tolerance`` times the time; returns x, the iterations and whether it converged."""
    problem = _ConvexProblem(rows, x_bound, x_max, float(x[0]))
    z = 0.99 * x[1:-1]
    slack = problem.h - problem.rows(problem.full(z))
    duration = problem.duration(x)
    dual = 1e-3 * duration / len(slack) / slack

    def merit(z: np.ndarray, mu: float) -> float:
        s = problem.h - problem.rows(problem.full(z))
        return problem.duration(problem.full(z)) - mu * float(np.log(s).sum()) if np.all(s > 0.0) else np.inf

    for iteration in range(MAX_ITERATIONS):
        grad, diagonal, off = problem.time_derivatives(z)
        weight = dual / slack
        normal_diagonal, normal_off = problem.normal(weight)
        matrix = _Tridiagonal((diagonal + normal_diagonal).tolist(), (off + normal_off).tolist())
        residual = grad + problem.transpose(dual)
        gap = float(dual @ slack)
        if gap < tolerance * duration and np.max(np.abs(residual)) < 1e-6 * np.max(np.abs(grad)):
            return problem.full(z), iteration, True

        def direction(mu: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
            """The Newton step (dz, ds, dlambda) towards lambda s = mu, and -grad of the barrier function."""
            rhs = -grad - mu * problem.transpose(1.0 / slack)
            dz = matrix.solve(rhs.tolist())
            ds = -problem.rows(np.concatenate(([0.0], dz, [0.0])))
            return dz, ds, (mu - dual * slack - dual * ds) / slack, rhs

        _, ds, dl, _ = direction(0.0)  # Mehrotra's predictor sets the centring
        a_p, a_d = _fraction_to_boundary(slack, ds), _fraction_to_boundary(dual, dl)
        mu = float((slack + a_p * ds) @ (dual + a_d * dl)) ** 3 / gap**2 / len(slack)
        dz, ds, dl, rhs = direction(mu)
        a_p, a_d = 0.99 * _fraction_to_boundary(slack, ds), 0.99 * _fraction_to_boundary(dual, dl)
        current, slope = merit(z, mu), -float(rhs @ dz)
        while merit(z + a_p * dz, mu) > current + 1e-4 * a_p * slope and a_p > 1e-12:
            a_p *= 0.5  # the Newton step of the nonlinear time overshoots: backtrack
        z, slack, dual = z + a_p * dz, slack + a_p * ds, dual + a_d * dl
    return problem.full(z), MAX_ITERATIONS, False


@dataclass(frozen=True)
class Profile:
    """A time-optimal x = sdot^2 (N+1,) on the grid; ``method``: ``greedy`` (the forward pass, certified
    optimal), ``polished`` (the interior point polish converged) or ``greedy-uncertified`` (the polish
    could not start or did not converge: feasible, possibly up to ~1 % slow); ``iterations`` of the polish."""

    x: np.ndarray
    method: str
    iterations: int


def time_optimal_profile(rows: IntervalRows, x_bound: np.ndarray, x_start: float = 0.0) -> Profile:
    """The time-optimal profile from ``x_start`` to rest under ``rows`` and ``x_bound`` (N+1,): the TOPP-RA
    passes, then, where a falling line bounded a step, the interior point polish from their profile."""
    x, x_max, certified = reachability_profile(rows, x_bound, x_start)
    if certified:
        return Profile(x, "greedy", 0)
    strictly_inside = np.all(rows.lower < 0.0) and np.all(rows.upper > 0.0) and np.all(x[1:-1] > 0.0)
    if not strictly_inside:
        return Profile(x, "greedy-uncertified", 0)
    polished, iterations, converged = polish(rows, x_bound, x_max, x)
    if not converged:
        return Profile(x, "greedy-uncertified", iterations)
    return Profile(polished, "polished", iterations)


def profile_duration(s: np.ndarray, x: np.ndarray) -> float:
    """Time (s) to follow the grid ``s`` (N+1,) rad with x = sdot^2 (N+1,), u constant per interval."""
    root = np.sqrt(np.maximum(x, 0.0))
    return float(np.sum(2.0 * np.diff(s) / (root[:-1] + root[1:])))
