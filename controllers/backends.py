"""Checked solves: run a backend, verify the result, fall back, never raise into the run loop.

:class:`CheckedSolver` wraps one problem with its compiled evaluation, the fast solver (if the
backend is ``"fast"``) and IPOPT. After each solve the constraints ``g ≥ −tolerance`` and the
input bounds are checked on the returned plan; on a violation, a non-finite result or a solver
error it falls back to IPOPT, and if that fails too to the shifted previous plan (warm start).
Every outcome is counted in :class:`SolveCounters`.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from lightcrew.controllers.problems import (
    ProblemDefinition,
    camera_heading_problem,
    follower_position_problem,
    heading_problem,
    leader_position_problem,
)
from lightcrew.controllers.solvers import (
    FastSolver,
    IpoptSolver,
    ProblemFunctions,
    RawSolution,
    compile_problems,
)

LOGGER = logging.getLogger(__name__)
BACKENDS = ("fast", "ipopt")
CONSTRAINT_TOLERANCE = 1e-6
"""A returned plan may sit at most this far (m) below a hard constraint."""


@dataclass
class SolveCounters:
    """How the solves of a run ended, by status, plus solver exceptions caught."""

    by_status: Counter = field(default_factory=Counter)
    exceptions: int = 0

    @property
    def failures(self) -> int:
        return self.by_status["fallback_shifted"]


STATUS_RANK = {"ok": 0, "fallback_ipopt": 1, "fallback_shifted": 2}


@dataclass(frozen=True)
class CheckedOutcome:
    """A checked solve: the decision vector kept, its status and statistics."""

    x: np.ndarray
    status: str
    iterations: int
    solve_time_ms: float
    cost: float
    cost_by_term: dict[str, float]
    min_constraint: float
    relaxed_m: float = 0.0
    state: np.ndarray | None = None
    """The rolled-out state at ``x`` from the compiled check (positions (3N,) m or gimbal yaws
    (N,) rad), None when not evaluated."""


class CheckedSolver:
    """One problem with its backend, the IPOPT fallback and the post-solve check."""

    def __init__(
        self,
        problem: ProblemDefinition,
        compiled: dict,
        backend: str,
        counters: SolveCounters,
        fast_iterations: int = 15,
        qp_solver: str = "daqp",
        tolerance: float | None = None,
    ) -> None:
        """``fast_iterations``: the fast solver's most trust-region SQP iterations (it stops
        earlier once converged); ``qp_solver``: its QP solver inside CasADi; ``tolerance``: its
        stopping tolerance (None: :class:`FastSolver`'s default)."""
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, not {backend!r}")
        self.problem = problem
        self.backend = backend
        self.counters = counters
        self.functions = ProblemFunctions(problem, compiled)
        self.ipopt = IpoptSolver(problem)
        options = {} if tolerance is None else {"tolerance": tolerance}
        self.fast = (
            FastSolver(problem, compiled, fast_iterations, qp_solver=qp_solver, **options)
            if backend == "fast"
            else None
        )
        self._record = True
        self.validate = None

    def check(self, x: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray):
        """(passes, cost by term, min g, rolled-out state) of a candidate decision vector.

        Besides g ≥ −tolerance and the bounds, ``self.validate(x)`` (set by the caller, e.g. the
        exact clearance to every obstacle of the map, given ``x`` and the rolled-out state)
        must hold.
        """
        if not np.isfinite(x).all():
            return False, np.full(len(self.problem.term_names), np.nan), -np.inf, None
        terms, g, state = self.functions.evaluate_with_state(x, p)
        min_g = float(g.min()) if g.size else np.inf
        ok = (
            min_g >= -CONSTRAINT_TOLERANCE
            and bool((x >= lbx - 1e-7).all() and (x <= ubx + 1e-7).all())
            and math.isfinite(float(terms.sum()))
        )
        if ok and self.validate is not None:
            ok = bool(self.validate(x, state))
        return ok, terms, min_g, state

    def _run(self, solver, x0, p, lbx, ubx, cold=False) -> RawSolution | None:
        try:
            return solver.solve(x0, p, lbx, ubx, cold)
        except Exception as error:  # a solver failure must never end a run
            self.counters.exceptions += 1
            LOGGER.warning("%s: solver raised %s", self.problem.name, error)
            return None

    def solve(
        self,
        x0: np.ndarray,
        p: np.ndarray,
        lbx: np.ndarray,
        ubx: np.ndarray,
        record: bool = True,
        cold: bool = False,
        fallback: bool = True,
    ) -> CheckedOutcome:
        """Solve from the warm start ``x0`` (the shifted previous plan, also the last resort).

        ``record=False`` leaves the counters alone (the caller records the outcome it keeps);
        ``cold`` is passed to the solver (a seed far from the optimum); ``fallback=False``
        skips the IPOPT fallback of the fast backend (an optional extra candidate, such as a
        seed, whose failure only means it is not kept: ``fallback_shifted`` with ``x0``).
        """
        self._record = record
        x0 = np.clip(x0, lbx, ubx)
        elapsed_ms, iterations = 0.0, 0
        attempts = [(self.fast, "ok"), (self.ipopt, "fallback_ipopt")] if self.fast else [
            (self.ipopt, "ok")
        ]  # fmt: skip
        if not fallback:
            attempts = attempts[:1]
        for solver, status in attempts:
            raw = self._run(solver, x0, p, lbx, ubx, cold)
            if raw is None:
                continue
            elapsed_ms += raw.solve_time_ms
            iterations += raw.iterations
            ok, terms, min_g, state = self.check(raw.x, p, lbx, ubx)
            if ok:
                return self._outcome(raw.x, status, iterations, elapsed_ms, terms, min_g, state)
        _, terms, min_g, state = self.check(x0, p, lbx, ubx)
        return self._outcome(x0, "fallback_shifted", iterations, elapsed_ms, terms, min_g, state)

    def record(self, status: str) -> None:
        """Count one kept outcome."""
        self.counters.by_status[status] += 1

    def _outcome(self, x, status, iterations, elapsed_ms, terms, min_g, state) -> CheckedOutcome:
        if self._record:
            self.record(status)
        by_term = dict(zip(self.problem.term_names, terms.tolist(), strict=True))
        return CheckedOutcome(
            x, status, iterations, elapsed_ms, float(terms.sum()), by_term, float(min_g),
            state=state,
        )  # fmt: skip


_PROBLEM_CACHE: dict[tuple, tuple[ProblemDefinition, dict]] = {}


def build_problems(keys: list[tuple[str, int, int, int]]) -> dict[tuple, tuple]:
    """Build (once per process) and compile the problems ``(kind, N, n_others, obstacle_slots)``.

    Returns ``{key: (ProblemDefinition, compiled functions)}``. Problems do not depend on the
    scene (obstacles are parameters), so one set serves every mission; cold compiles run in
    parallel and land in the on-disk cache.
    """
    builders = {
        "leader_position": leader_position_problem,
        "follower_position": follower_position_problem,
        "follower_position_nearest": lambda n, o, s: follower_position_problem(n, o, s, True),
        "heading": lambda n, o, s: heading_problem(n),
        "camera_heading": lambda n, o, s: camera_heading_problem(n, o),
    }
    missing = {key: builders[key[0]](*key[1:]) for key in keys if key not in _PROBLEM_CACHE}
    if missing:
        compiled = compile_problems(list(missing.values()))
        for key, problem in missing.items():
            _PROBLEM_CACHE[key] = (problem, compiled[problem.name])
    return {key: _PROBLEM_CACHE[key] for key in keys}
