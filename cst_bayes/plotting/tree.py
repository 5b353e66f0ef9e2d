"""Skill-tree figures (the paper's Figures 9 and 10), free functions over a ``SkillForest``.

* :func:`plot_forest`: two panels. Left, the forest's trees (Figure 10): every skill drawn at its
  place in its tree (roots at the top, the skills leading into a skill below it, an edge from
  each skill to its successor), each as a small map of the demonstrations in the state space
  with the skill's own segments in its colour and, when skills are fitted, its initiation set
  (the demonstration states its classifier accepts) shaded. Right, the demonstrations in that
  state space coloured by the skill each step was assigned to (Figure 9); excised wait steps are
  grey crosses, starts are circles.

The state space is any two columns of the demonstrations (default ``x`` and ``y`` when every
demonstration has them, else the first two columns of the first abstraction that reads two or
more), or one column drawn against the step (the default when every abstraction reads one
column): :func:`state_columns`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from cst_bayes.errors import CSTError, DemonstrationError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cst_bayes.abstraction import AbstractionLibrary
    from cst_bayes.demonstration import Demonstration
    from cst_bayes.trees.forest import SkillForest

__all__ = ["plot_forest", "skill_colors", "state_columns", "tree_layout"]


def skill_colors(ids: Sequence[int]) -> dict[int, Any]:
    """A stable colour per skill id (tab10, then tab20)."""
    import matplotlib as mpl

    ids = sorted(ids)
    cmap = mpl.colormaps["tab10" if len(ids) <= 10 else "tab20"]
    return {i: cmap(k % cmap.N) for k, i in enumerate(ids)}


def tree_layout(forest: SkillForest) -> dict[int, tuple[float, float]]:
    """Positions in [0, 1]^2 for every node: leaves spread evenly left to right (tree after
    tree), a parent centred over its children, depth downwards from the roots at the top."""
    order: list[int] = []
    depth: dict[int, int] = {}

    def visit(i: int, d: int) -> None:
        depth[i] = d
        kids = forest.nodes[i].children
        if not kids:
            order.append(i)
        for k in kids:
            visit(k, d + 1)

    for r in forest.roots:
        visit(r, 0)
    leaves = max(len(order), 1)
    levels = max(depth.values(), default=0) + 1
    x: dict[int, float] = {i: (k + 0.5) / leaves for k, i in enumerate(order)}

    def centre(i: int) -> float:
        kids = forest.nodes[i].children
        if i not in x:
            x[i] = float(np.mean([centre(k) for k in kids]))
        return x[i]

    for r in forest.roots:
        centre(r)
    return {i: (x[i], 1.0 - (depth[i] + 0.5) / levels) for i in forest.nodes}


def state_columns(demos: Sequence[Demonstration], library: AbstractionLibrary | None = None,
                  columns: Sequence[str] | None = None) -> tuple[str, ...]:
    """The state columns :func:`plot_forest` draws the demonstrations in: two (a plane) or one
    (the state against the step).

    Args:
        demos: the demonstrations.
        library: the abstractions, for the default.
        columns: one or two column names, or None for the default: ``x`` and ``y`` when every
            demonstration has them, else the first two columns of the first abstraction that
            reads two or more, else the one column of the first abstraction that reads one.

    Returns:
        The one or two column names.

    Raises:
        CSTError: no demonstration, no default, or not one or two columns.
        DemonstrationError: a demonstration lacks a column.
    """
    if not demos:
        raise CSTError("plot: the forest has no demonstrations attached; pass them to "
                       "SkillForest.from_json(..., demos=[...])")
    if columns is None:
        read = [tuple(a.columns) for a in library or ()]
        if all({"x", "y"} <= set(d.frame.columns) for d in demos):
            columns = ("x", "y")
        elif any(len(c) >= 2 for c in read):
            columns = next(c for c in read if len(c) >= 2)[:2]
        elif any(read):
            columns = next(c for c in read if c)
        else:
            raise CSTError("plot: no abstraction reads a state column, so there is no state "
                           "space to draw the demonstrations in; name one or two columns "
                           "to draw")
    columns = tuple(columns)
    if len(columns) not in (1, 2):
        raise CSTError(f"plot: draw in one or two state columns, got {list(columns)}")
    for d in demos:
        missing = [c for c in columns if c not in d.frame.columns]
        if missing:
            raise DemonstrationError(f"{d.name}: plot column(s) {missing} missing")
    return columns


def _drawn(demo: Demonstration, columns: tuple[str, ...]) -> np.ndarray:
    """The ``(T, 2)`` points a demonstration is drawn at: its two state columns, or the step
    and its one state column."""
    if len(columns) == 2:
        return demo.states(list(columns))
    return np.column_stack([np.arange(demo.num_steps, dtype=float), demo.states(list(columns))])


def _assignments(forest: SkillForest) -> dict[str, np.ndarray]:
    """Per demonstration, the skill id of every step (-1: excised wait, -2: unassigned)."""
    out = {name: np.full(d.num_steps, -2) for name, d in forest.demos.items()}
    for node in forest.nodes.values():
        for s in node.segments:
            out[s.demo][s.start:s.end] = node.id
    for w in forest.excised:
        if w.demo in out:
            out[w.demo][w.start:w.end] = -1
    return out


def plot_forest(forest: SkillForest, columns: Sequence[str] | None = None,
                figsize: tuple[float, float] | None = None, title: str | None = None) -> Figure:
    """Draw the forest (Figure 10) and the demonstrations coloured by skill (Figure 9).

    Args:
        forest: a :class:`~cst_bayes.trees.forest.SkillForest` with its demonstrations attached.
        columns: the one or two state columns to draw in (:func:`state_columns`; the
            default: see the module docstring).
        figsize: the figure size (default from the forest's size).
        title: an optional figure title.

    Returns:
        The matplotlib figure.
    """
    import matplotlib.pyplot as plt

    drawn = state_columns(list(forest.demos.values()), forest.library, columns)
    colors = skill_colors(list(forest.nodes))
    assigned = _assignments(forest)
    xy = {name: _drawn(d, drawn) for name, d in forest.demos.items()}
    all_xy = np.concatenate(list(xy.values()))
    pos = tree_layout(forest)
    fig = plt.figure(figsize=figsize or (13.0, 5.5), constrained_layout=True)
    ax_tree, ax_map = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.25, 1.0]})

    # -- Figure 10: the trees, one small map per skill --------------------------------------
    ax_tree.set_xlim(0, 1)
    ax_tree.set_ylim(0, 1)
    ax_tree.axis("off")
    ax_tree.set_title(f"skill forest: {len(forest.roots)} tree(s), {len(forest.nodes)} skills")
    leaves = sum(1 for n in forest.nodes.values() if not n.children) or 1
    levels = len({round(p[1], 6) for p in pos.values()}) or 1
    w = min(0.85 / leaves, 0.3)
    h = min(0.75 / levels, 0.3)
    for node in forest.nodes.values():
        if node.parent is not None:
            (x0, y0), (x1, y1) = pos[node.id], pos[node.parent]
            ax_tree.plot([x0, x1], [y0 + h / 2, y1 - h / 2], color="0.4", lw=1.2, zorder=0)
    for node in forest.nodes.values():
        x, y = pos[node.id]
        inset = ax_tree.inset_axes([x - w / 2, y - h / 2, w, h])
        inset.scatter(all_xy[:, 0], all_xy[:, 1], s=2, color="0.85", linewidths=0)
        skill = forest.skills.get(node.id)
        if skill is not None:
            accepted = [forest.demos[n].states(skill.abstraction.columns) for n in forest.demos]
            inside = [np.asarray(skill.can_initiate(a)) for a in accepted]
            pts = np.concatenate([xy[n][m] for n, m in zip(forest.demos, inside, strict=True)])
            if len(pts):
                inset.scatter(pts[:, 0], pts[:, 1], s=9, color=colors[node.id], alpha=0.25,
                              linewidths=0)
        for s in node.segments:
            seg = xy[s.demo][s.start:s.end]
            inset.plot(seg[:, 0], seg[:, 1], color=colors[node.id], lw=1.5)
        inset.set_xticks([])
        inset.set_yticks([])
        for spine in inset.spines.values():
            spine.set_edgecolor(colors[node.id])
            spine.set_linewidth(1.5)
        inset.set_title(f"{node.id}: {node.abstraction} ({len(node.segments)} seg)",
                        fontsize=7, pad=2)

    # -- Figure 9: demonstrations in state space coloured by skill --------------------------
    for name, ids in assigned.items():
        pts = xy[name]
        ax_map.plot(pts[:, 0], pts[:, 1], color="0.8", lw=0.6, zorder=0)
        for i in np.unique(ids):
            mask = ids == i
            if i >= 0:
                ax_map.scatter(pts[mask, 0], pts[mask, 1], s=8, color=colors[int(i)],
                               linewidths=0)
            elif i == -1:
                ax_map.scatter(pts[mask, 0], pts[mask, 1], s=14, marker="x", color="0.5",
                               linewidths=0.8)
        ax_map.scatter(pts[:1, 0], pts[:1, 1], s=40, facecolors="none", edgecolors="k")
    handles = [plt.Line2D([], [], color=colors[n.id], marker="o", lw=0,
                          label=f"{n.id}: {n.abstraction}") for n in forest.nodes.values()]
    if forest.excised:
        handles.append(plt.Line2D([], [], color="0.5", marker="x", lw=0, label="wait (excised)"))
    ax_map.legend(handles=handles, fontsize=7, loc="best", frameon=False)
    ax_map.set_xlabel(drawn[0] if len(drawn) == 2 else "step")
    ax_map.set_ylabel(drawn[-1])
    ax_map.set_title("demonstrations coloured by skill")
    if len(drawn) == 2:  # a plane; a state against the step has no common scale
        ax_map.set_aspect("equal", adjustable="datalim")
    if title:
        fig.suptitle(title)
    return fig
