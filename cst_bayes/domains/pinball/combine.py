"""Join the parts of one learning experiment (``cst-bayes pinball learn --only-runs A-B``).

A run's episodes depend only on the seed and the run's number (:func:`.learning.learn`), so
the runs of one experiment can be learned in parts (on several machines, or in several
sittings) and joined afterwards: :func:`combine` checks that the parts belong to one
experiment (the same episodes, agents, settings and trees, no run twice), puts their runs in
order and writes the same three files as :func:`.figure11.run`. The joined ``curves.csv`` is
the one a single run over the same runs writes (the tests compare them); the summary's
``seconds`` are the parts' seconds added up, and ``parts`` lists each part's runs, seconds,
jobs and code (:func:`.figure11.provenance`; parts from different code are joined, and their
``code`` entries show it: a change that alters a run's arithmetic makes its part another
experiment's, which no check on the outputs can see).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cst_bayes.domains.pinball.figure11 import _write, run_span

__all__ = ["combine", "run_span"]

_SAME = ("episodes", "agents", "settings")


def _read(part: Path) -> tuple[dict[str, Any], Any]:
    import pandas as pd

    from cst_bayes.errors import ConfigError

    files = [part / "summary.json", part / "curves.csv"]
    missing = [f.name for f in files if not f.is_file()]
    if missing:
        raise ConfigError(f"part {part}: no {' or '.join(missing)}; give `cst-bayes pinball "
                          f"learn` output folders")
    summary = json.loads(files[0].read_text())
    frame = pd.read_csv(files[1])
    cols = ["agent", "run", "episode", "return", "steps", "reached"]
    if list(frame.columns) != cols:
        raise ConfigError(f"part {part}: curves.csv has columns {list(frame.columns)}, "
                          f"expected {cols}")
    return summary, frame


def combine(parts: Sequence[str | Path], out: str | Path, partial: bool = False
            ) -> dict[str, Any]:
    """Join learning-experiment parts into ``out`` (``summary.json``, ``curves.csv``,
    ``figure11.png``; :func:`.figure11.run`'s formats).

    Args:
        parts: ``cst-bayes pinball learn`` output folders of one experiment.
        out: the folder to write (not one of the parts).
        partial: allow parts that do not hold all ``of_runs`` runs of the experiment (the
            summary then says ``"complete": false`` and which runs it holds).

    Raises:
        ConfigError: a part is not a learn output, the parts differ in episodes, agents,
            settings, trees or number of runs, a run is in two parts, ``out`` is a part, or
            (without ``partial``) runs are missing. Nothing is written then.
    """
    from cst_bayes.errors import ConfigError

    if not parts:
        raise ConfigError("combine: give at least one part (a `cst-bayes pinball learn "
                          "--only-runs A-B` output folder)")
    paths = [Path(p) for p in parts]
    out = Path(out)
    if any(out.resolve() == p.resolve() for p in paths):
        raise ConfigError(f"--out {out} is one of the parts; write the joined output elsewhere")
    read = [_read(p) for p in paths]
    first, _ = read[0]
    for p, (s, _) in zip(paths[1:], read[1:], strict=True):
        for key in _SAME:
            if s.get(key) != first.get(key):
                diff = key
                if key == "settings":
                    diff = ", ".join(k for k in sorted(set(s[key]) | set(first[key]))
                                     if s[key].get(k) != first[key].get(k))
                    diff = f"settings ({diff})"
                raise ConfigError(f"part {p} differs from {paths[0]} in {diff}: not parts of "
                                  f"one experiment")
        if s["trees"]["skills"] != first["trees"]["skills"]:
            raise ConfigError(f"part {p} learned from trees with {s['trees']['skills']} skills, "
                              f"{paths[0]} from {first['trees']['skills']}; give every part "
                              f"the same --trees")
        da, db = s["trees"].get("digest"), first["trees"].get("digest")
        if da is not None and db is not None and da != db:
            raise ConfigError(f"part {p} learned from other trees than {paths[0]} (the trees' "
                              f"files differ: digest {da[:12]} against {db[:12]}); give every "
                              f"part the same --trees")
    of = {s["of_runs"] for s, _ in read if "of_runs" in s}
    if len(of) > 1:
        raise ConfigError(f"the parts are of experiments with {sorted(of)} runs (--runs); "
                          f"give parts of one experiment")
    agents = first["agents"]
    episodes = int(first["episodes"])
    owner: dict[int, Path] = {}
    per_part: list[list[int]] = []
    for p, (s, frame) in zip(paths, read, strict=True):
        ids = None
        for a in agents:
            rows = frame[frame["agent"] == a]
            got = sorted(set(rows["run"].astype(int)))
            if ids is None:
                ids = got
            if got != ids or len(rows) != len(got) * episodes:
                raise ConfigError(f"part {p}: curves.csv does not hold {episodes} episodes of "
                                  f"the same runs for every agent ({a}: {run_span(got)})")
        if ids is None or len(ids) != int(s["runs"]):
            raise ConfigError(f"part {p}: summary.json says {s['runs']} runs, curves.csv "
                              f"holds {0 if ids is None else len(ids)}")
        twice = [r for r in ids if r in owner]
        if twice:
            raise ConfigError(f"runs {run_span(twice)} are in both {owner[twice[0]]} and {p}; "
                              f"each run must come from one part")
        owner.update({r: p for r in ids})
        per_part.append(ids)
    all_ids = sorted(owner)
    of_runs = of.pop() if of else None
    complete = of_runs is not None and all_ids == list(range(of_runs))
    if not complete and not partial:
        what = (f"runs {run_span(sorted(set(range(of_runs)) - set(all_ids)))} of the "
                f"{of_runs} are missing" if of_runs is not None
                else "the parts do not say how many runs the experiment has (of_runs)")
        raise ConfigError(f"combine: {what}; add their parts, or pass --partial to join "
                          f"only these ({run_span(all_ids)})")
    import pandas as pd

    frame = pd.concat([f for _, f in read]).sort_values(["agent", "run", "episode"], kind="stable")
    arrays: dict[str, dict[str, np.ndarray]] = {"return": {}, "steps": {}, "reached": {}}
    for a in agents:
        rows = frame[frame["agent"] == a]
        for col, dtype in (("return", float), ("steps", int), ("reached", bool)):
            arrays[col][a] = rows[col].to_numpy(dtype).reshape(len(all_ids), episodes)
    chains: dict[str, list[int]] = {}
    for a in first.get("chains", {}):
        by_run = {}
        for (s, _), ids in zip(read, per_part, strict=True):
            by_run.update(dict(zip(ids, s["chains"][a], strict=True)))
        chains[a] = [by_run[r] for r in all_ids]
    codes = {(c.get("commit"), c.get("jax")) for s, _ in read if (c := s.get("code"))}
    seconds = {a: round(sum(s["seconds"][a] for s, _ in read), 1) for a in agents}
    seconds["total"] = round(sum(s["seconds"]["total"] for s, _ in read), 1)
    summary = {
        "runs": len(all_ids), "episodes": episodes, "agents": agents,
        "run_ids": run_span(all_ids), "of_runs": of_runs, "complete": complete,
        "trees": next((s["trees"] for s, _ in read if "digest" in s["trees"]),
                      first["trees"]),
        "chains": chains, "settings": first["settings"],
        "parts": [{"folder": str(p), "run_ids": run_span(ids), "jobs": s.get("jobs"),
                   "seconds": s["seconds"], "code": s.get("code")}
                  for p, (s, _), ids in zip(paths, read, per_part, strict=True)],
        "seconds": seconds, "same_code": len(codes) <= 1,
    }
    ids = {a: np.asarray(all_ids) for a in agents}
    return _write(out, summary, ids, arrays["return"], arrays["steps"], arrays["reached"])
