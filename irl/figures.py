"""The figures of a trained model, in the spirit of the paper's: `path_difference.png` (Fig. 3
bars), `training_curves.png` (Fig. 4, from the training log), `expert_vs_learner_3d.png`
(Fig. 5), `routing_cost_map.png` (the learned J_a from above) and `env_frame.png` (the
environment under the learned cost). `atc-irl evaluate` draws the first four
(`draw_evaluation_figures`); `atc-irl figures` draws all five again from a model folder and its
evaluation (irl/commands/figures.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from atc_env.atomic import atomic_write, atomic_write_bytes
from atc_env.costs import Cost
from atc_env.data.flight import Flight
from atc_env.plots import pyplot, save_png
from atc_env.routing_map import column_cheapest, level_cells
from irl.checkpoint import StepRecord, epoch_summary
from irl.features import learner_trajectory
from irl.model_folder import CURVES_FILE
from planners import PlanResult


def draw_evaluation_figures(
    model: Path,
    out: Path,
    heldout: list[Flight],
    plans: dict[str, list[PlanResult]],
    metrics: dict,
    learned: Cost,
) -> None:
    """Draw `atc-irl evaluate`'s four figures into `out`: `plans` {side: [PlanResult per held-out
    flight]}, `metrics` the comparison's summaries and per-flight rows; the training curves are
    the model folder's own (drawn by `train` from its log), copied."""
    path_difference(metrics, len(heldout), out / "path_difference.png")
    src = model / CURVES_FILE
    if src.exists():
        atomic_write_bytes(out / CURVES_FILE, src.read_bytes())
    expert_vs_learner(heldout, plans, metrics, out / "expert_vs_learner_3d.png")
    routing_cost_map(learned, heldout, out / "routing_cost_map.png")


def path_difference(metrics: dict, n_flights: int, path: Path) -> None:
    """Fig. 3: the mean minimum path difference of both sides, with its standard deviation."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.5, 4))
    names = ["baseline", "learned"]
    means = [metrics[n]["mean_min_path_diff_m"] / 1e3 for n in names]
    stds = [metrics[n]["std_min_path_diff_m"] / 1e3 for n in names]
    ax.bar(
        ["path length only", "learned J_a"], means, yerr=stds, capsize=6, color=["0.6", "tab:green"]
    )
    ax.set_ylabel("average minimum path difference, km")
    ax.set_title(f"{n_flights} held-out flights (time-outs counted)", fontsize=9)
    fig.tight_layout()
    save_png(fig, path)


def gain_picks(metrics: dict, n: int = 2) -> list[int]:
    """The `n` held-out flights (indices) where learning shortened the path difference most."""
    rows = metrics["per_flight"]
    gain = [
        (rows["baseline"][i]["min_path_diff_m"] - rows["learned"][i]["min_path_diff_m"], i)
        for i in range(len(rows["learned"]))
    ]
    return [i for _, i in sorted(gain, reverse=True)[:n]]


def expert_vs_learner(
    heldout: list[Flight],
    plans: dict[str, list[PlanResult]],
    metrics: dict,
    path: Path,
    picks: list[int] | None = None,
) -> None:
    """Fig. 5: expert versus learner in 3-D, the two held-out flights where learning helps most
    (`picks`: indices into `heldout` and the plans, by default `gain_picks(metrics)`)."""
    plt = pyplot()
    picks = gain_picks(metrics) if picks is None else picks
    fig = plt.figure(figsize=(11, 5))
    for n, i in enumerate(picks):
        ax = fig.add_subplot(1, 2, n + 1, projection="3d")
        f = heldout[i]
        ax.plot(f.x / 1e3, f.y / 1e3, f.z / 1e3, "k-", lw=2, label="recorded (expert)")
        for name, style in (("baseline", "tab:red"), ("learned", "tab:green")):
            r = plans[name][i]
            if not r.timed_out:
                s, _ = learner_trajectory(r)
                ax.plot(
                    s[:, 0] / 1e3, s[:, 1] / 1e3, s[:, 2] / 1e3, color=style, label=f"{name} plan"
                )
            else:
                ax.plot([], [], color=style, label=f"{name}: time-out")
        ax.set_title(f"{f.callsign} ({f.runway})", fontsize=9)
        ax.set_xlabel("x, km")
        ax.set_ylabel("y, km")
        ax.set_zlabel("z, km")
        ax.legend(fontsize=7)
    fig.tight_layout()
    save_png(fig, path)


def routing_cost_map(learned: Cost, heldout: list[Flight], path: Path) -> None:
    """The learned J_a from above: the cheapest weight over heights and bearings per x-y cell,
    the held-out flights drawn over it."""
    import matplotlib

    plt = pyplot()
    r = learned.routing
    base = level_cells(r)[0]  # the base level's weighted cells span the map
    fig, ax = plt.subplots(figsize=(6.5, 6))
    if base.size:
        cells = base[:, :2].astype(np.int64)
        lo = cells.min(axis=0)
        ix, iy = np.arange(lo[0], cells[:, 0].max() + 1), np.arange(lo[1], cells[:, 1].max() + 1)
        cheapest = column_cheapest(r, ix, iy).T  # (nx, ny)
        cheapest[cheapest >= r.unseen] = np.nan  # no level has a weight there
        km = r.grid.rho[:2] / 1e3  # cell side, km
        extent = (
            lo[0] * km[0],
            (lo[0] + cheapest.shape[0]) * km[0],
            lo[1] * km[1],
            (lo[1] + cheapest.shape[1]) * km[1],
        )
        cmap = matplotlib.colormaps["Greens_r"].with_extremes(bad="white")
        image = ax.imshow(
            cheapest.T,
            origin="lower",
            extent=extent,
            cmap=cmap,
            vmin=0,
            vmax=r.unseen,
            interpolation="nearest",
        )
        fig.colorbar(image, ax=ax, label="J_a weight (unseen cells: %g)" % r.unseen)
    for f in heldout:
        ax.plot(f.x / 1e3, f.y / 1e3, "k-", lw=0.4, alpha=0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x east, km")
    ax.set_ylabel("y north, km")
    ax.set_title(
        "learned routing cost J_a (min over height and bearing); held-out flights in black",
        fontsize=8,
    )
    fig.tight_layout()
    save_png(fig, path)


def training_curves(records: list[StepRecord], path: Path) -> None:
    """Paper Fig. 4 in spirit: margin, time-outs, path difference and thresholds per epoch."""
    plt = pyplot()
    rows = epoch_summary(records)
    epochs = [r["epoch"] for r in rows]
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    panels = [
        ("mean_margin_m", "cost margin (learner - expert), km", 1e-3),
        ("timeout_fraction", "fraction of time-outs", 1.0),
        ("mean_min_path_diff_m", "avg. min path difference, km", 1e-3),
    ]
    for ax, (key, title, scale) in zip(axes, panels):
        ax.plot(epochs, [r[key] * scale for r in rows], "o-")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("epoch")
    stage_two = [r["epoch"] for r in rows if r["stage"] == 2]
    for ax in axes[:3]:
        if stage_two:
            ax.axvspan(
                min(stage_two) - 0.5,
                max(stage_two) + 0.5,
                color="0.9",
                zorder=0,
                label="stage two (J_o)",
            )
    it = [r.iteration for r in records]
    axes[3].plot(it, [r.v_xy_m / 1e3 for r in records], label="v_xy")
    axes[3].plot(it, [r.v_z_m / 1e3 for r in records], label="v_z")
    axes[3].set_title("separation thresholds, km", fontsize=10)
    axes[3].set_xlabel("iteration")
    axes[3].legend()
    fig.tight_layout()
    save_png(fig, path)


def env_frame(frame: np.ndarray, path: Path) -> None:
    """A rendered frame of the environment ((H, W, 3) uint8, `ArrivalsParallelEnv.render()`) as a
    PNG."""
    from PIL import Image

    image = Image.fromarray(frame)
    atomic_write(path, lambda fh: image.save(fh, format="PNG"))
