"""The training configuration: `TrainConfig` (every hyperparameter of a MaxEnt IRL run, saved
in a model folder's config.json as `train`) and `TRAINING_PLANNER`, the planner of training plans.

`TrainConfig.to_json` / `from_json` (and `atc_env.errors.dataclass_from_json`, which reads a
saved config.json strictly) are the format on disk; fields added after models were saved go in
`JSON_ADDED` with the value that reproduces what those models did.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from atc_env.costs import U, V_XY, V_Z
from atc_env.routing import CoarseLevel
from planners import PlannerConfig

# Training plans: a deterministic budget (about 4 s a plan here; the clock is a safety net far
# above it, so a busy machine does not change a run) and the inflation found with the paper's
# default weight 100 (unseen cells at 100x): ARA* passes below ~30 flood (docs/design.md,
# "Where the paper's settings did not work").
# Training plans feed the gradient, not a proof: no share of their budget goes to proving bounds.
TRAINING_PLANNER = PlannerConfig(
    time_limit=60.0, max_expansions=150_000, eps_initial=30.0, proof_share=0.0
)


STAGE_TWO_OBSTACLES = ("recorded", "planned")  # TrainConfig.stage_two_obstacles


# A field's help text (`atc-irl train --help`, tyro) is its comment on the field's line or, with
# none there, the comment lines right above it; a note that is no help text ends in a blank line.
@dataclass(frozen=True)
class TrainConfig:
    """Training hyperparameters; paper values unless a comment says why not."""

    epochs: int = 4  # stage-one epochs over the training flights, warm-up included
    # Expert-only epochs (paper: first 1000 iterations, while time-outs dominate).
    warmup_epochs: int = 1
    # Stage two (J_o) runs until the thresholds settle: it stops after the first epoch over which
    # (v_xy, v_z) moved by less than `stage_two_tolerance` of their size (relative change of the
    # vector, |theta_e - theta_{e-1}| / |theta_{e-1}|), and after `stage_two_epochs` at most.
    # Among recorded traffic the default model's thresholds settle within the stage-two epochs
    # (docs/design.md, "Stage two"; the epochs it took: docs/results.md).
    stage_two_epochs: int = 8  # cap on separation epochs after stage one
    # relative change per epoch that counts as converged; 0: run the cap
    stage_two_tolerance: float = 0.02
    # What the other aircraft of a stage-two plan fly. "recorded": the earlier arrivals' recorded
    # tracks (the paper's "prior arrival ... with a known trajectory"), so the expert and the
    # learner meet the same traffic and the loss compares like with like. "planned": the earlier
    # flights' plans of this epoch, while the expert is still scored against those plans, which
    # its recording never met (docs/design.md, "Stage two").
    stage_two_obstacles: str = "recorded"
    # routing_resolution: the paper's grid is 250 m, 250 m, 125 m, 0.125 rad. With 36 training
    # flights (the paper had three days of SEA traffic) held-out flights fly 0.5-2 km beside the
    # training tracks and see the unseen-cell weight almost everywhere; twice as coarse, held-out
    # expert paths find learned cells and the planner solves 9 of 12 at 5 s instead of 7
    # (docs/design.md, "Where the paper's settings did not work").

    # m, m, m, rad: J_a's cells (twice the paper's)
    routing_resolution: tuple[float, float, float, float] = (500.0, 500.0, 250.0, 0.25)
    # spread: each sample shared over the +-1 cell block by Gaussian weights of one cell's
    # standard deviation: the exact expectation of the paper's state noise (no sampling
    # variance), which closes the holes single-cell deposits leave in a corridor.

    # m, m, m, rad: std of a sample's Gaussian share of nearby cells (None: none)
    spread: tuple[float, float, float, float] | None = (500.0, 500.0, 250.0, 0.25)
    # routing_step: the paper's is 10 per sample landing in a cell. Spread over 81 cells, a
    # sample's own cell gets about 4% of it, so the step is larger to open a corridor in a few
    # epochs.

    # SGD step on J_a per unit feature count (paper: 10, for a sample's own cell alone)
    routing_step: float = 300.0
    # SGD step on the thresholds (cells) per unit of J_o's gradient (paper)
    separation_step: float = 0.01
    grad_clip: float = 100.0  # paper: gradients larger than 100 clipped (element-wise)
    # m, x y z: sampled noise instead of `spread`
    noise_std: tuple[float, float, float] | None = None
    noise_draws: int = 1  # noisy copies per sample (with noise_std)
    spacing: float = 300.0  # m, arc length between charged samples (the planner's)
    # J_a of a cell unseen at every level: a metre there costs 1 + this. The paper starts at 100;
    # 30 generalises better to routes no training flight flew (docs/results.md, "What the
    # default weight, the grid and the levels do").
    default_weight: float = 30.0
    # Coarse levels of J_a summed with the base grid (docs/design.md, "The routing cost"): level l's
    # cell is level_growth^l base cells along x, y, z and bearing, its cells nested in the base
    # grid's, so a held-out flight beside the training tracks still finds their coarse cells.
    routing_levels: int = 1  # levels in all, the base grid included (1: the paper's one grid)
    # base cells per cell from one level to the next: x, y, z, bearing
    level_growth: tuple[int, int, int, int] = (2, 2, 2, 2)
    # share of default_weight the coarse levels hold together, split evenly (the base keeps the
    # rest)
    level_default_share: float = 0.5
    # level l's routing step is routing_step x level_step^l (coarse cells gather more counts)
    level_step: float = 0.5
    v_xy_m: float = V_XY  # m, initial horizontal threshold of J_o (paper: 60 cells of 125 m)
    v_z_m: float = V_Z  # m, initial vertical threshold of J_o (paper: 60 cells of 50 m)
    # J_o slope: J_o per (vertical cell x horizontal cell) inside both thresholds (paper: 1)
    u: float = U
    # The planner of every training plan; its expansion budget (not its wall clock, a safety
    # net) binds, so runs are deterministic. Saved with the model: planning under the learned
    # cost later searches the same way (planners.search.config).
    planner: PlannerConfig = field(default_factory=lambda: TRAINING_PLANNER)
    # plan in the warm-up epochs too (an untrained cost only logs time-outs; it costs minutes)
    plan_during_warmup: bool = False
    obstacle_dt: float = 10.0  # s, clock of other aircraft's positions in stage two
    max_obstacles: int = 8  # other aircraft per stage-two plan (the nearest in start time)
    # share of each route's flights held out, never trained on (irl.split)
    heldout_fraction: float = 0.25
    # use only the first N training flights by start time (tests, notebook; None: all)
    max_train_flights: int | None = None
    # Flights planned against one cost snapshot (in parallel with --workers), their updates then
    # applied in order. 1 is the paper's per-flight SGD; a larger batch plans with a cost up to
    # batch_size - 1 updates old (docs/scale-out.md, "What a batch changes").
    batch_size: int = 1
    # Stage two's batch (None: batch_size). Its plans wait for the flights they fly among, so only
    # a batch spanning quiet hours (nights) runs several side by side; the thresholds it plans
    # with stay those of the batch's start.
    stage_two_batch_size: int | None = None

    # atc_env.errors.dataclass_from_json: fields whose JSON is a nested configuration
    JSON_NESTED = {"planner": lambda data: PlannerConfig.from_json(data, base=None, strict=True)}
    # Fields added after models were saved, with the value that reproduces what those models did
    # (a config without `stage_two_tolerance` ran exactly `stage_two_epochs` separation epochs,
    # one without `batch_size` planned one flight per snapshot).
    JSON_ADDED = {
        "stage_two_tolerance": 0.0,
        "batch_size": 1,
        "stage_two_batch_size": None,
        "stage_two_obstacles": "planned",
        "routing_levels": 1,
        "level_growth": [2, 2, 2, 2],
        "level_default_share": 0.5,
        "level_step": 0.5,
    }

    def __post_init__(self) -> None:
        if self.epochs < 0 or self.warmup_epochs < 0 or self.stage_two_epochs < 0:
            raise ValueError("epoch counts must be >= 0")
        if not (
            isinstance(self.stage_two_tolerance, (int, float))
            and 0.0 <= self.stage_two_tolerance < 1.0
        ):
            raise ValueError(
                "stage_two_tolerance must be a relative change in [0, 1), "
                f"got {self.stage_two_tolerance!r}"
            )
        if self.stage_two_obstacles not in STAGE_TWO_OBSTACLES:
            raise ValueError(
                f"stage_two_obstacles must be one of {STAGE_TWO_OBSTACLES}, "
                f"got {self.stage_two_obstacles!r}"
            )
        if self.routing_step <= 0 or self.separation_step <= 0 or self.grad_clip <= 0:
            raise ValueError("steps and grad_clip must be positive")
        if not isinstance(self.planner, PlannerConfig):
            raise ValueError(
                "planner must be a planners.search.config.PlannerConfig, "
                f"got {type(self.planner).__name__}"
            )
        if self.spread is not None and self.noise_std is not None:
            raise ValueError("give spread or noise_std, not both (features takes one of them)")
        if (
            isinstance(self.routing_levels, bool)
            or not isinstance(self.routing_levels, int)
            or not 1 <= self.routing_levels <= 8
        ):
            raise ValueError(
                f"routing_levels must be a whole number in 1..8, got {self.routing_levels!r}"
            )
        if len(self.level_growth) != 4 or not all(
            isinstance(g, int) and not isinstance(g, bool) and g >= 1 for g in self.level_growth
        ):
            raise ValueError(
                "level_growth must be four whole numbers >= 1 (x, y, z, bearing), "
                f"got {self.level_growth!r}"
            )
        if not (0.0 <= self.level_default_share < 1.0):
            raise ValueError(
                f"level_default_share must lie in [0, 1), got {self.level_default_share!r}"
            )
        if not (0.0 < self.level_step <= 1.0):
            raise ValueError(f"level_step must lie in (0, 1], got {self.level_step!r}")
        for name in ("batch_size", "stage_two_batch_size"):
            value = getattr(self, name)
            if (value is not None or name == "batch_size") and (
                isinstance(value, bool) or not isinstance(value, int) or value < 1
            ):
                raise ValueError(f"{name} must be a whole number >= 1, got {value!r}")

    @property
    def base_default(self) -> float:
        """J_a of an unseen base cell: default_weight less the coarse levels' share."""
        if self.routing_levels == 1:
            return self.default_weight
        return self.default_weight * (1.0 - self.level_default_share)

    def coarse_levels(self) -> tuple[CoarseLevel, ...]:
        """The routing grid's coarse levels (atc_env.routing.CoarseLevel), from the level
        settings."""
        n = self.routing_levels - 1
        return tuple(
            CoarseLevel(
                tuple(g**level for g in self.level_growth),
                self.default_weight * self.level_default_share / n,
            )
            for level in range(1, n + 1)
        )

    def level_steps(self) -> np.ndarray:
        """(L,) the routing step's factor at each level: level_step^l."""
        return self.level_step ** np.arange(self.routing_levels, dtype=np.float64)

    @property
    def total_epochs(self) -> int:
        return self.epochs + self.stage_two_epochs

    def to_json(self) -> dict:
        data = {f.name: getattr(self, f.name) for f in fields(self)}
        data["planner"] = self.planner.to_json()
        return data

    @classmethod
    def from_json(cls, data: dict) -> "TrainConfig":
        data = {**cls.JSON_ADDED, **dict(data)}
        for name in ("noise_std", "spread", "routing_resolution", "level_growth"):
            if data.get(name) is not None:
                data[name] = tuple(data[name])
        if "planner" in data:
            data["planner"] = PlannerConfig.from_json(data["planner"])
        return cls(**data)
