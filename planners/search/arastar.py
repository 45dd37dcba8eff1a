"""ARA* (Likhachev, Gordon & Thrun 2004) over the Dubins airplane primitives, compiled with numba.

`plan(start, goal, cost, config)` is the whole public surface; `planners.search.config.PlannerConfig`
holds every setting. The search, in the manner of Hybrid A*:
- States are continuous and propagated exactly; the lattice cell (`atc_env.dynamics.Lattice`,
  125 m, 125 m, 50 m, 0.05 rad), plus the step depth when the cost depends on time, only
  detects duplicates (`planners.search.cells`).
- Edge cost: the sum over the primitive's `samples` sample intervals of the exact 3-D chord
  between consecutive sample points times (1 + J) at the interval's end, exactly the rule of
  `Cost.path_cost` on `PlanResult.dense()`.
- Goal region (default +-500 m, +-500 m, +-25 m, +-0.125 rad) tested at every sample point;
  the path ends at the first sample inside (the last action of a plan is flown for
  `final_samples` of its `samples` sample intervals). Successors outside the airspace
  (`atc_env.airspace`) are dropped, so every plan is one the environments let an agent fly.
- Heuristic: `planners.heuristics.kernels` (admissible lower bounds combined by max, with the
  heading-aware cost-to-go under a routing cost by default). Ties in f = g + eps h go to the
  larger g.
- Greedy first pass (under a routing cost, by default): keyed g + greedy_eps max(h, (1 +
  default) L), L the metres still to fly. Off the learned corridors every metre costs ~101, so
  pricing the metres to go at that rate finds a first solution like the path-length planner
  does. It proves only cost / min over OPEN and INCONS of (g + h) (recorded as that pass's
  epsilon).
- Guided passes (`guided_eps`, one pass per weight): keyed g + w max(h, guide), the guide the
  cost-to-go tables' estimate along the learned corridors; each starts with the best solution
  so far as its incumbent, so it can only improve on it.
- ARA* passes from eps_initial down to eps_final (with `eps_below_bound`, each starting no
  higher than one step below the bound proven so far); states improved after their expansion wait
  in INCONS and join OPEN at the next pass. The last pass (eps = 1) re-opens them instead, so
  it is plain A* with re-expansions, optimal with the cell-wise (not consistent) bounds.
- Budgets: the compiled loop runs chunks of expansions; Python checks the wall clock between
  chunks. An expansion budget makes a plan deterministic.

The proven bound `epsilon` is min(eps of the last finished pass, cost / min over OPEN and
INCONS of g + h) (as SBPL reports it). Like every Hybrid A*, the optimum it refers to is that
of the search with cell-wise replacement; on a lattice fine enough that only identical states
share a cell, it is the exact optimum over primitive sequences (tests check this against a
plain Dijkstra).
"""

from __future__ import annotations

import math
import time

import numpy as np

from atc_env.airspace import Airspace, in_goal_region
from atc_env.costs import Cost, SeparationCylinders
from atc_env.routing import PAPER_ROUTING_RESOLUTION, RoutingGrid
from atc_env.grid import Grid, wrap_angle
from planners.heuristics.kernels import (
    H_DUBINS_SCALE,
    H_GUIDE_ON,
    dubins_heuristic,
    full_heuristic,
    greedy_guide,
    heuristic_params,
    length_bound,
)
from planners.search import kernels as sk
from planners.search.budgets import guided_deadline, proof_start
from planners.search.cells import table_slot
from planners.search.config import PlannerConfig
from planners.search.heap import open_key
from planners.search.memory import SearchArrays
from planners.primitives import primitive_offsets, rotate_offsets, sample_chords
from planners.search.result import PassRecord, PlanResult

__all__ = ["check_cost", "heuristic", "plan", "planner_config"]


def plan(
    start: np.ndarray,
    goal: np.ndarray,
    cost: Cost | None = None,
    config: PlannerConfig | None = None,
    *,
    t0: float = 0.0,
    **settings,
) -> PlanResult:
    """Plan from `start` to the region around `goal` (states (x, y, z, phi), m and rad).

    `config` defaults to the search settings the cost carries (a trained model's, from
    `irl.load_cost`) or `PlannerConfig()`; keyword `settings` override single fields
    (`time_limit=5.0`, `max_expansions=150_000`, ...). `t0` is the UNIX time of the start (for
    a separation cost). Returns the best solution found within the budgets, or a result with
    `timed_out` and no states.
    """
    cost = check_cost(cost)
    config = planner_config(cost, config, **settings)
    start = _check_state("start", start, config.airspace)
    goal = _check_state("goal", goal, config.airspace)
    if not (isinstance(t0, (int, float, np.floating, np.integer)) and math.isfinite(t0)):
        raise ValueError(f"t0 must be a finite UNIX time in seconds, got {t0!r}")
    _warm_up()
    return _AnytimeSearch(start, goal, cost, config, float(t0)).run()


def planner_config(
    cost: Cost | None, config: PlannerConfig | None = None, **settings
) -> PlannerConfig:
    """The configuration `plan` uses: `config`, else the cost's search settings, else the
    defaults; then `settings` applied.  One place builds planner settings."""
    if config is None:
        carried = getattr(cost, "planner_settings", None) if cost is not None else None
        config = PlannerConfig.from_json(dict(carried)) if carried else PlannerConfig()
    elif not isinstance(config, PlannerConfig):
        raise ValueError(
            f"config must be a planners.search.config.PlannerConfig, got {type(config).__name__}"
        )
    return config.replace(**settings) if settings else config


def heuristic(
    states: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    cost: Cost | None = None,
    config: PlannerConfig | None = None,
    **settings,
) -> np.ndarray:
    """The planner's heuristic (a lower bound of the cost to the region) at states.  (N, 4) -> (N,)"""
    cost = check_cost(cost)
    config = planner_config(cost, config, **settings)
    hp, grid3d, heading, _, _ = heuristic_params(
        np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64), cost, config
    )
    s = np.atleast_2d(np.asarray(states, dtype=np.float64))
    return np.array(
        [full_heuristic(r[0], r[1], r[2], float(wrap_angle(r[3])), hp, grid3d, heading) for r in s]
    )


class _AnytimeSearch:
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
        self.lat = np.zeros(sk.N_LAT)
        self.lat[sk.L_RES : sk.L_RES + 4] = res
        self.lat[sk.L_RADIUS], self.lat[sk.L_FLOOR], self.lat[sk.L_CEILING] = (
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
            return PlanResult(
                self.start[None].copy(),
                np.empty(0, dtype=np.int64),
                np.array([self.t0]),
                0.0,
                1.0,
                0,
                self._elapsed(),
                False,
                [],
                0.0,
                self.model.samples,
                "optimal",
                self.model,
            )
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
            to_proof = (
                self.proof_from[0] - s.ctr[sk.EXPANSIONS]
            )  # stop there once, to start the proof
            step = int(
                min(
                    cfg.chunk,
                    budget - s.ctr[sk.EXPANSIONS],
                    self.guided_until[0] - s.ctr[sk.EXPANSIONS],
                    to_proof if to_proof > 0 else cfg.chunk,
                )
            )
            code = self._improve_path(max(step, 0))
            if code == sk.CHUNK_DONE and self._proof_due():
                # every pass stops at the proof share, its solution the incumbent: a greedy or guided
                # pass is recorded with the bound it proved, then the proof pass starts
                if not self.greedy:
                    self._start_proof_pass()
                elif done := self._finish_pass(exhausted=False):
                    return done
                continue
            solved = code == sk.PASS_DONE or (
                code == sk.EXHAUSTED and math.isfinite(s.fctr[sk.F_INCUMBENT])
            )
            # the guided pass ends at its share of the budget, keeping what it improved
            share_spent = (
                s.ctr[sk.EXPANSIONS] >= self.guided_until[0]
                or self._elapsed() >= self.guided_until[1]
            )
            if solved or (self.in_guided and share_spent and math.isfinite(s.fctr[sk.F_INCUMBENT])):
                done = self._finish_pass(exhausted=code == sk.EXHAUSTED)
                if done:
                    return done
                continue
            if (
                self.in_guided and share_spent
            ):  # its share is gone and it found nothing: ARA* proper
                self._end_guided_pass()
                continue
            if code == sk.EXHAUSTED:
                return "exhausted"
            if code == sk.FULL:
                return "memory"
            if cfg.time_limit is not None and self._elapsed() >= cfg.time_limit:
                return "time"
            if s.ctr[sk.EXPANSIONS] >= budget:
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
        s.rflag[0] = sk.H_FULL
        s.rclosed[0] = -1
        mask = np.int64(s.table.shape[0] - 1)
        key = cfg.lattice.key(start[None])[0]
        s.table[table_slot(s.table, s.rdepth, key, 0, self.timed, mask)] = (key, 1)  # record 0, + 1
        s.ctr[sk.N_REC] = 1
        s.ctr[sk.HEAP_N] = 1
        s.ctr[sk.GOAL_PARENT] = -1
        eps = (
            (self.guided_eps if self.in_guided else cfg.greedy_eps)
            if self.greedy
            else cfg.eps_initial
        )
        weight = 0.0
        if self.greedy:  # the guide is in cost units already; metres are priced at 1 + default
            weight = 1.0 if self.hp[H_GUIDE_ON] else 1.0 + self.cost.routing.unseen
        s.fctr[sk.F_EPS], s.fctr[sk.F_WEIGHT] = eps, weight
        s.heap[0] = (open_key(0.0, s.rh[0], s.rlen[0], eps, weight), 0.0, 0.0)
        s.ctr[sk.REOPEN] = 1 if (eps <= cfg.eps_final and not self.greedy) else 0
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
        return sk.improve(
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
        eps = float(s.fctr[sk.F_EPS])
        if self.greedy:
            # A greedy pass proves only cost / min(g + h); then the guided pass, then ARA* proper.
            lower = self._lower_bound()
            proven = max(s.fctr[sk.F_INCUMBENT] / lower, 1.0) if lower > 0 else math.inf
            self.passes.append(self._pass_record(1.0 if exhausted else proven))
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
            self.passes.append(self._pass_record(eps))
            self.finished_eps = eps
            if exhausted:
                self.finished_eps = 1.0  # every state was expanded: nothing cheaper remains
                return "exhausted"
            if eps <= cfg.eps_final:
                return "optimal"
            next_eps = max(cfg.eps_final, min(eps - cfg.eps_decrement, eps * cfg.eps_factor))
            if cfg.eps_below_bound:
                lower = self._lower_bound()
                if lower > 0:
                    next_eps = max(
                        cfg.eps_final,
                        min(next_eps, s.fctr[sk.F_INCUMBENT] / lower - cfg.eps_decrement),
                    )
        if cfg.max_passes is not None and len(self.passes) >= cfg.max_passes:
            return "passes"
        if self._proof_due():
            self._start_proof_pass()
            return ""
        sk.next_pass(
            s.rg,
            s.rh,
            s.rlen,
            s.rflag,
            s.rclosed,
            s.heap,
            s.incons,
            s.ctr,
            s.fctr,
            next_eps,
            0.0,
            next_eps <= cfg.eps_final,
        )
        return ""

    def _proof_due(self) -> bool:
        """The budget's proof share is reached, a solution is there to prove, and no pass at
        eps_final is under way (nor about to start)."""
        s = self.search
        # the record arrays count too: a long clocked plan fills them before its clock ends
        full = (
            self.config.proof_share > 0.0
            and s.ctr[sk.N_REC] >= (1.0 - self.config.proof_share) * s.capacity
        )
        reached = (
            s.ctr[sk.EXPANSIONS] >= self.proof_from[0]
            or self._elapsed() >= self.proof_from[1]
            or full
        )
        inflated = self.greedy or s.fctr[sk.F_EPS] > self.config.eps_final
        return reached and inflated and not self.proving and math.isfinite(s.fctr[sk.F_INCUMBENT])

    def _start_proof_pass(self) -> None:
        """OPEN and INCONS re-keyed for one pass at eps_final (A*), which raises min(g + h) over
        OPEN, the plan's proven bound, fastest; its improvements stay the incumbent."""
        s, cfg = self.search, self.config
        self.proving = True
        sk.next_pass(
            s.rg,
            s.rh,
            s.rlen,
            s.rflag,
            s.rclosed,
            s.heap,
            s.incons,
            s.ctr,
            s.fctr,
            cfg.eps_final,
            0.0,
            True,
        )

    def _start_guided_pass(self) -> None:
        """OPEN and INCONS re-keyed g + greedy_eps max(h, guide) (the guide in cost units)."""
        s = self.search
        self._enter_guided()
        sk.refresh_guides(
            s.rs, s.rlen, s.rflag, s.heap, s.incons, s.ctr, self.hp, self.guide, self.guide3d
        )
        sk.next_pass(
            s.rg,
            s.rh,
            s.rlen,
            s.rflag,
            s.rclosed,
            s.heap,
            s.incons,
            s.ctr,
            s.fctr,
            self.guided_eps,
            1.0,
            False,
        )

    def _end_guided_pass(self) -> None:
        """Leave a guided pass that found no solution: OPEN re-keyed for the first ARA* pass."""
        s, cfg = self.search, self.config
        self._leave_greedy()
        sk.next_pass(
            s.rg,
            s.rh,
            s.rlen,
            s.rflag,
            s.rclosed,
            s.heap,
            s.incons,
            s.ctr,
            s.fctr,
            cfg.eps_initial,
            0.0,
            cfg.eps_initial <= cfg.eps_final,
        )

    def _enter_guided(self) -> None:
        """Guides on, and the pass's share of the budgets from now."""
        cfg, done = self.config, int(self.search.ctr[sk.EXPANSIONS])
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
        expansions = int(s.ctr[sk.EXPANSIONS])
        if not math.isfinite(s.fctr[sk.F_INCUMBENT]):
            return PlanResult.failure(
                self.model, status, expansions, seconds, self.heuristic_seconds
            )
        bound = self.finished_eps
        if status not in ("optimal", "exhausted"):
            lower = self._lower_bound()
            bound = (
                min(self.finished_eps, s.fctr[sk.F_INCUMBENT] / lower)
                if lower > 0
                else self.finished_eps
            )
        bound = max(bound, 1.0)
        # an interrupted pass that improved the solution (an interrupted greedy pass proves
        # only the bound from OPEN, not its eps)
        best = self._pass_record(bound if self.greedy else float(s.fctr[sk.F_EPS]), seconds)
        if not self.passes or best.cost < self.passes[-1].cost:
            self.passes.append(best)
        states, times = self._rollout()
        actions = self._actions()
        return PlanResult(
            states,
            actions,
            times,
            float(s.fctr[sk.F_INCUMBENT]),
            float(bound),
            expansions,
            seconds,
            False,
            self.passes,
            self.passes[0].seconds,
            int(s.ctr[sk.GOAL_K]),
            status,
            self.model,
            self.heuristic_seconds,
        )

    # --- helpers -------------------------------------------------------------------------------

    def _elapsed(self) -> float:
        return time.perf_counter() - self.clock0

    def _lower_bound(self) -> float:
        s = self.search
        return sk.open_lower_bound(s.rg, s.rh, s.rflag, s.heap, s.incons, s.ctr)

    def _actions(self) -> np.ndarray:
        _, actions = self.search.path(int(self.search.ctr[sk.GOAL_PARENT]))
        return np.array(actions + [int(self.search.ctr[sk.GOAL_ACTION])], dtype=np.int64)

    def _pass_record(self, eps: float, seconds: float | None = None) -> PassRecord:
        s = self.search
        return PassRecord(
            float(eps),
            float(s.fctr[sk.F_INCUMBENT]),
            self._elapsed() if seconds is None else seconds,
            int(s.ctr[sk.EXPANSIONS]),
            self._actions(),
            int(s.ctr[sk.GOAL_K]),
        )

    def _rollout(self) -> tuple[np.ndarray, np.ndarray]:
        """States of the best path (records, then the truncated last primitive) and their times."""
        s, model = self.search, self.model
        records, _ = s.path(int(s.ctr[sk.GOAL_PARENT]))
        states = [s.rs[r].copy() for r in records]
        k = int(s.ctr[sk.GOAL_K])
        states.append(rotate_offsets(states[-1], self.offsets[int(s.ctr[sk.GOAL_ACTION])])[k - 1])
        n = len(states) - 1
        times = self.t0 + model.dt * np.arange(n + 1, dtype=np.float64)
        times[-1] = self.t0 + model.dt * (n - 1 + k / model.samples)
        return np.stack(states), times


def check_cost(cost) -> Cost:
    """`cost` as a Cost (None: path length only); anything else is an error naming irl.load_cost."""
    if cost is None:
        return Cost()
    if not isinstance(cost, Cost):
        raise ValueError(
            f"cost must be an atc_env.costs.Cost or None, got {type(cost).__name__}"
            " (a trained model folder loads with irl.load_cost(DIR))"
        )
    return cost


def _check_state(name: str, value, airspace: Airspace) -> np.ndarray:
    s = np.asarray(value, dtype=np.float64)
    if s.shape != (4,):
        raise ValueError(f"{name} must be a state (x, y, z, phi), got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"{name} contains NaN or infinite values: {s}")
    airspace.require(name, s)
    s = s.copy()
    s[3] = float(wrap_angle(s[3]))
    return s


def _inside(state: np.ndarray, goal: np.ndarray, tol: np.ndarray) -> bool:
    return bool(in_goal_region(state, goal, tol))


_WARM = False


def _warm_up() -> None:
    """Compile (or load from cache) every kernel once, outside any plan's clock."""
    global _WARM
    if _WARM:
        return
    _WARM = True
    start = np.array([0.0, 0.0, 1000.0, 0.0])
    goal = np.array([6000.0, 0.0, 1000.0, 0.0])
    routing = RoutingGrid.from_weights(
        Grid(PAPER_ROUTING_RESOLUTION).key(start[None]), np.array([1.0])
    )
    sep = SeparationCylinders(np.array([0.0, 100.0]), np.zeros((1, 2, 3)))
    for cost in (Cost(), Cost(routing=routing, separation=sep)):
        config = PlannerConfig(time_limit=None, max_expansions=50, eps_initial=1.4)
        _AnytimeSearch(start, goal, cost, config, 0.0).run()
