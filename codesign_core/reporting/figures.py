"""Figures (matplotlib, headless Agg backend). Each function writes one PNG, atomically."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pandas as pd

from codesign_core.io import atomic_write_bytes
from codesign_core.talents.boundary import TalentBoundary


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    """Lay out, render to PNG and write atomically; closes the figure."""
    plt = _pyplot()
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(Path(path), buffer.getvalue())


def plot_talent_front(pareto: pd.DataFrame, boundary: TalentBoundary, path: Path, title: str) -> None:
    """Paper Fig. 3: the Pareto points with the fitted capacity surface over the speed band (3D, left),
    and range vs speed coloured by capacity with the quantile band (right)."""
    plt = _pyplot()
    fig = plt.figure(figsize=(12, 5.2))
    r = pareto["range_km"].to_numpy()
    v = pareto["speed_kmh"].to_numpy()
    c = pareto["capacity"].to_numpy()

    grid_y1, grid_y2 = np.meshgrid(np.linspace(0, 1, 40), np.linspace(0, 1, 40))
    ranges = grid_y1 * (boundary.range_max_km - boundary.range_min_km) + boundary.range_min_km
    lower, upper = boundary.speed_band(ranges.ravel())
    speeds = (grid_y2.ravel() * (upper - lower) + lower).reshape(ranges.shape)
    surface = boundary.capacity_surface(ranges.ravel(), speeds.ravel()).reshape(ranges.shape)

    ax3d = fig.add_subplot(1, 2, 1, projection="3d")
    ax3d.plot_surface(ranges, speeds, surface, cmap="viridis", alpha=0.45, linewidth=0)
    ax3d.scatter(r, v, c, c=c, cmap="viridis", s=10, depthshade=False)
    ax3d.set_xlabel("flight range (km)")
    ax3d.set_ylabel("nominal speed (km/h)")
    ax3d.set_zlabel("capacity (packages)")
    ax3d.set_title(f"capacity surface f_S (R² = {boundary.capacity_r2:.3f})")

    ax = fig.add_subplot(1, 2, 2)
    points = ax.scatter(r, v, c=c, cmap="viridis", s=14)
    line_r = np.linspace(boundary.range_min_km, boundary.range_max_km, 200)
    lo, hi = boundary.speed_band(line_r)
    q_lo, q_hi = boundary.speed_quantiles
    ax.plot(line_r, lo, "k--", label=f"Q{q_lo:.2f}(speed | range)")
    ax.plot(line_r, hi, "k-", label=f"Q{q_hi:.2f}(speed | range)")
    ax.fill_between(line_r, lo, hi, color="grey", alpha=0.12)
    ax.set_xlabel("flight range (km)")
    ax.set_ylabel("nominal speed (km/h)")
    deep = f" (by > 1 %: {100 * boundary.beyond_front_deep[0]:.2f} %)" if boundary.beyond_front_deep else ""
    ax.set_title(f"{len(pareto)} Pareto designs; decoded talents beyond the front: "
                 f"{100 * boundary.beyond_front_fraction:.2f} %{deep}", fontsize=9)
    ax.legend(loc="upper right", fontsize=8)
    fig.colorbar(points, ax=ax, label="capacity (packages)")
    fig.suptitle(title)
    _save(fig, path)


def _completion_boxes(ax, evaluation: pd.DataFrame) -> None:
    """Completion-rate box plots of every policy in ``evaluation`` (one scale) with the reachability bound."""
    policies = list(dict.fromkeys(evaluation["policy"]))
    data = [evaluation.loc[evaluation["policy"] == p, "completion_rate"].to_numpy() for p in policies]
    ax.boxplot(data, showmeans=True)
    ax.set_xticks(range(1, len(policies) + 1), policies, rotation=25, ha="right", fontsize=8)
    bound = (evaluation["reachability_bound"] / evaluation["n_tasks"]).mean()
    ax.axhline(bound, color="grey", linestyle="--", linewidth=1, label=f"reachability bound (mean {bound:.2f})")
    ax.set_ylabel("task completion rate")
    ax.set_ylim(0, 1.02)
    ax.legend(loc="lower right", fontsize=8)


def plot_completion_boxes(evaluation: pd.DataFrame, path: Path, title: str) -> None:
    """Paper Fig. 6 at one scale: completion-rate box plots of every policy, with the reachability bound."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * evaluation["policy"].nunique(), 4.4))
    _completion_boxes(ax, evaluation)
    ax.set_title(title)
    _save(fig, path)


def plot_completion_by_scale(evaluation: pd.DataFrame, path: Path, title: str) -> None:
    """Paper Fig. 6/7: one panel of completion-rate box plots per scale (tasks x UAVs), side by side."""
    plt = _pyplot()
    scales = evaluation[["n_tasks", "n_uavs"]].drop_duplicates().sort_values(["n_tasks", "n_uavs"])
    n_policies = evaluation["policy"].nunique()
    fig, axes = plt.subplots(1, len(scales), figsize=(len(scales) * (1.4 + 1.0 * n_policies), 4.6), squeeze=False)
    for ax, (n_tasks, n_uavs) in zip(axes[0], scales.itertuples(index=False)):
        _completion_boxes(ax, evaluation[(evaluation["n_tasks"] == n_tasks) & (evaluation["n_uavs"] == n_uavs)])
        ax.set_title(f"{n_tasks} tasks, {n_uavs} UAV{'s' if n_uavs > 1 else ''}")
    fig.suptitle(title)
    _save(fig, path)


def plot_training_comparison(histories: dict[str, pd.DataFrame], path: Path, title: str) -> None:
    """Completion rate of the training episodes per update, for each policy trained in one case."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.0))
    for name, history in histories.items():
        x, y = history["decisions"].to_numpy() / 1e6, history["completion_rate"]
        window = max(1, len(history) // 20)  # per-update rates are noisy: a rolling mean over ~5 % of training
        line, = ax.plot(x, y.rolling(window, min_periods=1).mean(), lw=1.4, label=name)
        ax.plot(x, y, lw=0.6, alpha=0.25, color=line.get_color())
    ax.set_xlabel("decisions (millions)")
    ax.set_ylabel("completion rate of training episodes\n(rolling mean; raw per update faint)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    _save(fig, path)


def plot_training_history(history: pd.DataFrame, path: Path, title: str,
                          boundary: TalentBoundary | None = None) -> None:
    """Paper Fig. 4: reward and the decoded talent mean per update; with a boundary, the talents' +-1 std
    band (the Gaussian std in the normalized y space, decoded through the boundary at +-1 std)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.4))
    x = history["decisions"].to_numpy() / 1e6
    axes[0].plot(x, history["mean_reward"], lw=1)
    axes[0].set_ylabel("mean episode reward")
    panels = [("talent_speed_kmh", "nominal speed (km/h)"), ("talent_range_km", "flight range (km)"),
              ("talent_capacity", "capacity (packages)")]
    if boundary is not None and history["talent_y1"].notna().all():
        y = history[["talent_y1", "talent_y2"]].to_numpy()
        std = history[["talent_std_y1", "talent_std_y2"]].to_numpy()
        low, high = boundary.decode(np.clip(y - std, 0, 1)), boundary.decode(np.clip(y + std, 0, 1))
    else:
        low = high = None
    for ax, (column, label) in zip(axes[1:], panels):
        ax.plot(x, history[column], lw=1.2)
        if low is not None and column != "talent_capacity":
            key = column.removeprefix("talent_")
            ax.fill_between(x, np.minimum(low[key], high[key]), np.maximum(low[key], high[key]), alpha=0.2)
        ax.set_ylabel(label)
    for ax in axes:
        ax.set_xlabel("decisions (millions)")
    fig.suptitle(title)
    _save(fig, path)


def plot_talent_landscape(landscape: pd.DataFrame, teams: dict[str, np.ndarray], path: Path, title: str) -> None:
    """Nearest-feasible's completion over the boundary grid (scales averaged), drawn in range x speed with
    the capacity written on each grid point, and the learned teams on top.

    ``landscape``: :func:`codesign_core.evaluation.landscape.landscape_over_scales` (one row per grid point);
    ``teams``: a label -> talents (n, 3) of the teams to mark (e.g. every training seed's co-design)."""
    plt = _pyplot()
    points = math.isqrt(len(landscape))
    grid = landscape.sort_values(["y1", "y2"])
    shape = (points, points)
    ranges, speeds = grid["range_km"].to_numpy().reshape(shape), grid["speed_kmh"].to_numpy().reshape(shape)
    completion = grid["completion"].to_numpy().reshape(shape)
    fig, ax = plt.subplots(figsize=(8.4, 5.6))
    mesh = ax.pcolormesh(ranges, speeds, completion, shading="gouraud", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="nearest-feasible completion (mean over scales)")
    for r, v, c in zip(grid["range_km"], grid["speed_kmh"], grid["capacity"]):
        ax.text(r, v, f"{int(c)}", fontsize=6, ha="center", va="center", color="white", alpha=0.7)
    best = grid.loc[grid["completion"].idxmax()]
    ax.scatter([best["range_km"]], [best["speed_kmh"]], marker="s", s=90, facecolors="none", edgecolors="red",
               linewidths=1.5, label=f"best grid point ({best['completion']:.3f})")
    markers = iter(["*", "o", "^", "D", "v", "P"])
    for label, talents in teams.items():
        talents = np.atleast_2d(talents)
        ax.scatter(talents[:, 0], talents[:, 1], marker=next(markers, "x"), s=110, edgecolors="black",
                   linewidths=0.8, label=label, zorder=3)
    ax.set_xlabel("flight range (km)")
    ax.set_ylabel("nominal speed (km/h)")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="best")
    _save(fig, path)
