"""Speed-profile smoothing as a parameterised cvxpy QP, compiled once per shape.

Decision variable: the accelerations ``a`` (K,) over K policy steps of length dt. With
``v = v0 + dt * L a`` (L lower-triangular ones) and the travelled distance
``s = v0 t + M a``, the QP is

    minimise    sum (v - v_ref)^2 + w_a |a|^2 + w_j |diff(a)|^2 + w_s sum(slack)
    subject to  a_min <= a <= a_max,  v >= 0,  s <= s_max + slack,  slack >= 0

``v0``, ``v_ref`` and ``s_max`` are ``cp.Parameter``s, so the problem is canonicalised
once and every later solve only updates numbers (DPP).

*Closed form first.* Without the constraints the cost is a positive definite quadratic
in ``a``, ``H = dt^2 L'L + w_a I + w_j D'D`` (D the first differences), minimised by
``a* = -H^-1 dt L'(v0 - v_ref)``. When ``a*`` meets every constraint with zero slack it
is the QP's optimum (any feasible point costs at least the unconstrained minimum, and
``(a*, 0)`` is feasible and reaches it), so the solver only runs when a constraint
binds: in the harness's episodes about one solve in ten; where both run they agree to
1e-12 m/s. The slack keeps the problem
feasible when a hull already sits inside the braking distance; the caller re-checks the
smoothed trajectory against the hulls anyway. Solves start cold (no warm start), so a
solution depends only on the parameters, not on the solves before it: episodes stay
reproducible whatever ran earlier in the same process.
"""

from __future__ import annotations

import warnings

import numpy as np

NO_GAP = 1e4  # s_max where no hull constrains the step [m]


class SpeedQP:
    """Smooth a speed profile under longitudinal gap constraints.

    Parameters
    ----------
    n : policy steps K. dt : policy step [s].
    accel_max, brake_max : acceleration bounds [m/s^2] (both > 0).
    solver : ``"OSQP"`` or ``"CLARABEL"``.

    Examples
    --------
    >>> qp = SpeedQP(10, 0.2, 2.0, 5.0)
    >>> v = qp.solve(20.0, np.full(10, 25.0), np.full(10, NO_GAP))
    >>> bool(v[-1] > 20.0)
    True
    """

    def __init__(self, n: int, dt: float, accel_max: float, brake_max: float,
                 solver: str = "OSQP", w_accel: float = 0.1, w_jerk: float = 1.0,
                 w_slack: float = 1e3) -> None:
        import cvxpy as cp

        if n < 1:
            raise ValueError(f"n must be >= 1, got {n!r}")
        if solver not in ("OSQP", "CLARABEL"):
            raise ValueError(f"solver must be OSQP or CLARABEL, got {solver!r}")
        self.n, self.dt, self.solver = n, dt, solver
        t = dt * np.arange(1, n + 1)
        L = np.tril(np.ones((n, n)))
        # s_k = sum_{i<=k} (v_{i-1} dt + a_i dt^2 / 2), v_{i-1} = v0 + dt * sum_{j<i} a_j
        M = np.zeros((n, n))
        for k in range(n):
            for i in range(k + 1):
                M[k, i] = dt * dt * (0.5 + (k - i))
        self.t, self.L, self.M = t, L, M
        self.v0 = cp.Parameter(name="v0")
        self.v_ref = cp.Parameter(n, name="v_ref")
        self.s_max = cp.Parameter(n, name="s_max")
        self.a = cp.Variable(n, name="a")
        self.slack = cp.Variable(n, nonneg=True, name="slack")
        v = self.v0 * np.ones(n) + dt * (L @ self.a)
        s = self.v0 * t + M @ self.a
        cost = (cp.sum_squares(v - self.v_ref) + w_accel * cp.sum_squares(self.a)
                + w_jerk * cp.sum_squares(cp.diff(self.a)) + w_slack * cp.sum(self.slack))
        cons = [self.a <= accel_max, self.a >= -brake_max, v >= 0,
                s <= self.s_max + self.slack]
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        if not self.problem.is_dpp():  # pragma: no cover - a guard on the formulation
            raise RuntimeError("speed QP is not DPP: it would recompile on every solve")
        D = np.diff(np.eye(n), axis=0)
        H = dt * dt * (L.T @ L) + w_accel * np.eye(n) + w_jerk * (D.T @ D)
        # a* = K (v_ref - v0): the unconstrained minimiser, one matrix for every solve
        self._K = np.linalg.solve(H, dt * L.T)
        self.accel_max, self.brake_max = float(accel_max), float(brake_max)
        self.solves = 0  # solver runs
        self.closed_form = 0  # solves the unconstrained minimiser served

    def solve(self, v0: float, v_ref: np.ndarray, s_max: np.ndarray) -> np.ndarray | None:
        """Smoothed speeds (K,) at the end of each step, or None when the solver fails.

        Parameters
        ----------
        v0 : current speed [m/s]. v_ref : (K,) wanted speeds [m/s].
        s_max : (K,) furthest admissible travel from the current position [m].
        """
        v_ref = np.asarray(v_ref, dtype=np.float64)
        s_max = np.minimum(np.asarray(s_max, dtype=np.float64), NO_GAP)
        v0 = float(v0)
        a = self._K @ (v_ref - v0)
        v = v0 + self.dt * (self.L @ a)
        if (np.all(np.isfinite(a)) and a.max() <= self.accel_max
                and a.min() >= -self.brake_max and v.min() >= 0.0
                and np.all(v0 * self.t + self.M @ a <= s_max)):
            self.closed_form += 1
            return v
        return self._solve_qp(v0, v_ref, s_max)

    def _solve_qp(self, v0: float, v_ref: np.ndarray, s_max: np.ndarray) -> np.ndarray | None:
        """The solver's answer (:meth:`solve` when a constraint binds)."""
        self.v0.value = v0
        self.v_ref.value = v_ref
        self.s_max.value = s_max
        try:
            with warnings.catch_warnings():  # "optimal_inaccurate" is judged below
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=self.solver, warm_start=False)
        except Exception:  # noqa: BLE001 - a solver failure falls back to the raw profile
            return None
        self.solves += 1
        if self.a.value is None or self.problem.status not in ("optimal", "optimal_inaccurate"):
            return None
        return float(v0) + self.dt * (self.L @ self.a.value)
