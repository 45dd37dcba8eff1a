"""One object for every setting of a plan, the role SBPL's `ReplanParams` plays.

`plan(start, goal, cost, config)` reads nothing else: the budgets, the inflation schedule, the
goal region, the heuristic and its tables, the model, the lattice and the airspace. A trained
model saves the configuration it was trained with; `irl.load_cost(DIR)` hands its search
settings (everything but the budgets) to the planner through `Cost.planner_settings`, so
`plan(start, goal, irl.load_cost(DIR), time_limit=5.0)` searches as training and
`atc-irl evaluate` do.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from atc_env.airspace import Airspace
from atc_env.dynamics import DubinsAirplane, Lattice
from planners.heuristics.cost3d import CostToGoConfig
from planners.heuristics.heading import HeadingTableConfig
from planners.heuristics.kernels import HEURISTICS

DEFAULT_TOLERANCE = (500.0, 500.0, 25.0, 0.125)  # m, m, m, rad: the paper's goal region
# The caller's, not part of a model's search settings: the budgets and how much of them goes
# to proving the plan's bound.
BUDGET_FIELDS = ("time_limit", "max_expansions", "proof_share")


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of one ARA* plan. Budgets: either may be None, not both; with the expansion
    budget binding (and the clock not), a plan is deterministic."""

    time_limit: float | None = 5.0  # s of wall clock, the heuristic's tables included
    max_expansions: int | None = None  # expansions over all passes
    # m, m, m, rad half-widths
    goal_tolerance: tuple[float, float, float, float] = DEFAULT_TOLERANCE
    # Lower bounds combined by max (planners.heuristics.kernels): "geometric" (straight line, climb,
    # turn, Dubins airplane), "cost3d" (+ the 3-D cost-to-go under a routing cost), "heading"
    # (+ the heading-aware (x, y, bearing) cost-to-go, whose guides the guided pass follows).
    heuristic: str = "heading"
    # Under a routing cost, a first pass keyed g + greedy_eps max(h, (1 + default) x metres to
    # go): a first solution fast whatever the heuristic (docs/design.md, "The planner's passes").
    greedy_first_pass: bool = True
    greedy_eps: float = 5.0  # weight of the greedy first pass's key (>= 1)
    # After the greedy pass, a second one keyed g + greedy_eps max(h, guide), the guide the
    # larger of the heading and 3-D tables' estimates along the learned corridors (with
    # heuristic "heading" only: the guides are its tables). It starts with the first solution as
    # incumbent, so it can only improve on it; where the guides are too optimistic it spends the
    # budget (docs/design.md, "The guided pass and its share").
    guided_pass: bool = True
    # Of the budget the guided pass may use: of max_expansions when given (deterministic), else of
    # time_limit. All of it: some held-out corridors took the guided pass 120-150k expansions to
    # find; on the default model the held-out mean is 2.04 km with 1 against 3.44 with 0.3 at 150k
    # expansions, 1.61 against 2.04 at 600k (docs/design.md, "The guided pass and its share").
    # ARA* passes follow whenever the guided pass ends early.
    guided_share: float = 1.0
    # The guided passes' weights, one pass each, in turn: each starts with the best solution so
    # far as incumbent and may use guided_share of the budget from where it starts. (10, 5), a
    # greedier pass first, found one held-out corridor sooner but tied on the training flights and
    # trained a worse model, so the default is one pass (docs/design.md, "Tried and not kept").
    guided_eps: tuple[float, ...] = (5.0,)
    # ARA* inflation after the greedy pass: eps_{k+1} = max(eps_final, min(eps_k - eps_decrement,
    # eps_k x eps_factor)); SBPL's schedule is 5.0 / 0.2 / 1.0 with eps_factor 1.
    # inflation of the first ARA* pass; the next: max(eps_final, min(eps - eps_decrement,
    # eps x eps_factor))
    eps_initial: float = 5.0
    eps_decrement: float = 0.2  # step of the ARA* inflation down from pass to pass
    eps_factor: float = 1.0  # factor of the ARA* inflation from pass to pass, in (0, 1]
    eps_final: float = 1.0  # inflation of the last ARA* pass (1: A*, the plan then proven optimal)
    # Start each ARA* pass at most eps_decrement below the bound proven so far (cost / min over
    # OPEN and INCONS of g + h) instead of walking the schedule down to it: a pass inflated above
    # the proven bound cannot prove a better one.
    eps_below_bound: bool = True
    # The last share of the budget (of max_expansions when given, else of time_limit, or of the
    # record arrays, max_records, when they fill first) goes to one pass at eps_final (A* at the
    # default 1), which proves the bound: every inflated pass and the guided pass stop there.
    # Under a learned cost the admissible heuristic sees ~0.3 of the cost to go, so passes
    # inflated to eps 3-5 raise min(g + h) over OPEN slowly and the bound of a 5 s plan stayed at
    # 2-5; A* raises it fastest (docs/design.md, "The proof pass": through the plain 5 s call,
    # bound <= 2 on 11 of 12 held-out flights with 0.1 against 6 with 0, the same plans). 0: no
    # proof pass (training, whose plans need no bound). A budget setting: the caller's, not a
    # model's.
    proof_share: float = 0.1
    # stop after this many finished passes (1: the first solution; None: no limit)
    max_passes: int | None = None
    chunk: int = 4096  # expansions between two looks at the clock
    # search records (~150 bytes each); the search stops there ("memory")
    max_records: int = 1 << 22
    cost_to_go: CostToGoConfig = field(default_factory=CostToGoConfig)
    heading_table: HeadingTableConfig = field(default_factory=HeadingTableConfig)
    model: DubinsAirplane = field(default_factory=DubinsAirplane)
    lattice: Lattice = field(default_factory=Lattice)
    airspace: Airspace = field(default_factory=Airspace)

    def __post_init__(self) -> None:
        if self.time_limit is None and self.max_expansions is None:
            raise ValueError(
                "give a time_limit or max_expansions: an unreachable goal would never end"
            )
        if self.time_limit is not None and not (
            _is_number(self.time_limit) and self.time_limit > 0 and math.isfinite(self.time_limit)
        ):
            raise ValueError(
                f"time_limit must be a positive number of seconds or None, got {self.time_limit!r}"
            )
        _positive_int("max_expansions", self.max_expansions, optional=True)
        _positive_int("max_passes", self.max_passes, optional=True)
        _positive_int("chunk", self.chunk)
        _positive_int("max_records", self.max_records)
        if self.max_records < 64:
            raise ValueError(f"max_records must be >= 64, got {self.max_records}")
        tol = self.goal_tolerance
        if len(tol) != 4 or not all(_is_number(t) and math.isfinite(t) and t > 0 for t in tol):
            raise ValueError(
                f"goal_tolerance must be four positive numbers (m, m, m, rad), got {tol}"
            )
        if self.heuristic not in HEURISTICS:
            raise ValueError(f"heuristic must be one of {HEURISTICS}, got {self.heuristic!r}")
        if not isinstance(self.guided_pass, bool):
            raise ValueError(f"guided_pass must be true or false, got {self.guided_pass!r}")
        if not (_is_number(self.guided_share) and 0.0 < self.guided_share <= 1.0):
            raise ValueError(f"guided_share must be in (0, 1], got {self.guided_share!r}")
        if not (_is_number(self.proof_share) and 0.0 <= self.proof_share < 1.0):
            raise ValueError(f"proof_share must be in [0, 1), got {self.proof_share!r}")
        if not (
            isinstance(self.guided_eps, tuple)
            and self.guided_eps
            and all(_is_number(e) and math.isfinite(e) and e >= 1.0 for e in self.guided_eps)
        ):
            raise ValueError(
                "guided_eps must be a non-empty tuple of finite numbers >= 1, "
                f"got {self.guided_eps!r}"
            )
        if not isinstance(self.eps_below_bound, bool):
            raise ValueError(f"eps_below_bound must be true or false, got {self.eps_below_bound!r}")
        if not isinstance(self.greedy_first_pass, bool):
            raise ValueError(
                f"greedy_first_pass must be true or false, got {self.greedy_first_pass!r}"
            )
        if not (
            _is_number(self.greedy_eps)
            and math.isfinite(self.greedy_eps)
            and self.greedy_eps >= 1.0
        ):
            raise ValueError(f"greedy_eps must be a finite number >= 1, got {self.greedy_eps!r}")
        if not (_is_number(self.eps_factor) and 0.0 < self.eps_factor <= 1.0):
            raise ValueError(f"eps_factor must be in (0, 1], got {self.eps_factor!r}")
        numbers = (self.eps_initial, self.eps_final, self.eps_decrement)
        if not (
            all(_is_number(v) and math.isfinite(v) for v in numbers)
            and self.eps_final >= 1.0
            and self.eps_initial >= self.eps_final
            and self.eps_decrement > 0
        ):
            raise ValueError(
                "need eps_initial >= eps_final >= 1 and eps_decrement > 0, got "
                f"{self.eps_initial}, {self.eps_final}, {self.eps_decrement}"
            )
        for name, kind in (
            ("cost_to_go", CostToGoConfig),
            ("heading_table", HeadingTableConfig),
            ("model", DubinsAirplane),
            ("lattice", Lattice),
            ("airspace", Airspace),
        ):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(
                    f"{name} must be a {kind.__module__}.{kind.__name__}, "
                    f"got {type(getattr(self, name)).__name__}"
                )

    def replace(self, **changes: Any) -> "PlannerConfig":
        """A copy with some fields changed (unknown names are an error)."""
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise ValueError(
                f"unknown planner setting(s) {unknown}; see planners.search.config.PlannerConfig"
            )
        return dataclasses.replace(self, **changes)

    def search_settings(self) -> dict[str, Any]:
        """Everything but the budgets, as JSON: what a trained model hands to the planner."""
        data = self.to_json()
        for name in BUDGET_FIELDS:
            data.pop(name)
        return data

    def to_json(self) -> dict[str, Any]:
        data = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        data["goal_tolerance"] = list(self.goal_tolerance)
        for name in ("cost_to_go", "heading_table", "model", "lattice"):
            data[name] = dataclasses.asdict(data[name])
        data["airspace"] = self.airspace.to_json()
        return data

    @classmethod
    def from_json(
        cls, data: dict[str, Any], base: "PlannerConfig | None" = None, strict: bool = False
    ) -> "PlannerConfig":
        """Inverse of `to_json`; fields absent from `data` keep `base`'s values (default config),
        or are an error when `strict` (a saved model names every field)."""
        if not isinstance(data, dict):
            raise ValueError(f"planner settings must be a JSON object, got {type(data).__name__}")
        for name, older in _ADDED_FIELDS.items():
            # a model's search settings never hold the budget fields: those are the caller's
            if (
                name not in data
                and (strict or name not in BUDGET_FIELDS)
                and (value := older(data)) is not None
            ):
                data = {**data, name: value}
        missing = sorted({f.name for f in dataclasses.fields(cls)} - set(data))
        if strict and missing:
            raise ValueError(f"planner settings lack field(s) {', '.join(missing)}")
        base = cls() if base is None else base
        changes = dict(data)
        nested = {
            "cost_to_go": CostToGoConfig,
            "heading_table": HeadingTableConfig,
            "model": DubinsAirplane,
            "lattice": Lattice,
        }
        try:
            for name, kind in nested.items():
                if name in changes:
                    changes[name] = kind(
                        **{
                            k: tuple(v) if isinstance(v, list) else v
                            for k, v in changes[name].items()
                        }
                    )
            if "airspace" in changes:
                changes["airspace"] = Airspace.from_json(changes["airspace"])
            for name in ("goal_tolerance", "guided_eps"):
                if name in changes:
                    changes[name] = tuple(changes[name])
            return base.replace(**changes)
        except (TypeError, KeyError, AttributeError) as err:
            raise ValueError(
                f"planner settings do not fit planners.search.config.PlannerConfig: {err}"
            ) from None


# Fields added after models were saved: what a saved model that lacks one searched with.
_ADDED_FIELDS = {
    "guided_eps": lambda data: (
        [data["greedy_eps"]] if "greedy_eps" in data else None
    ),  # one guided pass at greedy_eps
    "eps_below_bound": lambda data: False,  # the schedule walked down from eps_initial
    "proof_share": lambda data: 0.0,  # no proof pass
}


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _positive_int(name: str, value: Any, optional: bool = False) -> None:
    if optional and value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(
            f"{name} must be a positive whole number{' or None' if optional else ''}, got {value!r}"
        )
