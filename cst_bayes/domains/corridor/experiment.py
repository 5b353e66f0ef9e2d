"""The corridor experiment end to end (Section 6): demonstrate, discard, segment, merge, report.

:func:`run` teleoperates the demonstrations (:mod:`.demos`), discards those with perceptual data
loss, segments the rest with CST (:mod:`.config`, Section 6.1's settings), excises wait skills
(footnote 7) and transients, merges the chains into a skill tree, optionally replays the
tree's skills (:mod:`.replay`) and writes into a folder: the demonstrations as CSV with
``config.toml`` (``cst-bayes segment`` / ``cst-bayes tree`` can be rerun on them),
``tree.json``, ``summary.json``, ``table1.md`` and figures.

**Transients.** Where one motion hands over to the next (the few steps between the door's
latch giving way and the operator, with his reaction delay, stopping the hand; the robot
settling after a stop) the segmentation often gives a segment of a few steps. A segment shorter
than :data:`MIN_SKILL_STEPS` (1 s) is reported in ``segments`` with ``"transient": true`` and
removed before merging, like a wait skill: a skill that lasts less than a second has no
policy worth learning. ``summary.json`` keeps every raw segment, so the count with and
without this rule is visible.

**Idle segments are wait skills.** Footnote 7's wait skill is one "where the robot did
nothing". The engine's rule (:mod:`cst_bayes.trees.waits`) reads that from the abstraction's
state standing still, which misses the operator standing while the door swings clear: the
door's purple marker moves, so the torso-purple state does (10 of the 13 usable runs of seeds
0-9 that did not segment into a-f had such a segment between b and c). A segment in which
every commanded action is zero (:data:`IDLE_ACTION`) is therefore also a wait (``"idle":
true``, ``"wait": true``) and removed before merging like the engine's waits.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["PAPER_TABLE1", "EXPECTED", "MIN_SKILL_STEPS", "IDLE_ACTION", "is_idle", "run",
           "segment_and_merge", "skill_letters"]

PAPER_TABLE1 = (
    ("a", "torso-purple", "Drive to door.", 2),
    ("b", "hand-purple", "Push the door open.", 1),
    ("c", "torso-orange", "Drive toward wall.", 1),
    ("d", "torso-yellow", "Turn toward the end wall.", 2),
    ("e", "torso-purple", "Drive to the panel.", 1),
    ("f", "hand-purple", "Press the panel.", 3),
)
"""The paper's Table 1: letter, abstraction, description, trajectories required."""
EXPECTED = tuple(a for _, a, _, _ in PAPER_TABLE1)
"""The six skills' abstractions in order."""
MIN_SKILL_STEPS = 8
"""Segments shorter than this (1 s at 8 Hz) are transients (see the module docstring)."""
IDLE_ACTION = 1e-9
"""A segment in which every commanded action is within this of zero is idle: a wait skill."""


def _write(path: Path, data: str | bytes) -> None:
    from cst_bayes.output import atomic_write

    atomic_write(path, data)


def is_idle(actions: np.ndarray) -> bool:
    """Whether a segment's commanded actions ``(n, k)`` are all zero: the robot did nothing
    (footnote 7's wait skill; see the module docstring).

    >>> is_idle(np.zeros((12, 2))), is_idle(np.array([[0.0, 0.0], [3.0, 0.0]]))
    (True, False)
    """
    actions = np.asarray(actions, float)
    return bool(actions.size and np.all(np.abs(actions) <= IDLE_ACTION))


def skill_letters(abstractions: list[str]) -> list[str] | None:
    """Letters a-f for a kept segment sequence that is Table 1's, else None."""
    if tuple(abstractions) != EXPECTED:
        return None
    return [letter for letter, *_ in PAPER_TABLE1]


def segment_and_merge(demos: list, config, progress: Callable[[str], None] | None = None,
                      min_steps: int = MIN_SKILL_STEPS) -> tuple[Any, list[dict[str, Any]]]:
    """Segment each demonstration, drop transients, merge (wait skills excised by the engine).

    Args:
        demos: the usable :class:`~cst_bayes.Demonstration` objects.
        config: the corridor config.
        progress: called with one line per demonstration.
        min_steps: the transient threshold (0: keep everything).

    Returns:
        ``(forest, rows)``: the skill forest (skills fitted, with policies on the action
        columns) and per demonstration ``{"name", "raw", "kept"}``, the raw segments (dicts
        with start, end, abstraction, transient, wait) and the kept ones' abstractions.
    """
    from cst_bayes.segmentation.pipeline import segment
    from cst_bayes.trees.build import merge_chain
    from cst_bayes.trees.forest import SkillForest
    from cst_bayes.trees.waits import is_wait

    say = progress or (lambda msg: None)
    merge = config.merge_settings
    library = config.build_library()
    merge_library = library.with_options(order=merge.order)
    model, merge_model = config.build_model(), config.build_merge_model()
    forest = SkillForest(config=config.to_dict())
    rows = []
    for demo in demos:
        chain = segment(demo, config, with_merge=True, library=library, model=model)
        raw, kept = [], []
        actions = demo.states(list(config.action_columns))
        for s in chain.segments:
            transient = s.end - s.start < min_steps
            idle = is_idle(actions[s.start:s.end])
            wait = (bool(is_wait(s, demo, library, merge.wait_tolerance)[0]) or idle) \
                and merge.excise_waits
            raw.append({"start": int(s.start), "end": int(s.end), "abstraction": s.abstraction,
                        "transient": bool(transient), "wait": wait, "idle": idle})
            if not (transient or (idle and merge.excise_waits)):
                kept.append(s)
        chain = dataclasses.replace(chain, segments=tuple(kept))
        forest = merge_chain(forest, chain, demo, merge_library, merge_model, merge)
        skills = [r["abstraction"] for r in raw if not (r["transient"] or r["wait"])]
        rows.append({"name": demo.name, "raw": raw, "kept": skills})
        say(f"  {demo.name}: {len(raw)} segments, skills {' '.join(skills)}")
    forest = forest.fit_skills(actions=list(config.action_columns), model=merge_model,
                               policy_order=merge.policy_order, folds=merge.policy_folds)
    return forest, rows



def _merged(forest, names: list[str]) -> dict[str, bool]:
    """Whether each demonstration's skills all joined the main chain.

    The main chain is the tree holding the most demonstrations; a demonstration is merged
    when each of its skills lies in a node of that tree shared with another demonstration.
    """
    trees = forest.trees
    if not trees:
        return dict.fromkeys(names, False)
    main = max(range(len(trees)), key=lambda i: len(trees[i].demos))
    out = {}
    for name in names:
        segs = forest.segments_of(name)
        out[name] = bool(segs) and all(
            forest.tree_of(nid) == main and len(forest.nodes[nid].demos) > 1
            for *_, nid in segs)
    return out


def _figures(out: Path, forest, demos, frames, rows, config, render: bool) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from cst_bayes.domains.corridor.world import wall_rectangles_cm
    from cst_bayes.plotting import plot_chain
    from cst_bayes.segmentation.chain import SkillChain

    written = []
    library = config.build_library()
    if demos:
        first = rows[0]
        chain = SkillChain.from_labels([r["start"] for r in first["raw"]],
                                       [r["abstraction"] for r in first["raw"]],
                                       demos[0].num_steps, demo=demos[0].name)
        fig = plot_chain(chain, demos[0], library)
        top = fig.axes[0]
        top.set_title(f"{demos[0].name}: {len(first['raw'])} segments; cf. Figure 13")
        fig.savefig(out / "figure13.png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        written.append("figure13.png")

    fig, ax = plt.subplots(figsize=(6, 7))
    for x, y, w, h in wall_rectangles_cm():
        ax.add_patch(Rectangle((x, y), w, h, color="0.4"))
    colours = dict(zip("abcdef", plt.cm.tab10.colors, strict=False))
    seen: set[str] = set()
    for frame, row in zip(frames, rows, strict=True):
        letters = skill_letters(row["kept"])
        kept = [r for r in row["raw"] if not (r["transient"] or r["wait"])]
        for i, seg in enumerate(kept):
            lab = letters[i] if letters else "?"
            c = colours.get(lab, "0.6")
            label = None if lab in seen else f"{lab}: {seg['abstraction']}"
            seen.add(lab)
            ax.plot(frame["x"].to_numpy()[seg["start"]:seg["end"]],
                    frame["y"].to_numpy()[seg["start"]:seg["end"]], color=c, lw=1.2,
                    label=label)
    ax.set_aspect("equal")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    ax.set_title(f"{len(demos)} usable demonstrations, coloured by skill")
    ax.legend(fontsize=7, loc="lower left")
    fig.savefig(out / "corridor_map.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append("corridor_map.png")

    if render:
        from cst_bayes.domains.corridor.sim import Corridor
        from cst_bayes.domains.red_room.render import render_image

        with Corridor(seed=0) as sim:
            render_image(sim, out / "corridor.png", 640, 480, eye=(-0.8, 2.6, 3.4),
                         target=(2.4, -0.4, 0.0))
        written.append("corridor.png")
    return written


def run(out: str | Path = "out", n_demos: int = 12, seed: int = 0, render: bool = False,
        progress: Callable[[str], None] | None = None, replay_trials: int = 10,
        config_overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the corridor experiment and write its outputs into ``out``.

    Args:
        out: the output folder.
        n_demos: teleoperated runs (the paper: 12).
        seed: seeds the runs (operators, starts, data loss, sensor noise) and the detector.
        render: also write a TinyRenderer image of the world.
        progress: called with one line per stage.
        replay_trials: replays per skill and demonstration count (0: no replay).
        config_overrides: settings passed to :func:`~.config.corridor_config`.

    Returns:
        The summary (also written as ``summary.json``).

    Raises:
        DemonstrationError: no demonstration is usable (nothing written that looks like a
            result).
    """
    from cst_bayes.domains.corridor.config import corridor_config
    from cst_bayes.domains.corridor.demos import record_demonstrations
    from cst_bayes.errors import DemonstrationError

    say = progress or (lambda msg: None)
    out = Path(out)
    t0 = time.perf_counter()
    say(f"teleoperating {n_demos} runs (simulated operator, 8 Hz)")
    recs = record_demonstrations(n_demos, seed)
    usable = [r for r in recs if r.usable]
    for r in recs:
        if not r.usable:
            say(f"  {r.name}: discarded: {r.discard_reason}")
    if not usable:
        raise DemonstrationError(f"none of the {n_demos} runs is usable: "
                                 + "; ".join(r.discard_reason for r in recs))
    config = corridor_config(seed=seed, **(config_overrides or {}))
    out.mkdir(parents=True, exist_ok=True)
    _write(out / "config.toml", config.to_toml())
    for r in recs:
        if r.frame is not None:
            _write(out / f"{r.name}.csv", r.frame.to_csv(index=False))
    demos = [config.demonstration(r.frame, name=r.name) for r in usable]
    say(f"segmenting {len(demos)} usable demonstrations and merging them")
    forest, rows = segment_and_merge(demos, config, progress=say)
    _write(out / "tree.json", forest.to_json(with_stats=False))
    merged = _merged(forest, [d.name for d in demos])
    by_name = {row["name"]: row for row in rows}
    demo_rows = []
    for r in recs:
        row = by_name.get(r.name)
        demo_rows.append({
            "file": f"{r.name}.csv" if r.frame is not None else None,
            "steps": 0 if r.frame is None else len(r.frame),
            "usable": r.usable, "discard_reason": r.discard_reason or None,
            "pause_s": round(r.plan.operator.pause, 2),
            "segments": row["raw"] if row else [],
            "skills": row["kept"] if row else [],
            "matches_table1": bool(row and skill_letters(row["kept"])),
            "merged": bool(merged.get(r.name, False)),
        })
    summary: dict[str, Any] = {
        "demonstrations": demo_rows,
        "tree": json.loads(forest.to_json(with_stats=False)),
        "usable": len(usable), "discarded": len(recs) - len(usable),
        "table1_matches": sum(d["matches_table1"] for d in demo_rows),
        "merged_into_one_chain": sum(d["merged"] for d in demo_rows),
        "trees": len(forest.trees), "skills": len(forest.nodes),
        "settings": {"segmentation": dict(config.model_options,
                                          expected_length=config.expected_length,
                                          max_particles=config.max_particles,
                                          resample_to=config.resample_to),
                     "merge": config.merge_settings.to_dict(),
                     "min_skill_steps": MIN_SKILL_STEPS},
        "replay": None,
    }
    if replay_trials > 0:
        from cst_bayes.domains.corridor.replay import demos_needed

        say(f"replaying each skill from perturbed starts ({replay_trials} per count)")
        good = [(d, r.frame, by_name[d.name]) for d, r in zip(demos, usable, strict=True)
                if skill_letters(by_name[d.name]["kept"])]
        summary["replay"] = demos_needed(good, config, trials=replay_trials, seed=seed,
                                         progress=say)
        if good:
            from cst_bayes.domains.corridor.replay import replay_chain

            say(f"replaying the whole chain a-f from {replay_trials} perturbed starts")
            summary["replay"]["chain"] = replay_chain(good, config, trials=replay_trials,
                                                      seed=seed, progress=say)
    summary["figures"] = _figures(out, forest, demos, [r.frame for r in usable], rows, config,
                                  render)
    _write(out / "table1.md", _table1(summary))
    summary["seconds"] = round(time.perf_counter() - t0, 1)
    _write(out / "summary.json", json.dumps(summary, indent=1, default=float))
    say(f"done in {summary['seconds']} s: {summary['table1_matches']}/{len(usable)} usable "
        f"demonstrations segment into a-f; {summary['merged_into_one_chain']} merge into one "
        "chain")
    return summary


def _table1(summary: dict[str, Any]) -> str:
    n = summary["usable"]
    rep = summary.get("replay") or {}
    needed = rep.get("demos_needed", {})
    lines = ["# Table 1: the paper's skills beside ours", "",
             f"{n + summary['discarded']} teleoperated runs, {summary['discarded']} discarded "
             f"for perceptual data loss (paper: 3 of 12); of the {n} usable, "
             f"{summary['table1_matches']} segment into the six skills a-f (paper: all 9) and "
             f"{summary['merged_into_one_chain']} merge into one chain (paper: 8 of 9).", "",
             "Rates: at the count that reached 9 of 10, or with every a-f demonstration "
             "('-': not reached).", "",
             "| # | abstraction | description | trajectories required (paper) | "
             "required, learned stop (ours) | rate | required, goal stop (ours) | rate |",
             "|---|---|---|---|---|---|---|---|"]
    goal = rep.get("goal_stop", {})

    def cell(value: Any, pct: bool = False) -> str:
        if value is None:
            return "-"
        return f"{100 * value:.0f}%" if pct else str(value)

    for letter, abstraction, text, paper in PAPER_TABLE1:
        lines.append(f"| {letter} | {abstraction} | {text} | {paper} | "
                     f"{cell(needed.get(letter))} | "
                     f"{cell(rep.get('rates', {}).get(letter), True)} | "
                     f"{cell(goal.get('demos_needed', {}).get(letter))} | "
                     f"{cell(goal.get('rates', {}).get(letter), True)} |")
    lines += ["", "Discarded runs:"]
    lines += [f"- {d['file'] or '(no file)'}: {d['discard_reason']}"
              for d in summary["demonstrations"] if not d["usable"]] or ["- none"]
    chain = rep.get("chain")
    if chain:
        lines += ["", f"Whole chain a-f (the six skills fitted from all {chain['demonstrations']} "
                  f"a-f demonstrations, each handing over to the next), {chain['trials']} "
                  "perturbed starts: the panel pressed from "
                  f"{100 * chain['learned']['rate']:.0f}% with the learned stops (skills "
                  f"completed per start: {chain['learned']['reached']}) and "
                  f"{100 * chain['goal']['rate']:.0f}% with the goal stops "
                  f"({chain['goal']['reached']})."]
    if rep:
        lines += ["", rep.get("note", "")]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover
    import sys

    run(sys.argv[1] if len(sys.argv) > 1 else "out", progress=print, replay_trials=0)
