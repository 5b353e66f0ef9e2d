"""Figure 11 end to end: trees -> options -> learning curves -> summary.json, curves.csv, PNG.

:func:`run` reads (or builds) the pairs' skill trees, runs each agent of
:mod:`.learning` for ``runs`` x ``episodes`` and writes into a folder:

* ``summary.json``: ``{"runs", "episodes", "agents", "curves": {agent: [mean return per
  episode]}, "ci95": {agent: [half-width]}, "at": {agent: {episode: mean}}, "steps": {agent:
  [mean steps per episode]}, "reached": {agent: [share of runs in the hole per episode]},
  "cap": the step cap, "capped": {agent: [share of runs whose episode ended at the cap]},
  "capped_after_50": {agent: that share over every episode after the 50th, or null},
  "blocks": {agent: {"1-25": {"return", "reached", "capped"}, ...}} (:func:`blocks`),
  "run_ids": "A-B", "of_runs", "trees": {"folder", "skills", "digest"}, "chains": {agent:
  [learned skills per run]}, "settings", "jobs", "code" (:func:`provenance`), "seconds"}``;
* ``curves.csv``: one row per (agent, run, episode): ``agent, run, episode, return, steps,
  reached`` (1 when the episode ended in the hole; ``run`` is the run's number in the
  experiment, ``A..B`` for a part learned with ``only_runs``, which :mod:`.combine` joins);
* ``figure11.png``: the mean curves with their 95% bands, and below them the share of runs
  that reached the hole in each episode.

The 95% band is the t interval of the mean over runs, ``mean +- t_{0.975, runs-1} sd /
sqrt(runs)``.
"""

from __future__ import annotations

import io
import json
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["REPORT_EPISODES", "CAP_AFTER", "BLOCK", "blocks", "load_trees",
           "ci95", "trees_digest", "provenance", "run_span", "run"]

REPORT_EPISODES = (1, 5, 10, 20, 50, 100, 150)
"""The episodes at which ``summary.json`` reports the curves' values (those within the run)."""

CAP_AFTER = 50
"""``summary.json``'s ``capped_after_50``: the share of an agent's episodes after this one that
ended at the step cap (an experiment whose cap does not shape its curves keeps it small)."""

BLOCK = 25
"""Episodes per block of ``summary.json``'s ``blocks``."""


def blocks(returns: np.ndarray, reached: np.ndarray, capped: np.ndarray,
           size: int = BLOCK) -> dict[str, dict[str, float]]:
    """Per block of ``size`` episodes (``"1-25"``, ...; the last may be shorter): the mean
    return, and the shares of episodes that ended in the hole and at the cap, over runs and
    the block's episodes. Inputs are ``(runs, episodes)``."""
    out = {}
    n = returns.shape[1]
    for lo in range(0, n, size):
        hi = min(lo + size, n)
        out[f"{lo + 1}-{hi}"] = {"return": round(float(returns[:, lo:hi].mean()), 1),
                                 "reached": round(float(np.mean(reached[:, lo:hi])), 3),
                                 "capped": round(float(np.mean(capped[:, lo:hi])), 3)}
    return out


def run_span(ids: Sequence[int]) -> str:
    """Sorted run numbers as ranges: ``[0, 1, 2, 5, 7, 8] -> "0-2,5,7-8"``."""
    ids = sorted(int(i) for i in ids)
    spans: list[str] = []
    i = 0
    while i < len(ids):
        j = i
        while j + 1 < len(ids) and ids[j + 1] == ids[j] + 1:
            j += 1
        spans.append(str(ids[i]) if i == j else f"{ids[i]}-{ids[j]}")
        i = j + 1
    return ",".join(spans)


def load_trees(folder: str | Path, sim) -> list[list[dict[str, Any]]]:
    """Every pair's skill data from a ``cst-bayes pinball trees`` output folder
    (``tree{p}.json`` with ``demo{2p}.csv`` and ``demo{2p+1}.csv``).

    Raises:
        ConfigError: the folder holds no tree, or a tree's demonstration CSV is missing.
    """
    import pandas as pd

    from cst_bayes.domains.pinball.learning import skill_data
    from cst_bayes.errors import ConfigError
    from cst_bayes.trees import SkillForest

    folder = Path(folder)
    paths = sorted(folder.glob("tree[0-9]*.json"), key=lambda p: p.name)
    paths = [p for p in paths if not p.stem.endswith("_nobias")]
    if not paths:
        raise ConfigError(f"--trees {folder}: no tree{{p}}.json here; run `cst-bayes pinball "
                          f"trees --out {folder}` first")
    trees = []
    for p in paths:
        k = int(p.stem[4:])
        names = (f"demo{2 * k}", f"demo{2 * k + 1}")
        missing = [n for n in names if not (folder / f"{n}.csv").exists()]
        if missing:
            raise ConfigError(f"--trees {folder}: {p.name} needs {', '.join(missing)}.csv")
        forest = SkillForest.from_json(p.read_text())
        frames = {n: pd.read_csv(folder / f"{n}.csv") for n in names}
        trees.append(skill_data(forest, frames, sim))
    return trees


def ci95(returns: np.ndarray) -> np.ndarray:
    """Half-width of the 95% t interval of the mean over runs (axis 0); 0 for one run."""
    from scipy import stats

    n = returns.shape[0]
    if n < 2:
        return np.zeros(returns.shape[1])
    return stats.t.ppf(0.975, n - 1) * returns.std(axis=0, ddof=1) / np.sqrt(n)


def trees_digest(folder: str | Path) -> str:
    """SHA-256 of a trees folder's ``tree*.json`` (with and without the bias) and
    ``demo{i}.csv`` files (names and bytes, in name order): parts of one experiment must have
    learned from the same trees."""
    import hashlib

    h = hashlib.sha256()
    folder = Path(folder)
    files = sorted([*folder.glob("tree[0-9]*.json"), *folder.glob("demo[0-9]*.csv")],
                   key=lambda p: p.name)
    for p in files:
        h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def provenance() -> dict[str, Any]:
    """The code a result came from: the package version, JAX's, and where the package is a git
    checkout its commit and whether tracked files were modified (None where git cannot say);
    parts of one experiment (:mod:`.combine`) should come from the same code."""
    import subprocess
    from importlib import metadata

    import jax

    try:
        version = metadata.version("cst_bayes")
    except metadata.PackageNotFoundError:
        version = None
    here = Path(__file__).resolve().parent
    commit = modified = None
    try:
        git = ["git", "-C", str(here)]
        commit = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True,
                                check=True, timeout=10).stdout.strip()
        status = subprocess.run([*git, "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, check=True, timeout=10).stdout
        modified = bool(status.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    return {"cst_bayes": version, "jax": jax.__version__, "commit": commit,
            "modified": modified}


def _write(out: Path, summary: dict[str, Any], ids: dict[str, np.ndarray],
           returns: dict[str, np.ndarray], steps: dict[str, np.ndarray],
           reached: dict[str, np.ndarray]) -> dict[str, Any]:
    """Add the curves to ``summary`` (mean, band, values at :data:`REPORT_EPISODES`, steps,
    share in the hole; each agent's arrays are ``(runs, episodes)`` with run numbers
    ``ids[agent]``) and write ``summary.json``, ``curves.csv`` and ``figure11.png`` into
    ``out``, each file atomically (the summary last)."""
    from cst_bayes.output import atomic_write

    agents, episodes = summary["agents"], summary["episodes"]
    cap = int(summary["settings"]["max_steps"])
    curves = {a: returns[a].mean(axis=0) for a in agents}
    share = {a: reached[a].mean(axis=0) for a in agents}
    bands = {a: ci95(returns[a]) for a in agents}
    capped = {a: (np.asarray(steps[a]) >= cap) & ~np.asarray(reached[a], bool) for a in agents}
    late = {a: (round(float(capped[a][:, CAP_AFTER:].mean()), 4) if episodes > CAP_AFTER
                else None) for a in agents}
    summary = {**summary,
               "curves": {a: [round(float(v), 2) for v in curves[a]] for a in agents},
               "ci95": {a: [round(float(v), 2) for v in bands[a]] for a in agents},
               "at": {a: {str(e): round(float(curves[a][e - 1]), 1) for e in REPORT_EPISODES
                          if e <= episodes} for a in agents},
               "steps": {a: [round(float(v), 1) for v in steps[a].mean(axis=0)]
                         for a in agents},
               "reached": {a: [round(float(v), 3) for v in share[a]] for a in agents},
               "cap": cap,
               "capped": {a: [round(float(v), 3) for v in capped[a].mean(axis=0)]
                          for a in agents},
               f"capped_after_{CAP_AFTER}": late,
               "blocks": {a: blocks(returns[a], reached[a], capped[a]) for a in agents}}
    rows = ["agent,run,episode,return,steps,reached"]
    for a in agents:
        R, S, D = returns[a], steps[a], reached[a]
        for i, r in enumerate(ids[a]):
            rows += [f"{a},{r},{e + 1},{R[i, e]:.1f},{S[i, e]},{int(D[i, e])}"
                     for e in range(episodes)]
    png = _figure(curves, bands, summary["runs"], share)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "curves.csv", "\n".join(rows) + "\n")
    atomic_write(out / "figure11.png", png)
    atomic_write(out / "summary.json", json.dumps(summary, indent=1))
    return summary


def _figure(curves: dict[str, np.ndarray], bands: dict[str, np.ndarray], runs: int,
            reached: dict[str, np.ndarray] | None = None) -> bytes:
    """The learning curves with their bands; below them (``reached``), the share of runs whose
    episode ended in the hole (a return can rise without reaching the hole: coasting costs 1
    a step, a thrust 5)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {"cst": "CST", "skill_chaining": "Skill chaining",
              "pre_learned": "Pre-learned skills", "flat": "Flat (no options)",
              "replay_chaining": "Replay, then skill chaining"}
    if reached is None:
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
    else:
        fig, (ax, ax2) = plt.subplots(2, 1, figsize=(6.5, 6.4), sharex=True,
                                      height_ratios=(2.2, 1))
    names = list(curves)
    for k, name in enumerate(names):
        mean = curves[name]
        x = np.arange(1, len(mean) + 1)
        label = labels.get(name, name)
        # a curve drawn under a later, identical one would vanish: say so in the legend
        same = [labels.get(n, n) for n in names[k + 1:] if np.array_equal(curves[n], mean)]
        if same:
            label += f" (= {same[-1]}, drawn over it)"
        ax.plot(x, mean, label=label)
        ax.fill_between(x, mean - bands[name], mean + bands[name], alpha=0.25)
    ax.set_ylabel("Return")
    ax.set_title(f"Learning curves on Pinball, {runs} runs, 95% bands (cf. Figure 11)")
    ax.legend()
    if reached is None:
        ax.set_xlabel("Episode")
    else:
        for name in names:
            ax2.plot(np.arange(1, len(reached[name]) + 1), reached[name],
                     label=labels.get(name, name))
        ax2.set_ylim(-0.03, 1.03)
        ax2.set_xlabel("Episode")
        ax2.set_ylabel("Share in the hole")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _worker_learn(args: tuple, queue) -> dict[str, Any]:
    """The second process's part of :func:`_learn_split` (module level: ``spawn`` pickles it)."""
    from cst_bayes.domains.pinball.learning import learn

    agents, runs, first, episodes, trees, pinball_map, kw, core = args
    if core is not None:
        os.sched_setaffinity(0, {core})
    tag = _runs_tag(first, runs)

    def progress(agent: str, e: int, n: int) -> None:
        queue.put((f"{agent} {tag}", e, n))

    try:
        return learn(agents, runs, episodes, trees, pinball_map, progress=progress,
                     first_run=first, **kw)
    finally:
        queue.put(None)


def _runs_tag(first: int, runs: int) -> str:
    return f"[runs {first}-{first + runs - 1}]"


def _learn_split(agents, runs, episodes, trees, pinball_map, kw, progress, first: int = 0):
    """:func:`~.learning.learn` of every agent's runs ``first .. first + runs - 1``, the first
    ``ceil(runs / 2)`` of them here and the others in a second (``spawn``) process, each
    pinned to its own core; the second process's progress is relayed through a queue to
    ``progress`` (each process's agents are tagged with their runs); returns the merged result
    (runs concatenated in order; an agent's seconds are the longer of the two processes')."""
    import multiprocessing
    import threading
    from concurrent.futures import ProcessPoolExecutor

    from cst_bayes.domains.pinball.learning import learn

    cores = sorted(os.sched_getaffinity(0))
    mine, theirs = (cores[0], cores[1]) if len(cores) >= 2 else (None, None)
    n_here = (runs + 1) // 2
    tag = _runs_tag(first, n_here)

    def progress_here(agent: str, e: int, n: int) -> None:
        if progress is not None:
            progress(f"{agent} {tag}", e, n)

    ctx = multiprocessing.get_context("spawn")
    with ctx.Manager() as manager, ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        queue = manager.Queue()

        def relay() -> None:
            while (msg := queue.get()) is not None:
                if progress is not None:
                    progress(*msg)

        reader = threading.Thread(target=relay, daemon=True)
        reader.start()
        fut = pool.submit(_worker_learn, (agents, runs - n_here, first + n_here, episodes,
                                          trees, pinball_map, kw, theirs), queue)
        before = os.sched_getaffinity(0)
        try:
            if mine is not None:
                os.sched_setaffinity(0, {mine})
            here = learn(agents, n_here, episodes, trees, pinball_map, progress=progress_here,
                         first_run=first, **kw)
        finally:
            os.sched_setaffinity(0, before)
        there = fut.result()
        reader.join(timeout=10)
    merged: dict[str, Any] = {}
    for key, part in here.items():
        if key == "seconds":
            merged[key] = {a: max(v, there[key][a]) for a, v in part.items()}
        elif key in ("returns", "steps", "reached"):
            merged[key] = {a: np.concatenate([v, there[key][a]]) for a, v in part.items()}
        else:  # per-run lists
            merged[key] = {a: list(v) + list(there[key][a]) for a, v in part.items()}
    return merged


def run(out: str | Path, runs: int = 10, episodes: int = 60,
        agents: Sequence[str] = ("cst", "skill_chaining", "pre_learned"), seed: int = 0,
        trees: str | Path | None = None, pairs: int = 1, max_steps: int | None = None,
        pretrain: int | None = None,
        progress: Callable[[str, int, int], None] | None = None,
        say: Callable[[str], None] | None = None, jobs: int | None = None,
        precision: str = "float32", only_runs: tuple[int, int] | None = None
        ) -> dict[str, Any]:
    """Run the learning experiment and write its outputs into ``out``.

    With ``jobs=2`` the runs are learned in two processes, one core each: the first half of
    every agent's runs in this one, the second half in a second (:func:`_learn_split`). A
    run's episodes depend only on the seed and its number, so the outputs are the same as
    with ``jobs=1`` (the tests compare them).

    Args:
        out: output folder.
        runs: runs per agent (CST run ``r`` uses tree ``r % len(trees)``).
        episodes: episodes per run.
        agents: names from :data:`~.learning.AGENTS`.
        seed: seeds the runs (and the trees' expert and detector when they are built here).
        trees: a ``cst-bayes pinball trees`` output folder; None builds ``pairs`` pairs' trees
            into ``out/trees`` first (:func:`~.experiment.run`).
        pairs: pairs to build when ``trees`` is None.
        max_steps: the episode cap (default :data:`~.learning.AGENT`'s).
        pretrain: skill-chaining episodes whose skills the pre-learned agents get (default
            ``episodes``; the paper: 250).
        progress: ``(agent, episode, episodes)`` after each episode.
        say: one line per stage.
        jobs: 1 or 2 processes (None: 2 where this process may use two or more cores and
            there are two or more runs, else 1).
        precision: the learners' precision, ``"float32"`` or ``"float64"``
            (:data:`~.learning.PRECISION`; the simulator is float64 either way).
        only_runs: ``(a, b)``: learn only runs ``a..b`` (inclusive) of the ``runs``, a part
            of the experiment that :func:`.combine.combine` joins with the others (the same
            trees and settings); None: all of them.
    """
    from cst_bayes.domains.pinball.experiment import MAP
    from cst_bayes.domains.pinball.learning import (
        AGENT,
        AGENTS,
        CHAIN,
        SETTLE,
        SETTLED,
        learn,
    )
    from cst_bayes.domains.pinball.maps import load_map
    from cst_bayes.domains.pinball.sim import Pinball
    from cst_bayes.errors import ConfigError

    bad = [a for a in agents if a not in AGENTS]
    if bad or not agents:
        raise ConfigError(f"--agents: unknown {bad or 'none given'}; choose from {list(AGENTS)}")
    if runs < 1 or episodes < 1:
        raise ConfigError(f"--runs and --episodes must be >= 1, got {runs} and {episodes}")
    if pretrain is not None and pretrain < 1:
        raise ConfigError(f"--pretrain must be >= 1 episode, got {pretrain}")
    cfg = AGENT if max_steps is None else AGENT._replace(max_steps=int(max_steps))
    if cfg.max_steps < 1:
        raise ConfigError(f"--max-steps must be >= 1, got {cfg.max_steps}")
    if precision not in ("float32", "float64"):
        raise ConfigError(f"--precision must be float32 or float64, got {precision!r}")
    if jobs is not None and jobs not in (1, 2):
        raise ConfigError(f"--jobs must be 1 or 2, got {jobs}")
    if jobs is None:
        jobs = 2 if len(os.sched_getaffinity(0)) >= 2 else 1
    first, n_runs = 0, runs
    if only_runs is not None:
        a, b = (int(v) for v in only_runs)
        if not 0 <= a <= b < runs:
            raise ConfigError(f"--only-runs {a}-{b}: needs 0 <= A <= B < --runs ({runs}); "
                              f"the runs are numbered 0-{runs - 1}")
        first, n_runs = a, b - a + 1
    if n_runs < 2:
        jobs = 1
    tell = say or (lambda msg: None)
    t0 = time.perf_counter()
    out = Path(out)
    m = load_map(MAP)
    sim = Pinball(m)
    if trees is None:
        from cst_bayes.domains.pinball.experiment import run as run_trees

        trees = out / "trees"
        tell(f"building {pairs} pair(s) of skill trees into {trees}")
        run_trees(trees, pairs=pairs, seed=seed, progress=say, figures=False)
    skill_trees = load_trees(trees, sim)
    tell(f"{len(skill_trees)} tree(s): {[len(t) for t in skill_trees]} skills")
    kw = {"seed": seed, "cfg": cfg, "pretrain": pretrain, "precision": precision}
    half = first + (n_runs + 1) // 2
    if jobs == 2:
        tell(f"learning runs {first}-{half - 1} here and {half}-{first + n_runs - 1} in a "
             f"second process")
        res = _learn_split(list(agents), n_runs, episodes, skill_trees, m, kw, progress,
                           first=first)
    else:
        tell(f"learning runs {run_span(range(first, first + n_runs))}")
        res = learn(agents, n_runs, episodes, skill_trees, m, progress=progress,
                    first_run=first, **kw)
    summary = {
        "runs": n_runs, "episodes": episodes, "agents": list(agents),
        "run_ids": run_span(range(first, first + n_runs)), "of_runs": runs,
        "trees": {"folder": str(trees), "skills": [len(t) for t in skill_trees],
                  "digest": trees_digest(trees)},
        "chains": res["chains"],
        "settings": {**cfg._asdict(), **{f"chain_{k}": v for k, v in CHAIN._asdict().items()},
                     "pretrain": episodes if pretrain is None else pretrain,
                     "settle": list(SETTLE), "settled": list(SETTLED),
                     "seed": seed, "map": MAP, "precision": precision},
        "jobs": jobs, "code": provenance(),
        "seconds": {**{a: round(res["seconds"][a], 1) for a in agents},
                    "total": round(time.perf_counter() - t0, 1)},
    }
    ids = np.arange(first, first + n_runs)
    return _write(out, summary, {a: ids for a in agents}, res["returns"], res["steps"],
                  res["reached"])
