"""Drawing Pinball maps and trajectories with matplotlib (y grows downwards, as pynball-rl and
the paper's Figure 8 draw the board)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from cst_bayes.domains.pinball.maps import PinballMap

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["draw_map", "draw_trajectory"]


def draw_map(ax: Axes, m: PinballMap, starts: bool = True, obstacle_color: str = "0.35") -> Axes:
    """Obstacles (grey), the hole (red) and the start states (blue, numbered) on ``ax``."""
    from matplotlib.patches import Circle, Polygon

    for pts in m.obstacles:
        ax.add_patch(Polygon(pts, closed=True, facecolor=obstacle_color, edgecolor="none"))
    ax.add_patch(Circle(m.target, m.target_radius, facecolor="red", edgecolor="darkred"))
    if starts:
        for k, (x, y) in enumerate(m.starts):
            ax.add_patch(Circle((x, y), m.radius, facecolor="tab:blue", edgecolor="k", lw=0.5))
            ax.annotate(f"start {k}", (x, y), xytext=(0, -10), textcoords="offset points",
                        ha="center", fontsize=7)
    ax.set_xlim(0, 1)
    ax.set_ylim(1, 0)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return ax


def draw_trajectory(ax: Axes, xy: np.ndarray, color: Any = "tab:green",
                    segments: Sequence[tuple[int, int]] | None = None,
                    colors: Sequence[Any] | None = None, lw: float = 1.5,
                    label: str | None = None) -> Axes:
    """A ball path ``(T, 2)``; with ``segments`` (``(start, end)`` step ranges), one colour each
    and a dot at each changepoint."""
    xy = np.asarray(xy)
    if segments is None:
        ax.plot(xy[:, 0], xy[:, 1], color=color, lw=lw, label=label)
        return ax
    colors = colors or [color] * len(segments)
    for (s, e), c in zip(segments, colors, strict=True):
        ax.plot(xy[s:min(e + 1, len(xy)), 0], xy[s:min(e + 1, len(xy)), 1], color=c, lw=lw)
        if s > 0:
            ax.plot(*xy[s], "o", color="k", ms=3)
    return ax
