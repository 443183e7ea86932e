"""Solver backends for the MPC problems: a converged IPOPT reference and a fast compiled SQP.

Both take a :class:`~lightcrew.controllers.problems.ProblemDefinition` built once and are then
re-called with a parameter vector, an initial guess (the shifted previous plan) and input bounds.

* :class:`IpoptSolver` — ``nlpsol`` + IPOPT on the SX problem (exact Hessian), solved to a tight
  tolerance: the converged reference.
* :class:`FastSolver` — generalised Gauss-Newton SQP (JᵀWJ, W restoring the barriers' exact
  curvature, see ``avoidance.py``) with a box trust region, an l1-merit acceptance test and an
  early stop, fused into one CasADi function called through ``Function.buffer()`` (no per-call
  marshalling; finished iterations are skipped by ``Function.conditional``). The residual and
  constraint linearisation is generated as C and compiled with gcc (cached,
  :mod:`lightcrew.controllers.codegen_cache`); each QP is solved by DAQP (or qpOASES) on the
  problem's compact rows ``lower ≤ h ≤ upper``. Jacobians are condensed through the
  rolled-out positions ``s``, ``J = ∂r/∂x + ∂r/∂s · ds/dx`` (sparse products in the generated
  code, far smaller than differentiating through the rollout), and the compiled function
  returns the QP data JᵀWJ, Jᵀr, ∂h/∂x, the row gaps and the cost directly.

Both return a :class:`RawSolution`; checking the constraints and falling back is the job of
:class:`lightcrew.controllers.backends.CheckedBackend`.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass

import casadi as ca
import numpy as np

from lightcrew.controllers.codegen_cache import compile_batches
from lightcrew.controllers.problems import ProblemDefinition

QP_OPTIONS = {
    "qpoases": {"printLevel": "none", "sparse": False, "hessian_type": "posdef"},
    "daqp": {},
}
"""The QP solvers inside CasADi that suit these ill-conditioned barrier QPs (not OSQP)."""
GAUSS_NEWTON_REGULARISATION = 1e-8
"""Added to the Gauss-Newton Hessian JᵀJ so every QP is strictly convex."""


_LIBC = ctypes.CDLL(None)


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Send file descriptor 1 to /dev/null: qpOASES prints its copyright banner from C++ on
    every instance it creates (the conic and each new function memory), whatever printLevel.
    Python's ``sys.stdout`` is swapped too (CasADi may print through it)."""
    sys.stdout.flush()
    _LIBC.fflush(None)
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
        # CasADi may also route the C++ output through Python's sys.stdout.
        with contextlib.redirect_stdout(io.StringIO()):
            yield
    finally:
        # C stdio buffers a pipe's output: flush it into /dev/null before fd 1 comes back.
        _LIBC.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)


@dataclass(frozen=True)
class RawSolution:
    """What a solver returned, before any check: decision vector and solver statistics."""

    x: np.ndarray
    success: bool
    iterations: int
    solve_time_ms: float
    message: str


class _BufferedFunction:
    """A CasADi Function called through ``Function.buffer()`` with preallocated float arrays."""

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        self._buffer, self._trigger = function.buffer()
        self.inputs = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self.outputs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        for i, array in enumerate(self.inputs):
            self._buffer.set_arg(i, memoryview(array))
        for i, array in enumerate(self.outputs):
            self._buffer.set_res(i, memoryview(array))

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        for target, value in zip(self.inputs, args, strict=True):
            np.copyto(target, value)
        self._trigger()
        return self.outputs


class ProblemFunctions:
    """Compiled evaluation functions of one problem: cost by term and constraints at (x, p)."""

    def __init__(self, problem: ProblemDefinition, compiled: dict[str, ca.Function]) -> None:
        self.problem = problem
        self._evaluate = _BufferedFunction(compiled[f"{problem.name}_evaluate"])

    def evaluate(self, x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(cost per term, constraint values g ≥ 0); copies, safe to keep."""
        terms, g, _ = self._evaluate(x, p)
        return terms.copy(), g.copy()

    def evaluate_with_state(self, x: np.ndarray, p: np.ndarray):
        """(cost per term, g, rolled-out state: positions (3N,) or gimbal headings (N,))."""
        terms, g, state = self._evaluate(x, p)
        return terms.copy(), g.copy(), state.copy()


def _linearisation_functions(problem: ProblemDefinition) -> list[ca.Function]:
    """SX functions to compile: the condensed pieces of the linearisation, and the evaluation."""
    x, p, s = problem.x, problem.p, problem.state
    r = problem.residual_vector()
    # The QPs see the compact rows lower ≤ h ≤ upper (same feasible set as g ≥ 0, a third of
    # the rows: DAQP's work grows with the row count); the post-solve check uses every g row.
    g, lower, upper = problem.compact_rows()
    pieces = ca.Function("pieces", [x, s, p], [r, ca.jacobian(r, x), ca.jacobian(r, s), g,
                         ca.jacobian(g, x), ca.jacobian(g, s)])  # fmt: skip
    rollout = ca.Function("rollout", [x, p], [problem.state_of_inputs,
                          ca.jacobian(problem.state_of_inputs, x)])  # fmt: skip
    state, state_jacobian = rollout(x, p)
    weights = ca.substitute(problem.hessian_weight_vector(), s, state)
    r_value, jr_x, jr_s, g_value, jg_x, jg_s = pieces(x, state, p)
    # Condensed through the rolled-out state: d/dx = ∂/∂x + ∂/∂s · ds/dx (sparse products).
    jr = jr_x + ca.mtimes(jr_s, state_jacobian)
    hessian = ca.mtimes(jr.T, ca.mtimes(ca.diag(weights), jr))
    hessian = ca.densify(hessian) + GAUSS_NEWTON_REGULARISATION * ca.DM.eye(problem.n_x)
    lower, upper = (ca.substitute(bound, s, state) for bound in (lower, upper))
    outputs = [
        hessian,
        ca.mtimes(jr.T, r_value),
        jg_x + ca.mtimes(jg_s, state_jacobian),
        lower - g_value,
        upper - g_value,
        ca.sumsqr(r_value),
    ]
    linearise = ca.Function(f"{problem.name}_linearise", [x, p], outputs, {"cse": True})
    # The merit of a trial point alone (no derivatives): most trial points end the solve or are
    # rejected, and then their Jacobians would be thrown away.
    merit = ca.Function(
        f"{problem.name}_merit", [x, p], [outputs[3], outputs[4], outputs[5]], {"cse": True}
    )
    evaluate = ca.Function(
        f"{problem.name}_evaluate",
        [x, p],
        [problem.term_costs(), problem.constraints(), problem.state_of_inputs],
        {"cse": True},
    )
    return [linearise, merit, evaluate]


def compile_problems(problems: list[ProblemDefinition]) -> dict[str, dict[str, ca.Function]]:
    """Compile (or load from the cache) the problems' linearisation and evaluation functions.

    Returns, per problem name, its compiled functions; cold compiles run in parallel.
    """
    return compile_batches({p.name: _linearisation_functions(p) for p in problems})


class FastSolver:
    """Trust-region generalised Gauss-Newton SQP, stopped early, fused into one CasADi call.

    Each iteration solves the Gauss-Newton QP (qpOASES or DAQP) inside a box trust region
    (a share ``radius`` of each input's range) and accepts the candidate when the l1 merit
    ``J + penalty·Σ max(0, −g)`` falls by at least a tenth of what the QP model predicted. The
    candidate's merit comes from a derivative-free function; it is linearised only when it is
    accepted and the solve goes on (most candidates end the solve or are rejected). The radius
    shrinks on a poor step and grows on a good full step. It stops when an accepted step
    predicts less than ``tolerance``·max(J, ``cost_floor``) of further decrease or moves no
    input by more than ``step_tolerance`` of its range, or after ``max_iterations``. Finished
    iterations are skipped (CasADi ``Function.conditional``), so one buffered call runs only the
    iterations a solve needs (measured in docs/mpc.md: a fixed iteration count cycled between two
    plans on a third of the follower problems).
    """

    def __init__(
        self,
        problem: ProblemDefinition,
        compiled: dict[str, ca.Function],
        max_iterations: int = 15,
        constraint_margin: float = 1e-3,
        tolerance: float = 5e-4,
        step_tolerance: float = 1e-3,
        cost_floor: float = 1e-3,
        radius: float = 0.3,
        max_radius: float = 0.3,
        min_radius: float = 1e-3,
        penalty: float = 100.0,
        qp_solver: str = "daqp",
    ) -> None:
        """``constraint_margin`` (units of g, m) is asked of each linearised QP so that the
        curvature the linearisation misses does not push the final iterate below g = 0.
        ``radius``, ``max_radius``, ``min_radius``: initial, largest and smallest trust region
        as a share of each input's range (below ``min_radius`` the solve stops)."""
        self.problem = problem
        self.max_iterations = max_iterations
        linearise = compiled[f"{problem.name}_linearise"]
        merit_at = compiled[f"{problem.name}_merit"]
        n_x = problem.n_x
        x = ca.MX.sym("x", n_x)
        p = ca.MX.sym("p", problem.layout.size)
        lbx, ubx = ca.MX.sym("lbx", n_x), ca.MX.sym("ubx", n_x)
        hessian, gradient, jacobian_g, below, above, _ = linearise(x, p)
        rows = below.numel()

        def violation(below: ca.MX, above: ca.MX) -> ca.MX:
            """Σ max(0, lower − h) + max(0, h − upper) from the gaps lower − h, upper − h."""
            if rows == 0:
                return ca.MX(0.0)
            return ca.sum1(ca.fmax(0.0, below)) + ca.sum1(ca.fmax(0.0, -above))

        with quiet_stdout():
            qp = ca.conic(
                f"{problem.name}_qp",
                qp_solver,
                {"h": ca.Sparsity.dense(n_x, n_x), "a": jacobian_g.sparsity()},
                {"error_on_fail": False, **QP_OPTIONS[qp_solver]},
            )
        # The state carried from iteration to iteration: the iterate, its linearisation, its
        # merit, the radius, done flag, iteration count and the last step's size.
        data = [ca.MX.sym(name, e.sparsity()) for name, e in
                zip(("h", "gr", "a", "lo", "up"), (hessian, gradient, jacobian_g, below, above),
                    strict=True)]  # fmt: skip
        merit, radius_sym, done, count, last = (ca.MX.sym(name) for name in "mrdcl")
        state = [x, *data, merit, radius_sym, done, count, last]
        span = ubx - lbx
        low = ca.fmax(lbx - x, -radius_sym * span)
        high = ca.fmin(ubx - x, radius_sym * span)
        solution = qp(h=data[0], g=data[1], a=data[2], lba=data[3] + constraint_margin,
                      uba=data[4] - constraint_margin, lbx=low, ubx=high)  # fmt: skip
        # A failed QP may return anything: keep the step inside the trust box and the bounds.
        step = ca.fmin(ca.fmax(solution["x"], low), high)
        candidate = x + step
        c_below, c_above, c_cost = merit_at(candidate, p)
        c_merit = c_cost + penalty * violation(c_below, c_above)
        # Gauss-Newton model: J(x + s) ≈ J(x) + 2·(½ sᵀHs + gᵀs); the QP removes the violation.
        predicted = -2.0 * solution["cost"] + penalty * violation(data[3], data[4])
        ratio = (merit - c_merit) / ca.fmax(predicted, 1e-12)
        accept = ca.logic_and(ratio > 0.1, c_merit < ca.inf)
        size = ca.mmax(ca.fabs(step) / span)
        # Shrink to a quarter of a poor (or failed: NaN ratio) step; grow after a good full step.
        new_radius = ca.if_else(
            ratio >= 0.25,
            ca.if_else(ca.logic_and(ratio > 0.75, size > 0.9 * radius_sym),
                       ca.fmin(2.0 * radius_sym, max_radius), radius_sym),
            0.25 * size,
        )  # fmt: skip
        kept_merit = ca.if_else(accept, c_merit, merit)
        # Converged: the model predicts (almost) nothing more from a step inside the trust
        # region (a step cut by the region may only be small because the region is), or the
        # step itself is negligible.
        interior = size < 0.9 * radius_sym
        small = ca.logic_or(
            ca.logic_and(interior, predicted < tolerance * ca.fmax(kept_merit, cost_floor)),
            size < step_tolerance,
        )
        finished = ca.logic_or(small, new_radius < min_radius)
        # Linearise the accepted candidate only when another iteration will use it.
        at = ca.MX.sym("at", n_x)
        relinearise = ca.Function.conditional(
            f"{problem.name}_tr_relinearise",
            [ca.Function(f"{problem.name}_tr_at", [at, p, *data], list(linearise(at, p))[:5])],
            ca.Function(f"{problem.name}_tr_keep", [at, p, *data], data),
        )
        go_on = ca.logic_and(accept, ca.logic_not(finished))
        c_data = relinearise(ca.logic_not(go_on), candidate, p, *data)
        taken = [ca.if_else(accept, candidate, x), *c_data]
        iterate = ca.Function(
            f"{problem.name}_tr_iteration",
            [*state, p, lbx, ubx],
            [*taken, kept_merit, new_radius, finished, count + 1, size],
        )
        passthrough = ca.Function(f"{problem.name}_tr_done", [*state, p, lbx, ubx], state)
        skip_when_done = ca.Function.conditional(f"{problem.name}_tr_step", [iterate], passthrough)
        # The fused solve: linearise at the (clipped) warm start, then the iterations.
        x0 = ca.MX.sym("x0", n_x)
        start = ca.fmin(ca.fmax(x0, lbx), ubx)
        h0, gr0, a0, below0, above0, cost0 = linearise(start, p)
        values = [start, h0, gr0, a0, below0, above0, cost0 + penalty * violation(below0, above0),
                  ca.MX(radius), ca.MX(0.0), ca.MX(0.0), ca.MX(0.0)]  # fmt: skip
        done_at = 1 + len(data) + 2  # state = [x, *data, merit, radius, done, count, last]
        # Iterations 4.. come in blocks of 4, each skipped whole when done (a skipped step
        # still copies the state, ~1 µs).
        block_inputs = [*state, p, lbx, ubx]
        inner = state
        for _ in range(4):
            inner = skip_when_done(inner[done_at], *inner, p, lbx, ubx)
        block = ca.Function.conditional(
            f"{problem.name}_tr_block",
            [ca.Function(f"{problem.name}_tr_four", block_inputs, inner)],
            passthrough,
        )
        remaining = max_iterations
        while remaining > 0:
            if 4 <= remaining <= max_iterations - 3:
                values = block(values[done_at], *values, p, lbx, ubx)
                remaining -= 4
            else:
                values = skip_when_done(values[done_at], *values, p, lbx, ubx)
                remaining -= 1
        self._solve = _BufferedFunction(
            ca.Function(f"{problem.name}_fast", [x0, p, lbx, ubx],
                        [values[0], values[done_at + 1], values[done_at + 2]])
        )  # fmt: skip
        self._first_call = True

    def solve(
        self, x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, cold: bool = False
    ) -> RawSolution:
        """Iterate from ``x0`` until converged (``cold`` is accepted for the interface: the
        stopping rule already gives a seed far from the optimum its iterations);
        ``success`` means a finite result."""
        started = time.perf_counter()
        if self._first_call:  # creates the QP solver's memory (qpOASES prints a banner)
            with quiet_stdout():
                x, count, _ = self._solve(x0, p, lbx, ubx)
            self._first_call = False
        else:
            x, count, _ = self._solve(x0, p, lbx, ubx)
        elapsed_ms = (time.perf_counter() - started) * 1e3
        finite = bool(np.all(np.isfinite(x)))
        return RawSolution(x.copy(), finite, int(count[0]), elapsed_ms, "" if finite else "nan")


class IpoptSolver:
    """IPOPT on the SX problem (exact Hessian), warm-started from the given guess."""

    def __init__(self, problem: ProblemDefinition, tolerance: float = 1e-9, max_iter: int = 500):
        self.problem = problem
        nlp = {"x": problem.x, "p": problem.p, "f": problem.cost(), "g": problem.constraints()}
        options = {
            "print_time": False,
            "calc_lam_p": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": tolerance,
            "ipopt.acceptable_tol": tolerance * 10,
            "ipopt.max_iter": max_iter,
        }
        self._solver = ca.nlpsol(f"{problem.name}_ipopt", "ipopt", nlp, options)
        self._lbg = np.zeros(problem.n_g)
        self._ubg = np.full(problem.n_g, np.inf)

    def solve(
        self, x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, cold: bool = False
    ) -> RawSolution:
        """Solve to convergence (``cold`` is ignored); ``success`` is IPOPT's own verdict."""
        started = time.perf_counter()
        result = self._solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg)
        elapsed_ms = (time.perf_counter() - started) * 1e3
        stats = self._solver.stats()
        x = result["x"].full().ravel()
        return RawSolution(
            x,
            bool(stats["success"]) and bool(np.all(np.isfinite(x))),
            int(stats.get("iter_count", -1)),
            elapsed_ms,
            str(stats["return_status"]),
        )
