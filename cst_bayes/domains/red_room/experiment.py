"""The Red Room experiment end to end (Section 7): learn, demonstrate, segment, merge, report.

:func:`run` learns the task by exploration and value iteration, records demonstrations of the
learned controller sequence, segments and merges them into a skill tree with CST, and writes
into a folder: the demonstrations as CSV with their config TOML (so ``cst-bayes segment`` and
``cst-bayes tree`` can be rerun on them), ``tree.json``, ``summary.json``, ``table2.md`` and
figures.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["PAPER_TABLE2", "MERGE_PRIOR", "run"]

MERGE_PRIOR: dict[str, float] = {"sigma2_v": 40.0**2, "beta_v": 1000.0}
"""The merge model's noise prior used here instead of the paper's flat one (sigma2_v = 500^2,
beta_v = 1e-6; docs/red_room.md).

With a flat prior each hypothesis fits its own noise variance, and Eq. 15's block basis (twice
the weights) fits two long drive-through segments so much more tightly that "separate" wins and
the chains do not merge. An informative prior judges both hypotheses against the same expected
noise (docs/paper.md, "What the merge prior sees"; the evidence for this domain is in
docs/red_room.md)."""

PAPER_TABLE2 = (
    ("A", "torso-button", "Align with the button."),
    ("B", "torso-button", "Turn and approach the button."),
    ("C", "hand-button", "Push the button."),
    ("D", "torso-handle", "Align with the handle."),
    ("E", "torso-handle", "Turn and approach the handle."),
    ("F", "hand-handle", "Pull the handle."),
    ("G", "torso-entrance", "Align with the entrance."),
    ("H", "torso-entrance", "Turn and drive through the entrance."),
    ("I", "torso-switch", "Approach the switch."),
    ("J", "hand-switch", "Press the switch."),
)
"""The paper's Table 2: letter, abstraction, description."""


@contextlib.contextmanager
def _second_process():
    """A one-worker process pool (``spawn``: pybullet and XLA state are not fork-safe)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
    try:
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _write(path: Path, data: str | bytes) -> None:
    from cst_bayes.output import atomic_write

    atomic_write(path, data)



def _figure15(chain: Any, demo: Any, library: Any) -> Figure:
    """The paper's Figure 15 for one demonstration: :func:`cst_bayes.plotting.plot_chain` with
    one title, plot_chain's own (demonstration, skills, method, log MAP), citing the figure.

    Args:
        chain: the demonstration's segmentation (a :class:`~cst_bayes.SkillChain`).
        demo: the demonstration.
        library: the abstraction library.

    Returns:
        The matplotlib Figure.
    """
    from cst_bayes.plotting import plot_chain

    fig = plot_chain(chain, demo, library)
    top = fig.axes[0]  # the return panel, which plot_chain titles
    top.set_title(f"{top.get_title()}; cf. Figure 15")
    return fig


def _figures(out: Path, forest, demos, chains, library, render: bool, seed: int) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cst_bayes.domains.red_room.render import draw_room, render_image
    from cst_bayes.domains.red_room.sim import RedRoom
    from cst_bayes.plotting import abstraction_colors, plot_forest

    written = []
    fig = _figure15(chains[0], demos[0], library)
    fig.savefig(out / "figure15.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append("figure15.png")

    fig, ax = plt.subplots(figsize=(8, 6))
    draw_room(ax, door_open=True)
    colors = abstraction_colors(library.names)
    seen: set[str] = set()
    for demo in demos:
        frame = demo.frame
        for start, end, abstraction, _ in forest.segments_of(demo.name):
            label = abstraction if abstraction not in seen else None
            seen.add(abstraction)
            ax.plot(frame["x"].to_numpy()[start:end], frame["y"].to_numpy()[start:end],
                    color=colors[abstraction], lw=1.2, label=label)
    ax.set_title(f"{len(demos)} demonstrations, coloured by skill abstraction")
    ax.legend(fontsize=7, loc="upper left")
    fig.savefig(out / "room_map.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append("room_map.png")

    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # constrained layout on a deep tree
        fig = plot_forest(forest)
        fig.savefig(out / "tree.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append("tree.png")

    if render:
        with RedRoom(seed=seed) as sim:
            render_image(sim, out / "room.png", 640, 480)
        written.append("room.png")
    return written


def run(
    out: str | Path = "out",
    n_demos: int = 5,
    seed: int = 0,
    render: bool = True,
    progress: Callable[[str], None] | None = None,
    replay_trials: int = 20,
    replay_augment: int = 5,
    parallel: bool | None = None,
    learner: Callable[..., Any] | None = None,
) -> dict[str, Any]:
    """Run the Red Room experiment and write its outputs into ``out``.

    Args:
        out: the output folder.
        n_demos: number of demonstrations.
        seed: seeds the learner, the demonstrations, the detector and the replay offsets.
        render: also write a TinyRenderer image of the room.
        progress: called with one line per stage.
        replay_trials: replays of each skill and of the whole chain, per policy kind
            (:mod:`cst_bayes.domains.red_room.replay`; 0: no replay).
        replay_augment: start poses of the perturbed innate executions that the
            ``ridge_aug`` policies are also trained on
            (:func:`~cst_bayes.domains.red_room.replay.perturbed_executions`).
        parallel: learn in a second process while this one records and merges the
            demonstrations (default: when the process may use two or more cores). The
            demonstrations are then recorded from the optimal controller sequence before the
            learner has finished, and the learner is required to find exactly that sequence
            (:meth:`~cst_bayes.domains.red_room.learning.LearningResult.require_optimal`)
            before anything is written; since recording is deterministic given the sequence
            and the seed, the outputs are identical to a sequential run's.
        learner: the task learner, called as ``learner(seed=seed)`` and returning a
            :class:`~cst_bayes.domains.red_room.learning.LearningResult` (default
            :func:`~cst_bayes.domains.red_room.learning.learn_task`); a module-level function
            when ``parallel`` (it is sent to the second process by reference).

    Returns:
        The summary (also written as ``summary.json``).

    Raises:
        LearningError: the task learner did not find the optimal controller sequence (checked
            before any output is written).
    """
    from cst_bayes.domains.red_room.config import red_room_config
    from cst_bayes.domains.red_room.learning import OPTIMAL_POLICY, learn_task
    from cst_bayes.domains.red_room.recorder import record_demonstrations
    from cst_bayes.trees import build_tree

    say = progress or (lambda msg: None)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()

    config = red_room_config(seed=seed, merge=MERGE_PRIOR)
    library = config.build_library()
    chains: list = []

    def demonstrate_and_merge(policy):
        say(f"recording {n_demos} demonstrations at 8 Hz")
        frames = record_demonstrations(n=n_demos, seed=seed, policy=policy)
        demos = [config.demonstration(frame, name=f"demo{k}") for k, frame in enumerate(frames)]
        say("segmenting and merging (online MAP detector, then Eq. 12 vs Eq. 15)")
        forest = build_tree(demos, config, method="online", library=library,
                            progress=lambda name, chain: (chains.append(chain),
                                                          say(f"  {name}: {len(chain)} skills")))
        return frames, demos, forest

    if parallel is None:
        parallel = len(os.sched_getaffinity(0)) >= 2
    if parallel:
        # Speculative: the task learner (pybullet, one core) runs in a second process while
        # this one demonstrates the optimal sequence and builds the tree; the learner must then
        # find exactly that sequence, or nothing is written (see the docstring).
        say("learning the task (exploration + value iteration) in a second process")
        with _second_process() as pool:
            learned = pool.submit(learner or learn_task, seed=seed)
            frames, demos, forest = demonstrate_and_merge(OPTIMAL_POLICY)
            say("waiting for the learner")
            learning = learned.result()
    else:
        say("learning the task (exploration + value iteration)")
        learning = (learner or learn_task)(seed=seed)
    # a non-optimal policy would be demonstrated, segmented and reported as if it were the task
    learning.require_optimal(seed)
    say(f"  {learning.episodes} episodes, policy: {' -> '.join(learning.policy)}")
    if not parallel:
        frames, demos, forest = demonstrate_and_merge(learning.policy)
    _write(out / "config.toml", config.to_toml())
    for k, frame in enumerate(frames):
        _write(out / f"demo{k}.csv", frame.to_csv(index=False))
    _write(out / "tree.json", forest.to_json(with_stats=False))

    expected = [abstraction for _, abstraction, _ in PAPER_TABLE2]
    tree_of_first = forest.tree_of(forest.segments_of(demos[0].name)[0][3])
    rows = []
    for demo, frame in zip(demos, frames, strict=True):
        segs = forest.segments_of(demo.name)
        merged = all(forest.tree_of(nid) == tree_of_first
                     and len(forest.nodes[nid].demos) == len(demos) for *_, nid in segs)
        rows.append({
            "file": f"demo{len(rows)}.csv", "steps": len(frame),
            "segments": [{"start": s, "end": e, "abstraction": a} for s, e, a, _ in segs],
            "matches_table2": [a for _, _, a, _ in segs] == expected,
            "merged": bool(merged),
        })
    appeared = [sum(1 for r in rows if len(r["segments"]) > i
                    and r["segments"][i]["abstraction"] == a) for i, a in enumerate(expected)]
    summary = {
        "demonstrations": rows,
        "tree": json.loads(forest.to_json(with_stats=False)),
        "learning": {"episodes": learning.episodes,
                     "episode_seconds": [round(float(s), 3) for s in learning.episode_seconds],
                     "episode_sim_seconds": [round(float(s), 1)
                                             for s in learning.episode_sim_seconds],
                     "policy": list(learning.policy), "optimal": bool(learning.optimal)},
        "trees": len(forest.trees),
        "skills": len(forest.nodes),
        "table2_matches": int(sum(r["matches_table2"] for r in rows)),
        "all_merged": bool(all(r["merged"] for r in rows)),
        "replay": None,
        "seconds": None,
    }
    replay = None
    if replay_trials > 0:
        from cst_bayes.domains.red_room.replay import PERTURBATION, replay_forest

        say(f"replaying every skill and the chain from {replay_trials} perturbed starts "
            "(spline, ridge and ridge_aug policies)")
        replay = replay_forest(forest, {d.name: f for d, f in zip(demos, frames, strict=True)},
                               trials=replay_trials, seed=seed,
                               augment_runs=replay_augment, progress=say)
        summary["replay"] = {
            "policy": "spline", "per_skill": replay.per_skill["spline"],
            "chain": replay.chain["spline"], "trials": replay_trials,
            "augment_runs": replay_augment,
            "perturbation": {"torso_cm_rad": list(PERTURBATION["torso"]),
                             "hand_cm": list(PERTURBATION["hand"]),
                             "chain_start_cm_rad": list(PERTURBATION["start"])},
            "by_policy": {k: {"per_skill": replay.per_skill[k], "chain": replay.chain[k]}
                          for k in replay.per_skill}}
        for kind, rates in replay.per_skill.items():
            say(f"  {kind}: chain {replay.chain[kind]:.0%}; "
                + ", ".join(f"{k} {v:.0%}" for k, v in rates.items()))
    say("figures")
    summary["figures"] = _figures(out, forest, demos, chains, library, render, seed)

    kinds = list(replay.per_skill) if replay is not None else []
    lines = ["# Table 2: the paper's skills beside ours", "",
             f"{len(demos)} demonstrations; {summary['table2_matches']} match the paper's ten "
             f"skills exactly; {len(forest.trees)} tree(s), {len(forest.nodes)} skills.", "",
             "| # | abstraction (paper) | description | in how many demos (ours) |"
             + "".join(f" replay ({k}) |" for k in kinds),
             "|---|---|---|---|" + "---|" * len(kinds)]
    from cst_bayes.domains.red_room.recorder import EXPECTED_SKILLS

    for (letter, abstraction, text), count, skill in zip(PAPER_TABLE2, appeared,
                                                         EXPECTED_SKILLS, strict=True):
        rates = "".join(f" {100 * replay.per_skill[k][skill]:.0f}% |"
                        if skill in replay.per_skill[k] else " - |" for k in kinds)
        lines.append(f"| {letter} | {abstraction} | {text} | {count} of {len(demos)} |"
                     + rates)
    if replay is not None:
        tp, th = PERTURBATION["torso"]
        hp = PERTURBATION["hand"][0]
        lines += ["", "Whole chain replayed from the start: "
                  + ", ".join(f"{k} {100 * replay.chain[k]:.0f}%" for k in kinds)
                  + f" ({replay_trials} perturbed starts each). Perturbations (uniform, "
                  f"redrawn when the robot would touch a wall or object): a torso skill's start "
                  f"and the chain's start pose moved by up to +-{tp:.0f} cm in x and in y and "
                  f"turned by up to +-{th:.2f} rad; a hand skill's start, the hand moved by up "
                  f"to +-{hp:.0f} cm in x, y (with the torso) and z. Replay policies: `spline`, "
                  "smoothing splines through one demonstration of the skill in its own "
                  "abstraction's variables, tracked in closed loop (the paper's policy for this "
                  "domain); `ridge`, the tree skills' ridge regressions on a 5th-order Fourier "
                  "basis (Section 6.1), trained on the merged demonstrations; `ridge_aug`, the "
                  "same regressions also trained on the innate controllers executed from "
                  "perturbed skill starts (other seeds than the replay's); both ridge kinds stop "
                  "when the skill's value fit says its goal is reached. A replay succeeds when "
                  "the skill's ground-truth goal holds (cst_bayes/domains/red_room/replay.py)."]
    _write(out / "table2.md", "\n".join(lines) + "\n")
    summary["seconds"] = round(time.perf_counter() - t0, 1)
    _write(out / "summary.json", json.dumps(summary, indent=1, default=float))
    say(f"done in {summary['seconds']} s: {summary['table2_matches']}/{len(demos)} match Table 2,"
        f" all merged: {summary['all_merged']}")
    return summary


if __name__ == "__main__":  # pragma: no cover
    import sys

    run(sys.argv[1] if len(sys.argv) > 1 else "out", progress=print)
