"""The anytime search of one plan (SBPL's `Search`): build OPEN at the start, improve the path
pass by pass (greedy, guided, ARA*, proof) between looks at the budgets, read the plan back.
`planners.search.arastar.plan` checks the input and runs an `AnytimeSearch`; its module
docstring describes the passes and the bound. The compiled loop is
`planners.search.kernels.improve`, the steps between passes `planners.search.open_list`, the
read-back `planners.search.reconstruct`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from atc_env.airspace import in_goal_region
from atc_env.costs import Cost
from planners.heuristics.kernels import (
    H_DUBINS_SCALE,
    H_GUIDE_ON,
    dubins_heuristic,
    full_heuristic,
    greedy_guide,
    heuristic_params,
    length_bound,
)
from planners.primitives import primitive_offsets, sample_chords
from planners.search.budgets import guided_deadline, proof_start
from planners.search.cells import table_slot
from planners.search.config import PlannerConfig
from planners.search.heap import open_key
from planners.search.kernels import improve
from planners.search.memory import SearchArrays
from planners.search.open_list import lower_bound, refresh, rekey
from planners.search.reconstruct import (
    pass_record,
    plan_actions,
    proven_bound,
    rollout,
    start_in_region,
)
from planners.search.result import PassRecord, PlanResult
from planners.search.slots import (
    CHUNK_DONE,
    EXHAUSTED,
    EXPANSIONS,
    F_EPS,
    F_INCUMBENT,
    F_WEIGHT,
    FULL,
    GOAL_K,
    GOAL_PARENT,
    H_FULL,
    HEAP_N,
    L_CEILING,
    L_FLOOR,
    L_RADIUS,
    L_RES,
    N_LAT,
    N_REC,
    PASS_DONE,
    REOPEN,
)


class AnytimeSearch:
    """One plan: build OPEN, improve the path pass by pass, reconstruct (SBPL's `Search`)."""

    def __init__(
        self, start: np.ndarray, goal: np.ndarray, cost: Cost, config: PlannerConfig, t0: float
    ) -> None:
        self.clock0 = time.perf_counter()
        self.start, self.goal, self.cost, self.config, self.t0 = start, goal, cost, config, t0
        self.model = config.model
        self.offsets = primitive_offsets(self.model, self.model.samples)
        self.seg = sample_chords(self.offsets)
        self.timed = cost.time_dependent
        self.cost_on = cost.routing is not None or cost.time_dependent
        self.arrays = cost.arrays()
        res, air = config.lattice.resolution, config.airspace
        self.lat = np.zeros(N_LAT)
        self.lat[L_RES : L_RES + 4] = res
        self.lat[L_RADIUS], self.lat[L_FLOOR], self.lat[L_CEILING] = (
            air.radius,
            air.floor,
            air.ceiling,
        )
        self.greedy = config.greedy_first_pass and cost.routing is not None
        # the guided pass is still to come (its guides come from the cost-to-go tables)
        self.guided_todo = (
            list(config.guided_eps) if config.guided_pass and cost.routing is not None else []
        )
        self.in_guided = False
        self.guided_eps = config.greedy_eps  # the weight of the guided pass under way
        self.guided_until = (
            np.iinfo(np.int64).max,
            math.inf,
        )  # expansions, seconds: its share ends there
        self.proof_from = proof_start(config)  # expansions, seconds: the proof pass starts there
        self.proving = False  # the proof pass (at eps_final) is under way
        self.passes: list[PassRecord] = []
        self.finished_eps = math.inf  # inflation of the last finished pass
        self.heuristic_seconds = 0.0

    # --- the loop ---------------------------------------------------------------------------

    def run(self) -> PlanResult:
        if _inside(self.start, self.goal, np.asarray(self.config.goal_tolerance)):
            return start_in_region(self.start, self.t0, self._elapsed(), self.model)
        self._build_heuristic()
        try:
            if not self._build_open():  # e.g. a height band the model cannot climb to
                return PlanResult.failure(self.model, "exhausted", 0, self._elapsed())
            status = self._improve_until_done()
            return self._reconstruct(status)
        finally:
            self.search.release()

    def _improve_until_done(self) -> str:
        """Run passes until the last one finishes or a budget ends; -> the plan's status."""
        cfg, s = self.config, self.search
        budget = cfg.max_expansions if cfg.max_expansions is not None else np.iinfo(np.int64).max
        while True:
            to_proof = self.proof_from[0] - s.ctr[EXPANSIONS]  # stop there once, to start the proof
            step = int(
                min(
                    cfg.chunk,
                    budget - s.ctr[EXPANSIONS],
                    self.guided_until[0] - s.ctr[EXPANSIONS],
                    to_proof if to_proof > 0 else cfg.chunk,
                )
            )
            code = self._improve_path(max(step, 0))
            if code == CHUNK_DONE and self._proof_due():
                # every pass stops at the proof share, its solution the incumbent: a greedy or
                # guided pass is recorded with the bound it proved, then the proof pass starts
                if not self.greedy:
                    self._start_proof_pass()
                elif done := self._finish_pass(exhausted=False):
                    return done
                continue
            solved = code == PASS_DONE or (code == EXHAUSTED and math.isfinite(s.fctr[F_INCUMBENT]))
            # the guided pass ends at its share of the budget, keeping what it improved
            share_spent = (
                s.ctr[EXPANSIONS] >= self.guided_until[0] or self._elapsed() >= self.guided_until[1]
            )
            if solved or (self.in_guided and share_spent and math.isfinite(s.fctr[F_INCUMBENT])):
                done = self._finish_pass(exhausted=code == EXHAUSTED)
                if done:
                    return done
                continue
            if (
                self.in_guided and share_spent
            ):  # its share is gone and it found nothing: ARA* proper
                self._end_guided_pass()
                continue
            if code == EXHAUSTED:
                return "exhausted"
            if code == FULL:
                return "memory"
            if cfg.time_limit is not None and self._elapsed() >= cfg.time_limit:
                return "time"
            if s.ctr[EXPANSIONS] >= budget:
                return "expansions"

    # --- the named steps ----------------------------------------------------------------------

    def _build_heuristic(self) -> None:
        t = time.perf_counter()
        self.hp, self.grid3d, self.heading, self.guide, self.guide3d = heuristic_params(
            self.start, self.goal, self.cost, self.config
        )
        self.heuristic_seconds = time.perf_counter() - t

    def _build_open(self) -> bool:
        """OPEN holds the start; False when the start's bound is infinite (unreachable)."""
        cfg, start = self.config, self.start
        s = self.search = SearchArrays(self._capacity(), self.timed)
        s.rs[0] = start
        s.rg[0], s.rparent[0], s.raction[0], s.rdepth[0] = 0.0, -1, -1, 0
        s.rh[0] = full_heuristic(*start, self.hp, self.grid3d, self.heading)
        s.rlen[0] = max(
            length_bound(*start, self.hp),
            dubins_heuristic(*start, self.hp) / self.hp[H_DUBINS_SCALE],
        )
        if self.guided_todo and not self.greedy:  # no metre-priced pass first: guide from the start
            self._enter_guided()
            s.rlen[0] = greedy_guide(*start, self.hp, self.guide, self.guide3d)
        if not math.isfinite(s.rh[0]):
            return False
        s.rflag[0] = H_FULL
        s.rclosed[0] = -1
        mask = np.int64(s.table.shape[0] - 1)
        key = cfg.lattice.key(start[None])[0]
        s.table[table_slot(s.table, s.rdepth, key, 0, self.timed, mask)] = (key, 1)  # record 0, + 1
        s.ctr[N_REC] = 1
        s.ctr[HEAP_N] = 1
        s.ctr[GOAL_PARENT] = -1
        eps = (
            (self.guided_eps if self.in_guided else cfg.greedy_eps)
            if self.greedy
            else cfg.eps_initial
        )
        weight = 0.0
        if self.greedy:  # the guide is in cost units already; metres are priced at 1 + default
            weight = 1.0 if self.hp[H_GUIDE_ON] else 1.0 + self.cost.routing.unseen
        s.fctr[F_EPS], s.fctr[F_WEIGHT] = eps, weight
        s.heap[0] = (open_key(0.0, s.rh[0], s.rlen[0], eps, weight), 0.0, 0.0)
        s.ctr[REOPEN] = 1 if (eps <= cfg.eps_final and not self.greedy) else 0
        return True

    def _capacity(self) -> int:
        """Records to allocate: an expansion adds at most one per primitive, so an expansion
        budget bounds them; never more than `max_records`. Allocated once, untouched pages
        cost nothing (`SearchArrays`), and a search that never grows never copies."""
        cfg = self.config
        if cfg.max_expansions is None:
            return cfg.max_records
        return int(min(cfg.max_records, max(64, cfg.max_expansions * self.offsets.shape[0] + 1)))

    def _improve_path(self, step: int) -> int:
        s = self.search
        return improve(
            s.rs,
            s.rg,
            s.rh,
            s.rlen,
            s.rparent,
            s.raction,
            s.rdepth,
            s.rflag,
            s.rclosed,
            s.table,
            s.heap,
            s.incons,
            s.ctr,
            s.fctr,
            step,
            self.offsets,
            self.seg,
            self.lat,
            self.hp,
            self.grid3d,
            self.heading,
            self.guide,
            self.guide3d,
            self.t0,
            self.model.dt,
            self.timed,
            self.cost_on,
            *self.arrays,
        )

    def _finish_pass(self, exhausted: bool) -> str:
        """Record the finished pass; start the next one. -> a final status, or "" to go on."""
        cfg, s = self.config, self.search
        eps = float(s.fctr[F_EPS])
        if self.greedy:
            # A greedy pass proves only cost / min(g + h); then the guided pass, then ARA* proper.
            lower = lower_bound(s)
            proven = max(s.fctr[F_INCUMBENT] / lower, 1.0) if lower > 0 else math.inf
            self.passes.append(pass_record(s, 1.0 if exhausted else proven, self._elapsed()))
            if exhausted:
                self.finished_eps = 1.0
                return "exhausted"
            if cfg.max_passes is not None and len(self.passes) >= cfg.max_passes:
                return "passes"
            if self.guided_todo and not self._proof_due():
                self._start_guided_pass()
                return ""
            self._leave_greedy()
            next_eps = cfg.eps_initial
            if cfg.eps_below_bound:
                next_eps = max(cfg.eps_final, min(next_eps, proven - cfg.eps_decrement))
        else:
            self.passes.append(pass_record(s, eps, self._elapsed()))
            self.finished_eps = eps
            if exhausted:
                self.finished_eps = 1.0  # every state was expanded: nothing cheaper remains
                return "exhausted"
            if eps <= cfg.eps_final:
                return "optimal"
            next_eps = max(cfg.eps_final, min(eps - cfg.eps_decrement, eps * cfg.eps_factor))
            if cfg.eps_below_bound:
                lower = lower_bound(s)
                if lower > 0:
                    next_eps = max(
                        cfg.eps_final,
                        min(next_eps, s.fctr[F_INCUMBENT] / lower - cfg.eps_decrement),
                    )
        if cfg.max_passes is not None and len(self.passes) >= cfg.max_passes:
            return "passes"
        if self._proof_due():
            self._start_proof_pass()
            return ""
        rekey(s, next_eps, 0.0, next_eps <= cfg.eps_final)
        return ""

    def _proof_due(self) -> bool:
        """The budget's proof share is reached, a solution is there to prove, and no pass at
        eps_final is under way (nor about to start)."""
        s = self.search
        # the record arrays count too: a long clocked plan fills them before its clock ends
        full = (
            self.config.proof_share > 0.0
            and s.ctr[N_REC] >= (1.0 - self.config.proof_share) * s.capacity
        )
        reached = (
            s.ctr[EXPANSIONS] >= self.proof_from[0] or self._elapsed() >= self.proof_from[1] or full
        )
        inflated = self.greedy or s.fctr[F_EPS] > self.config.eps_final
        return reached and inflated and not self.proving and math.isfinite(s.fctr[F_INCUMBENT])

    def _start_proof_pass(self) -> None:
        """OPEN and INCONS re-keyed for one pass at eps_final (A*), which raises min(g + h) over
        OPEN, the plan's proven bound, fastest; its improvements stay the incumbent."""
        s, cfg = self.search, self.config
        self.proving = True
        rekey(s, cfg.eps_final, 0.0, True)

    def _start_guided_pass(self) -> None:
        """OPEN and INCONS re-keyed g + greedy_eps max(h, guide) (the guide in cost units)."""
        s = self.search
        self._enter_guided()
        refresh(s, self.hp, self.guide, self.guide3d)
        rekey(s, self.guided_eps, 1.0, False)

    def _end_guided_pass(self) -> None:
        """Leave a guided pass that found no solution: OPEN re-keyed for the first ARA* pass."""
        s, cfg = self.search, self.config
        self._leave_greedy()
        rekey(s, cfg.eps_initial, 0.0, cfg.eps_initial <= cfg.eps_final)

    def _enter_guided(self) -> None:
        """Guides on, and the pass's share of the budgets from now."""
        cfg, done = self.config, int(self.search.ctr[EXPANSIONS])
        self.greedy = self.in_guided = True
        self.guided_eps = self.guided_todo.pop(0)
        self.hp[H_GUIDE_ON] = 1.0
        self.guided_until = guided_deadline(cfg, done, self._elapsed())

    def _leave_greedy(self) -> None:
        """Greedy (and guided) passes over: guides off, no share left to watch."""
        self.greedy = self.in_guided = False
        self.guided_until = (np.iinfo(np.int64).max, math.inf)
        self.hp[H_GUIDE_ON] = 0.0

    def _reconstruct(self, status: str) -> PlanResult:
        s = self.search
        seconds = self._elapsed()
        expansions = int(s.ctr[EXPANSIONS])
        if not math.isfinite(s.fctr[F_INCUMBENT]):
            return PlanResult.failure(
                self.model, status, expansions, seconds, self.heuristic_seconds
            )
        bound = proven_bound(s, status, self.finished_eps)
        # an interrupted pass that improved the solution (an interrupted greedy pass proves
        # only the bound from OPEN, not its eps)
        best = pass_record(s, bound if self.greedy else float(s.fctr[F_EPS]), seconds)
        if not self.passes or best.cost < self.passes[-1].cost:
            self.passes.append(best)
        states, times = rollout(s, self.offsets, self.model, self.t0)
        actions = plan_actions(s)
        return PlanResult(
            states,
            actions,
            times,
            float(s.fctr[F_INCUMBENT]),
            float(bound),
            expansions,
            seconds,
            False,
            self.passes,
            self.passes[0].seconds,
            int(s.ctr[GOAL_K]),
            status,
            self.model,
            self.heuristic_seconds,
        )

    # --- helpers -------------------------------------------------------------------------------

    def _elapsed(self) -> float:
        return time.perf_counter() - self.clock0


def _inside(state: np.ndarray, goal: np.ndarray, tol: np.ndarray) -> bool:
    return bool(in_goal_region(state, goal, tol))
