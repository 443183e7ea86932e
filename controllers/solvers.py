"""Solver backends for the MPC problems: a converged IPOPT reference and a fast compiled SQP.

Both take a :class:`~lightcrew.controllers.problems.ProblemDefinition` built once and are then
re-called with a parameter vector, an initial guess (the shifted previous plan) and input bounds.

* :class:`IpoptSolver` — ``nlpsol`` + IPOPT on the SX problem (exact Hessian), solved to a tight
  tolerance: the converged reference.
* :class:`FastSolver` — a fixed number (default 3) of generalised Gauss-Newton SQP iterations
  (JᵀWJ, W restoring the barriers' exact curvature, see ``avoidance.py``) fused into one
  CasADi function: the residual/constraint linearisation is generated as C and compiled with
  gcc (cached, :mod:`lightcrew.controllers.codegen_cache`), each QP is solved by qpOASES, and the
  whole thing is called through ``Function.buffer()`` (no per-call marshalling). Jacobians are
  condensed through the rolled-out positions ``s``, ``J = ∂r/∂x + ∂r/∂s · ds/dx`` (sparse
  products in the generated code, far smaller than differentiating through the rollout), and
  the compiled function returns the QP data JᵀWJ, Jᵀr, ∂g/∂x, g directly.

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
    r, g = problem.residual_vector(), problem.g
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
    outputs = [
        hessian,
        ca.mtimes(jr.T, r_value),
        jg_x + ca.mtimes(jg_s, state_jacobian),
        g_value,
    ]
    linearise = ca.Function(f"{problem.name}_linearise", [x, p], outputs, {"cse": True})
    evaluate = ca.Function(
        f"{problem.name}_evaluate",
        [x, p],
        [problem.term_costs(), problem.constraints(), problem.state_of_inputs],
        {"cse": True},
    )
    return [linearise, evaluate]


def compile_problems(problems: list[ProblemDefinition]) -> dict[str, dict[str, ca.Function]]:
    """Compile (or load from the cache) the problems' linearisation and evaluation functions.

    Returns, per problem name, its compiled functions; cold compiles run in parallel.
    """
    return compile_batches({p.name: _linearisation_functions(p) for p in problems})


class FastSolver:
    """Fixed-iteration Gauss-Newton SQP with qpOASES QPs, fused and called through a buffer."""

    def __init__(
        self,
        problem: ProblemDefinition,
        compiled: dict[str, ca.Function],
        iterations: int = 3,
        constraint_margin: float = 1e-3,
        cold_iterations: int = 10,
        step_tolerance: float = 0.02,
        trust_region: float = 0.3,
        qp_solver: str = "qpoases",
    ) -> None:
        """``constraint_margin`` (units of g, m) is asked of each linearised QP so that the
        curvature the linearisation misses does not push the final iterate below g = 0.
        ``cold_iterations``: the iteration count of :meth:`solve` with ``cold=True``, for seeds
        far from the optimum; a warm solve whose last step is still larger than
        ``step_tolerance`` (∞-norm, input units) also continues with them."""
        self.problem = problem
        self.iterations = iterations
        linearise = compiled[f"{problem.name}_linearise"]
        n_x = problem.n_x
        x0 = ca.MX.sym("x0", n_x)
        p = ca.MX.sym("p", problem.layout.size)
        lbx = ca.MX.sym("lbx", n_x)
        ubx = ca.MX.sym("ubx", n_x)
        # A box trust region: no input moves by more than this share of its range per
        # iteration, which bounds the error of the linearised constraints (no line search).
        trust = trust_region * (ubx - lbx)

        def gauss_newton_qp(x: ca.MX) -> dict[str, ca.MX]:
            hessian, gradient, jacobian_g, g = linearise(x, p)
            return {
                "h": hessian,
                "g": gradient,
                "a": jacobian_g,
                "lba": constraint_margin - g,
                "lbx": ca.fmax(lbx - x, -trust),
                "ubx": ca.fmin(ubx - x, trust),
            }

        with quiet_stdout():
            qp = ca.conic(
                f"{problem.name}_qp",
                qp_solver,
                {"h": ca.Sparsity.dense(n_x, n_x), "a": gauss_newton_qp(x0)["a"].sparsity()},
                {"error_on_fail": False, **QP_OPTIONS[qp_solver]},
            )

        def fused(count: int) -> _BufferedFunction:
            x, step = x0, x0
            for _ in range(count):
                step = qp(uba=ca.inf, **gauss_newton_qp(x))["x"]
                x = x + step
            last_step = ca.norm_inf(step)
            return _BufferedFunction(
                ca.Function(f"{problem.name}_fast{count}", [x0, p, lbx, ubx], [x, last_step])
            )

        self.cold_iterations = cold_iterations
        self.step_tolerance = step_tolerance
        self._solve = fused(iterations)
        self._solve_cold = fused(cold_iterations)
        self._first_calls = {id(self._solve), id(self._solve_cold)}

    def _call(self, function: _BufferedFunction, *args: np.ndarray) -> list[np.ndarray]:
        """Call a fused function; its first call creates the qpOASES memory (and banner)."""
        if id(function) not in self._first_calls:
            return function(*args)
        with quiet_stdout():
            result = function(*args)
        self._first_calls.discard(id(function))
        return result

    def solve(
        self, x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, cold: bool = False
    ) -> RawSolution:
        """Run the fixed iterations from ``x0``; ``success`` means a finite result."""
        started = time.perf_counter()
        x, last_step = self._call(self._solve_cold if cold else self._solve, x0, p, lbx, ubx)
        iterations = self.cold_iterations if cold else self.iterations
        if not cold and last_step[0] > self.step_tolerance:
            # Still moving after the fixed iterations (a transient): continue from there.
            x, last_step = self._call(self._solve_cold, x.copy(), p, lbx, ubx)
            iterations += self.cold_iterations
        elapsed_ms = (time.perf_counter() - started) * 1e3
        finite = bool(np.all(np.isfinite(x)))
        return RawSolution(x.copy(), finite, iterations, elapsed_ms, "" if finite else "nan")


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
