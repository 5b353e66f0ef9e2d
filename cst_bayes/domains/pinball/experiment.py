"""The Pinball experiment end to end (Section 5): expert pairs, segmentation, merging, outputs.

:func:`run` plays ``pairs`` pairs of expert demonstrations on the paper's instance (one from
each start state; :mod:`.expert`), segments and merges each pair with CST twice (the second
demonstration segmented with the alignment bias, and without it; :mod:`.config`), and writes
into a folder:

* ``demo{2p}.csv`` (start 0) and ``demo{2p+1}.csv`` (start 1) for pair ``p``, with
  ``config.toml`` (so ``cst-bayes segment`` and ``cst-bayes tree`` rerun on them) and
  ``map.toml`` (the instance);
* ``summary.json``: ``{"demonstrations": [{"file", "start", "steps", "return", "segments":
  [{"start", "end"}]}], "pairs": [{"demos": [a, b], "merged_with_bias", "merged_without_bias",
  "skills"}], "trees": [tree JSON of each pair, with bias]}`` plus the settings and timings;
  a demonstration's ``segments`` are its whole chain from the paper's procedure (with the
  bias; :func:`chain_segments`), ``segments_without_bias`` the chain without it, and
  ``excised_waits`` the chain's segments removed as wait skills before merging (here the
  one-step segment of the final step into the hole, whose +10,000 starts a segment of its own);
* ``tree{p}.json`` (with bias) and ``tree{p}_nobias.json``;
* ``figure8.png`` (the map and pair 0), ``figure9.png`` (pair 0's chains and the merged
  assignment), ``figure10.png`` (pair 0's initiation sets over the map, in the tree's shape).

A pair is *merged* when its two chains end in one tree (at least their final skills merged).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["MAP", "run", "demo_seed", "pair_forest", "merged", "demo_segments", "chain_segments",
           "initiation_sets", "initiation_figure"]

MAP = "hard_two_starts"
"""The instance (:mod:`.maps`; docs/pinball.md "The instance")."""


def demo_seed(seed: int, pair: int, start: int) -> int:
    """The expert's seed of pair ``pair``'s demonstration from ``start``."""
    return 1_000_003 * seed + 1000 * pair + start


def _write(path: Path, data: str | bytes) -> None:
    from cst_bayes.output import atomic_write

    atomic_write(path, data)


def demo_segments(forest, name: str) -> list[tuple[int, int, int]]:
    """``(start, end, node id)`` of demonstration ``name``'s segments, in time order."""
    return [(start, end, node) for start, end, _, node in forest.segments_of(name)]


def chain_segments(forest, name: str) -> list[tuple[int, int]]:
    """``(start, end)`` of every segment of demonstration ``name``'s chain, in time order: the
    skills' segments and the wait segments excised before merging (footnote 7), which tile the
    demonstration."""
    segs = [(s, e) for s, e, _ in demo_segments(forest, name)]
    segs += [(w.start, w.end) for w in forest.excised if w.demo == name]
    return sorted(segs)


def merged(forest) -> bool:
    """The pair's chains end in one tree."""
    return len(forest.trees) == 1


def pair_forest(frames, config, align: bool, seed: int, names=("a", "b")):
    """Segment and merge one pair (:func:`cst_bayes.trees.build_tree`)."""
    from cst_bayes.trees import build_tree

    demos = [config.demonstration(f, name=n) for f, n in zip(frames, names, strict=True)]
    return build_tree(demos, config, align=align, seed=seed)


def _figures(out: Path, m, forest, frames, names) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cst_bayes.domains.pinball.render import draw_map, draw_trajectory
    from cst_bayes.plotting.tree import skill_colors, tree_layout

    written = []
    colors = skill_colors(list(forest.nodes))
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    draw_map(ax, m)
    for frame, c, n in zip(frames, ("tab:green", "tab:orange"), names, strict=True):
        draw_trajectory(ax, frame[["x", "y"]].to_numpy(), c, label=f"{n} ({len(frame)} steps)")
    ax.legend(fontsize=7, loc="lower center")
    ax.set_title("The Pinball instance and an expert pair (cf. Figure 8)")
    fig.savefig(out / "figure8.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append("figure8.png")

    fig, axes = plt.subplots(1, 3, figsize=(15, 5.3))
    for ax, frame, n in zip(axes[:2], frames, names, strict=True):
        draw_map(ax, m, starts=False)
        segs = demo_segments(forest, n)
        palette = plt.get_cmap("tab10")
        draw_trajectory(ax, frame[["x", "y"]].to_numpy(), segments=[(s, e) for s, e, _ in segs],
                        colors=[palette(i % 10) for i in range(len(segs))], lw=2)
        ax.set_title(f"{n}: {len(segs)} segments")
    ax = axes[2]
    draw_map(ax, m, starts=False)
    for frame, n in zip(frames, names, strict=True):
        segs = demo_segments(forest, n)
        draw_trajectory(ax, frame[["x", "y"]].to_numpy(), segments=[(s, e) for s, e, _ in segs],
                        colors=[colors[i] for *_, i in segs], lw=2)
    ax.set_title(f"merged: {len(forest.nodes)} skills in {len(forest.trees)} tree(s)")
    fig.suptitle("Segmented chains and the merged assignment (cf. Figure 9)")
    fig.savefig(out / "figure9.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append("figure9.png")

    fig = initiation_figure(m, forest, frames, names, colors, tree_layout(forest))
    fig.savefig(out / "figure10.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append("figure10.png")
    return written


def initiation_sets(forest, frames, names, resolution: int = 60) -> dict[int, np.ndarray]:
    """Each skill's initiation set over the board: a logistic-regression classifier (Section
    5.2) of the skill's states (positives) against every other state of the pair, drawn over
    positions: the classifier reads x, y and their squares and product (the drawing is over
    the board, so the velocities are left out). Returns ``(resolution, resolution)`` grids of
    P(in the initiation set), index ``[row = y, col = x]``."""
    from sklearn.linear_model import LogisticRegression

    def feats(xy):
        x, y = xy[:, 0], xy[:, 1]
        return np.stack([x, y, x * x, y * y, x * y], axis=1)

    xy = {n: f[["x", "y"]].to_numpy() for n, f in zip(names, frames, strict=True)}
    all_xy = np.concatenate(list(xy.values()))
    c = (np.arange(resolution) + 0.5) / resolution
    X, Y = np.meshgrid(c, c)
    grid = feats(np.stack([X.ravel(), Y.ravel()], axis=1))
    out = {}
    for node in forest.nodes.values():
        label = np.concatenate([
            np.isin(np.arange(len(xy[n])), np.concatenate(
                [np.arange(r.start, r.end) for r in node.segments if r.demo == n] or [[]]
            ).astype(int)) for n in xy])
        clf = LogisticRegression(C=100.0, max_iter=2000).fit(feats(all_xy), label)
        out[node.id] = clf.predict_proba(grid)[:, 1].reshape(resolution, resolution)
    return out


def initiation_figure(m, forest, frames, names, colors, pos):
    """Figure 10: one map per skill, placed as in the tree (roots, the goal skills, on top)."""
    import matplotlib.pyplot as plt

    from cst_bayes.domains.pinball.render import draw_map

    sets = initiation_sets(forest, frames, names)
    levels = sorted({round(p[1], 6) for p in pos.values()}, reverse=True)
    cols = sorted({round(p[0], 6) for p in pos.values()})
    fig, axes = plt.subplots(len(levels), len(cols), figsize=(2.2 * len(cols),
                                                              2.3 * len(levels)), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    xy = {n: f[["x", "y"]].to_numpy() for n, f in zip(names, frames, strict=True)}
    for node in forest.nodes.values():
        r = levels.index(round(pos[node.id][1], 6))
        c = cols.index(round(pos[node.id][0], 6))
        ax = axes[r, c]
        ax.axis("on")
        ax.imshow(sets[node.id], extent=(0, 1, 1, 0), origin="upper", cmap="Greens",
                  vmin=0, vmax=1, alpha=0.8)
        draw_map(ax, m, starts=False)
        for ref in node.segments:
            seg = xy[ref.demo][ref.start:ref.end]
            ax.plot(seg[:, 0], seg[:, 1], color=colors[node.id], lw=1.5)
        parent = "goal" if node.parent is None else f"then {node.parent}"
        ax.set_title(f"skill {node.id} ({parent}; {len(node.segments)} seg.)", fontsize=7)
    fig.suptitle("Initiation sets of the skills, in the tree's structure (cf. Figure 10)")
    return fig


def run(out: str | Path = "out", pairs: int = 5, seed: int = 0,
        progress: Callable[[str], None] | None = None, figures: bool = True) -> dict[str, Any]:
    """Run the Pinball experiment and write its outputs into ``out``.

    Args:
        out: the output folder.
        pairs: number of demonstration pairs.
        seed: seeds the expert (:func:`demo_seed`) and the detector.
        progress: called with one line per stage.
        figures: write the figures.

    Returns:
        The summary (also written as ``summary.json``).

    Raises:
        PlanningError: the expert could not reach the hole (before anything is written).
    """
    from cst_bayes.domains.pinball.config import pinball_config
    from cst_bayes.domains.pinball.expert import demonstrate, distance_field
    from cst_bayes.domains.pinball.maps import load_map
    from cst_bayes.domains.pinball.sim import Pinball

    say = progress or (lambda msg: None)
    out = Path(out)
    t0 = time.perf_counter()
    m = load_map(MAP)
    sim = Pinball(m)
    field = distance_field(m)
    plays = []
    for p in range(pairs):
        for start in (0, 1):
            d = demonstrate(sim, start, demo_seed(seed, p, start), field=field)
            say(f"pair {p} start {start}: {d.steps} steps, return {d.total_return:.0f}")
            plays.append(d)
    t_demo = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    config = pinball_config(seed=seed)
    _write(out / "config.toml", config.to_toml())
    _write(out / "map.toml", m.to_toml())
    rows, pair_rows, trees = [], [], []
    for k, d in enumerate(plays):
        _write(out / f"demo{k}.csv", d.frame.to_csv(index=False))
    figs: list[str] = []
    for p in range(pairs):
        a, b = 2 * p, 2 * p + 1
        names = (f"demo{a}", f"demo{b}")
        frames = [plays[a].frame, plays[b].frame]
        with_bias = pair_forest(frames, config, True, seed, names)
        without = pair_forest(frames, config, False, seed, names)
        say(f"pair {p}: with bias {len(with_bias.nodes)} skills in {len(with_bias.trees)} "
            f"tree(s); without {len(without.nodes)} in {len(without.trees)}")
        _write(out / f"tree{p}.json", with_bias.to_json(with_stats=False))
        _write(out / f"tree{p}_nobias.json", without.to_json(with_stats=False))
        trees.append(json.loads(with_bias.to_json(with_stats=False)))
        for k, n in zip((a, b), names, strict=True):
            rows.append({"file": f"{n}.csv", "start": plays[k].start, "steps": plays[k].steps,
                         "return": plays[k].total_return, "seed": plays[k].seed,
                         "segments": [{"start": s, "end": e} for s, e in
                                      chain_segments(with_bias, n)],
                         "segments_without_bias": [{"start": s, "end": e} for s, e in
                                                   chain_segments(without, n)],
                         "excised_waits": [{"start": w.start, "end": w.end}
                                           for w in with_bias.excised if w.demo == n]})
        pair_rows.append({"demos": [a, b], "merged_with_bias": merged(with_bias),
                          "merged_without_bias": merged(without),
                          "skills": len(with_bias.nodes),
                          "skills_without_bias": len(without.nodes),
                          "shared_skills": sum(len({r.demo for r in n.segments}) == 2
                                               for n in with_bias.nodes.values()),
                          "shared_skills_without_bias": sum(
                              len({r.demo for r in n.segments}) == 2
                              for n in without.nodes.values())})
        if figures and p == 0:
            say("figures")
            figs = _figures(out, m, with_bias, frames, names)
    summary = {
        "demonstrations": rows, "pairs": pair_rows, "trees": trees,
        "map": MAP, "seed": seed,
        "merged_with_bias": sum(r["merged_with_bias"] for r in pair_rows),
        "merged_without_bias": sum(r["merged_without_bias"] for r in pair_rows),
        "paper": {"merged_with_bias": 5, "merged_without_bias": 3, "pairs": 5},
        "figures": figs,
        "seconds": {"demonstrations": round(t_demo, 1),
                    "total": round(time.perf_counter() - t0, 1)},
    }
    _write(out / "summary.json", json.dumps(summary, indent=1))
    return summary
