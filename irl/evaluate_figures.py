"""The figures of `atc-irl evaluate`, in the spirit of the paper's: `path_difference.png`
(Fig. 3 bars), `training_curves.png` (Fig. 4, copied from the model folder),
`expert_vs_learner_3d.png` (Fig. 5) and `routing_cost_map.png` (the learned J_a from above)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from atc_env.atomic import atomic_write, atomic_write_bytes
from atc_env.costs import Cost
from atc_env.data.flight import Flight
from atc_env.grid import unpack_keys
from irl.features import learner_trajectory
from irl.model_folder import CURVES_FILE


def _save_png(fig, path: Path) -> None:
    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=110))


def draw_figures(model: Path, out: Path, heldout: list[Flight], plans: dict, metrics: dict, learned: Cost) -> None:
    """Draw the four figures into `out`: `plans` {side: [PlanResult per held-out flight]}, `metrics`
    the comparison's summaries and per-flight rows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # Fig. 3: path difference bars
    fig, ax = plt.subplots(figsize=(4.5, 4))
    names = ["baseline", "learned"]
    means = [metrics[n]["mean_min_path_diff_m"] / 1e3 for n in names]
    stds = [metrics[n]["std_min_path_diff_m"] / 1e3 for n in names]
    ax.bar(["path length only", "learned J_a"], means, yerr=stds, capsize=6, color=["0.6", "tab:green"])
    ax.set_ylabel("average minimum path difference, km")
    ax.set_title(f"{len(heldout)} held-out flights (time-outs counted)", fontsize=9)
    fig.tight_layout()
    _save_png(fig, out / "path_difference.png")
    plt.close(fig)

    # Fig. 4: training curves, drawn by `train` from its log
    src = model / CURVES_FILE
    if src.exists():
        atomic_write_bytes(out / CURVES_FILE, src.read_bytes())

    # Fig. 5: expert versus learner in 3-D, the two held-out flights where learning helps most
    gain = [(metrics["per_flight"]["baseline"][i]["min_path_diff_m"] - metrics["per_flight"]["learned"][i]["min_path_diff_m"], i)
            for i in range(len(heldout))]
    picks = [i for _, i in sorted(gain, reverse=True)[:2]]
    fig = plt.figure(figsize=(11, 5))
    for n, i in enumerate(picks):
        ax = fig.add_subplot(1, 2, n + 1, projection="3d")
        f = heldout[i]
        ax.plot(f.x / 1e3, f.y / 1e3, f.z / 1e3, "k-", lw=2, label="recorded (expert)")
        for name, style in (("baseline", "tab:red"), ("learned", "tab:green")):
            r = plans[name][i]
            if not r.timed_out:
                s, _ = learner_trajectory(r)
                ax.plot(s[:, 0] / 1e3, s[:, 1] / 1e3, s[:, 2] / 1e3, color=style, label=f"{name} plan")
            else:
                ax.plot([], [], color=style, label=f"{name}: time-out")
        ax.set_title(f"{f.callsign} ({f.runway})", fontsize=9)
        ax.set_xlabel("x, km")
        ax.set_ylabel("y, km")
        ax.set_zlabel("z, km")
        ax.legend(fontsize=7)
    fig.tight_layout()
    _save_png(fig, out / "expert_vs_learner_3d.png")
    plt.close(fig)

    # The learned J_a from above: the cheapest weight over heights and bearings per x-y cell
    r = learned.routing
    cells = unpack_keys(r.table_keys[r.table_rows >= 0])[:, :2]  # (N, 2) x-y cell indices
    weights = np.maximum(r.weights[r.table_rows[r.table_rows >= 0]], 0.0)
    fig, ax = plt.subplots(figsize=(6.5, 6))
    if cells.size:
        lo = cells.min(axis=0)
        cheapest = np.full(tuple(cells.max(axis=0) - lo + 1), np.nan)  # (nx, ny); NaN: no cell seen
        np.fmin.at(cheapest, tuple((cells - lo).T), weights)
        km = r.grid.rho[:2] / 1e3  # cell side, km
        extent = (lo[0] * km[0], (lo[0] + cheapest.shape[0]) * km[0], lo[1] * km[1], (lo[1] + cheapest.shape[1]) * km[1])
        cmap = matplotlib.colormaps["Greens_r"].with_extremes(bad="white")
        image = ax.imshow(cheapest.T, origin="lower", extent=extent, cmap=cmap, vmin=0, vmax=r.default, interpolation="nearest")
        fig.colorbar(image, ax=ax, label="J_a weight (unseen cells: %g)" % r.default)
    for f in heldout:
        ax.plot(f.x / 1e3, f.y / 1e3, "k-", lw=0.4, alpha=0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x east, km")
    ax.set_ylabel("y north, km")
    ax.set_title("learned routing cost J_a (min over height and bearing); held-out flights in black", fontsize=8)
    fig.tight_layout()
    _save_png(fig, out / "routing_cost_map.png")
    plt.close(fig)
