"""MaxEnt inverse optimal planning: paper Algorithm 2, in two stages.

For each recorded training flight: plan from its first to its last recorded state with the
current cost; the learner's trajectory is the plan's dense samples (the states a planner agent
flies); the loss is cost(expert) - cost(learner), so one SGD step moves the parameters by
step * (learner - expert feature counts), the paper's gradient-ascent step on the likelihood.
Gaussian state noise is added before the update; warm-up epochs and planner time-outs update
on the expert alone (the paper's "learner cost of zero"). This module is the loop: epochs,
batches, plans, log and checkpoints; the update steps themselves are irl/updates.py.

Stage one learns J_a alone. Stage two freezes it and learns the separation thresholds: flights
are planned in arrival order, each among the earlier training flights that overlap it in time
(their planned trajectories this epoch, the recording where a plan timed out), and expert and
learner separation features are both counted against those same aircraft.

Mini-batches (`TrainConfig.batch_size`, 1 by default: the paper's per-flight SGD): the epoch's
flight order is split into batches; a batch's flights are all planned against one cost snapshot
(fanned out by `irl.parallel.Workers`), then their updates are applied one by one in that order.
In stage two a batch's plans run in waves (`irl.parallel.waves`): a flight waits for the plans of
the earlier flights it flies among, so the waves reproduce the serial order exactly.

Runs are seeded: epoch e draws its flight order and noise from default_rng([seed, e]), and the
planner's expansion budget (not its wall clock) is the binding limit, so a run resumed from a
checkpoint ends where an uninterrupted one does, whatever the number of workers.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from atc_env.costs import Cost
from atc_env.data.flight import Flight
from irl.checkpoint import CHECKPOINT_FILE, StepRecord, load_checkpoint, save_checkpoint
from irl.config import TrainConfig
from irl.costs import LearnedCost, RoutingCost, SeparationCost
from irl.features import (
    TrajectoryFeatures,
    expert_trajectory,
    features,
    learner_trajectory,
    obstacle_tracks,
    separation_distances,
    straight_line,
)
from irl.metrics import average_min_path_difference, cost_margin
from irl.parallel import Shared, Workers, plan_item, plan_task, waves
from irl.updates import update_routing, update_separation
from planners import PlanResult, plan


class MaxEntTrainer:
    """Holds the learned cost, the log and the loop; `run()` trains (resuming if asked)."""

    def __init__(
        self,
        flights: list[Flight],
        train_indices: list[int] | tuple[int, ...],
        config: TrainConfig = TrainConfig(),
        seed: int = 0,
        checkpoint_dir: Path | None = None,
        progress: Callable[[StepRecord], None] | None = None,
        workers: Workers | None = None,
    ) -> None:
        if not train_indices:
            raise ValueError("no training flights")
        self.flights = flights
        train = sorted(train_indices, key=lambda i: float(flights[i].t0))  # arrival order
        if config.max_train_flights is not None:
            train = train[: config.max_train_flights]
        self.train = train
        self.config = config
        self.seed = int(seed)
        self.checkpoint_dir = Path(checkpoint_dir) if checkpoint_dir is not None else None
        self.progress = progress
        # where plans run; results do not depend on it
        self.workers = workers if workers is not None else Workers(1)
        self.model = LearnedCost(
            RoutingCost(
                resolution=config.routing_resolution,
                default=config.base_default,
                coarse=config.coarse_levels(),
            ),
            SeparationCost(v_xy_m=config.v_xy_m, v_z_m=config.v_z_m, u=config.u),
        )
        self.records: list[StepRecord] = []
        self.epochs_done = 0

    # --- one plan --------------------------------------------------------------------------

    def plan_flight(self, flight: Flight, cost: Cost) -> PlanResult:
        return plan(
            flight.states[0], flight.states[-1], cost, self.config.planner, t0=float(flight.t0)
        )

    def plan_flights(self, flights: list[Flight], cost: Cost) -> list[PlanResult]:
        """Plan every flight against one cost snapshot, fanned out over the workers (input
        order)."""
        return self.workers.map(
            plan_task, [plan_item(f, self.config.planner) for f in flights], shared=cost
        )

    def _features(
        self, states: np.ndarray, times: np.ndarray, rng: np.random.Generator | None
    ) -> TrajectoryFeatures:
        c = self.config
        grid, levels = self.model.routing.grid, self.model.routing.factors
        if c.spread is not None:  # deterministic: the same with or without an rng
            return features(
                states, times, spacing=c.spacing, grid=grid, spread=c.spread, levels=levels
            )
        noise = c.noise_std if rng is not None else None
        return features(
            states,
            times,
            spacing=c.spacing,
            grid=grid,
            noise_std=noise,
            rng=rng,
            draws=c.noise_draws,
            levels=levels,
        )

    # --- updates (irl/updates.py) ----------------------------------------------------------

    def routing_update(
        self, expert: TrajectoryFeatures, learner: TrajectoryFeatures | None
    ) -> tuple[float, float]:
        """One projected SGD step on J_a with loss J_a(expert) - J_a(learner), on the rows the
        two trajectories touch (`irl.updates.update_routing`); returns both costs."""
        return update_routing(self.model.routing, self.config, expert, learner)

    def separation_update(
        self,
        expert: tuple[np.ndarray, np.ndarray, np.ndarray],
        learner: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    ) -> tuple[float, float]:
        """One projected SGD step on (v_xy, v_z) with loss J_o(expert) - J_o(learner)
        (`irl.updates.update_separation`); each argument is (weights (M,), d_xy (M, K),
        d_z (M, K))."""
        return update_separation(self.model.separation, self.config, expert, learner)

    # --- epochs ----------------------------------------------------------------------------

    def _epoch_rng(self, epoch: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, epoch])

    def _record(self, **kw) -> StepRecord:
        sep = self.model.separation
        rec = StepRecord(
            iteration=len(self.records),
            v_xy_m=sep.v_xy_m,
            v_z_m=sep.v_z_m,
            n_cells=len(self.model.routing),
            **kw,
        )
        self.records.append(rec)
        if self.progress is not None:
            self.progress(rec)
        return rec

    def _path_diff(
        self, flight: Flight, result: PlanResult | None, learner_states: np.ndarray | None
    ) -> float:
        if result is None:
            return float("nan")
        if learner_states is None:
            learner_states = straight_line(flight.states[0], flight.states[-1], self.config.spacing)
        return average_min_path_difference(learner_states, flight.states, flight.t)

    def stage_one_epoch(self, epoch: int) -> None:
        c = self.config
        rng = self._epoch_rng(epoch)
        warmup = epoch < c.warmup_epochs
        order = [int(i) for i in rng.permutation(self.train)]
        for batch in _batches(order, c.batch_size):
            cost, results = None, [None] * len(batch)
            if not warmup or c.plan_during_warmup:
                # one snapshot per batch: every plan of the batch reads it
                cost = self.model.snapshot()
                results = self.plan_flights([self.flights[i] for i in batch], cost)
            for i, result in zip(batch, results):  # the updates, one by one in the epoch's order
                self._stage_one_update(epoch, i, cost, result, warmup, rng)

    def _stage_one_update(
        self,
        epoch: int,
        i: int,
        cost: Cost | None,
        result: PlanResult | None,
        warmup: bool,
        rng: np.random.Generator,
    ) -> None:
        flight = self.flights[i]
        learner = learner_states = None
        solved = result is not None and not result.timed_out
        expert_only = warmup or not solved
        # One feature set per trajectory: noise (if any) moves only the charged cells, while
        # the margin (`feature_cost`) reads the resampled states and weights, noise-free.
        expert = self._features(*expert_trajectory(flight), rng)
        margin = float("nan")
        if solved:
            learner_states, learner_times = learner_trajectory(result)
            learner = self._features(learner_states, learner_times, None if expert_only else rng)
            margin = cost_margin(cost, learner, expert)
            if expert_only:
                learner = None
        path_diff = self._path_diff(flight, result, learner_states)
        e_cost, l_cost = self.routing_update(expert, learner)
        self._record(
            epoch=epoch,
            stage=1,
            flight=int(i),
            icao24=flight.icao24,
            timed_out=bool(result is not None and result.timed_out),
            expert_only=expert_only,
            margin_m=margin,
            min_path_diff_m=path_diff,
            expert_cost=e_cost,
            learner_cost=l_cost,
            expansions=int(result.expansions) if result is not None else 0,
            plan_seconds=float(result.seconds) if result is not None else 0.0,
        )

    def _others(self, position: int) -> list[int]:
        """Earlier training flights (arrival order) airborne during flight `train[position]`."""
        me = self.flights[self.train[position]]
        earlier = [j for j in self.train[:position] if self.flights[j].t1 > me.t0]
        earlier.sort(key=lambda j: -float(self.flights[j].t0))  # most recent first
        return earlier[: self.config.max_obstacles]

    def stage_two_epoch(self, epoch: int) -> None:
        c = self.config
        routing_only = self.model.snapshot()  # J_a is frozen in stage two
        flown: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # flight -> trajectory others see
        size = c.batch_size if c.stage_two_batch_size is None else c.stage_two_batch_size
        shared = self.workers.share(routing_only)  # into the store once for the epoch's waves
        for batch in _batches(list(range(len(self.train))), size):  # positions in arrival order
            planned = self._plan_stage_two_batch(batch, shared, flown)
            for position in batch:  # the updates, in arrival order
                self._stage_two_update(
                    epoch, self.train[position], *planned[position], routing_only
                )

    def _plan_stage_two_batch(self, batch: list[int], routing_only: Shared, flown: dict) -> dict:
        """Plan a batch of stage-two flights against the thresholds as they are (no update until
        all are planned). Among recorded traffic the plans are independent; among planned traffic
        they run in waves, a flight waiting for the plans of the earlier flights it flies among.
        Fills `flown` (each flight's plan, or its recording on a time-out);
        -> {position: (clock, positions, result)}."""
        c = self.config
        others = {p: self._others(p) for p in batch}
        local = {self.train[p]: k for k, p in enumerate(batch)}  # flight -> index within the batch
        planned_traffic = c.stage_two_obstacles == "planned"
        deps = [
            [local[j] for j in others[p] if j in local] if planned_traffic else [] for p in batch
        ]
        planned = {}
        for wave in waves(deps):
            items, tracks = [], []
            for k in wave:
                p = batch[k]
                traffic = [
                    flown[j] if planned_traffic else expert_trajectory(self.flights[j])
                    for j in others[p]
                ]
                clock, positions = obstacle_tracks(traffic, dt=c.obstacle_dt)
                # the frozen J_a is shared; only the cylinders change from flight to flight
                cylinders = self.model.separation.snapshot(clock, positions) if others[p] else None
                items.append(plan_item(self.flights[self.train[p]], c.planner, cylinders))
                tracks.append((clock, positions))
            for k, (clock, positions), result in zip(
                wave, tracks, self.workers.map(plan_task, items, shared=routing_only)
            ):
                i = self.train[batch[k]]
                flown[i] = (
                    expert_trajectory(self.flights[i])
                    if result.timed_out
                    else learner_trajectory(result)
                )
                planned[batch[k]] = (clock, positions, result)
        return planned

    def _stage_two_update(
        self,
        epoch: int,
        i: int,
        clock: np.ndarray,
        positions: np.ndarray,
        result: PlanResult,
        routing_only: Cost,
    ) -> None:
        flight = self.flights[i]
        expert = self._features(*expert_trajectory(flight), None)
        e_terms = (expert.weights, *separation_distances(expert, clock, positions))
        learner_states = None
        l_terms = None
        margin = float("nan")
        if not result.timed_out:
            learner_states, learner_times = learner_trajectory(result)
            learner = self._features(learner_states, learner_times, None)
            l_terms = (learner.weights, *separation_distances(learner, clock, positions))
            margin = cost_margin(routing_only, learner, expert)
        e_cost, l_cost = self.separation_update(e_terms, l_terms)
        self._record(
            epoch=epoch,
            stage=2,
            flight=int(i),
            icao24=flight.icao24,
            timed_out=bool(result.timed_out),
            expert_only=l_terms is None,
            margin_m=margin,
            min_path_diff_m=self._path_diff(flight, result, learner_states),
            expert_cost=e_cost,
            learner_cost=l_cost,
            expansions=int(result.expansions),
            plan_seconds=float(result.seconds),
        )

    def run(self, resume: bool = False, until_epoch: int | None = None) -> LearnedCost:
        """Train to the end (or to `until_epoch` epochs done), checkpointing after every epoch."""
        if resume:
            self.load_checkpoint()
        end = (
            self.config.total_epochs
            if until_epoch is None
            else min(until_epoch, self.config.total_epochs)
        )
        while self.epochs_done < end and not self.stage_two_converged():
            epoch = self.epochs_done
            if epoch < self.config.epochs:
                self.stage_one_epoch(epoch)
            else:
                self.stage_two_epoch(epoch)
            self.epochs_done += 1
            self.save_checkpoint()
        return self.model

    def stage_two_changes(self) -> list[float]:
        """Relative change of (v_xy, v_z) over each finished stage-two epoch, from the log (so a
        resumed run decides as an uninterrupted one): |theta_e - theta_{e-1}| / |theta_{e-1}|,
        theta_{-1} the initial thresholds (stage one does not move them)."""
        ends = {}
        for r in self.records:
            if r.stage == 2:
                ends[r.epoch] = (r.v_xy_m, r.v_z_m)  # the last row of an epoch wins
        before = np.array([self.config.v_xy_m, self.config.v_z_m])
        changes = []
        for epoch in sorted(ends):
            after = np.array(ends[epoch])
            changes.append(
                float(np.linalg.norm(after - before) / max(np.linalg.norm(before), 1e-12))
            )
            before = after
        return changes

    def stage_two_converged(self) -> bool:
        """Whether the last stage-two epoch moved the thresholds by less than the tolerance."""
        changes = self.stage_two_changes()
        return bool(changes) and changes[-1] < self.config.stage_two_tolerance

    # --- checkpoints ----------------------------------------------------------------------------

    def save_checkpoint(self) -> None:
        """The checkpoint after an epoch (irl/checkpoint.py), when the trainer has a folder."""
        if self.checkpoint_dir is None:
            return
        save_checkpoint(
            self.checkpoint_dir,
            self.model.state_arrays(),
            self.epochs_done,
            self.seed,
            self.config,
            self.train,
            self.records,
        )

    def load_checkpoint(self) -> bool:
        """Restore parameters, log and progress; False (and a fresh start) if there is none.

        Everything read is validated; a corrupt, foreign or mismatched checkpoint raises InputError.
        """
        if self.checkpoint_dir is None:
            raise ValueError("resume needs a checkpoint_dir")
        found = load_checkpoint(self.checkpoint_dir, self.seed, self.config, self.train)
        if found is None:
            return False
        arrays, records, epochs_done = found
        self.model.load_arrays(arrays, self.checkpoint_dir / CHECKPOINT_FILE)
        self.records = records
        self.epochs_done = epochs_done
        return True


def _batches(items: list[int], size: int) -> list[list[int]]:
    """Consecutive runs of `size` items (the last may be shorter)."""
    return [items[k : k + size] for k in range(0, len(items), size)]
