"""Learning experiments in parts: ``pinball learn --only-runs`` and ``pinball combine``."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from cst_bayes.domains.pinball.combine import combine, run_span
from cst_bayes.domains.pinball.figure11 import _write, trees_digest
from cst_bayes.errors import ConfigError

TREES = Path(__file__).parent.parent / "fixtures" / "pinball_trees"
AGENTS = ["cst", "skill_chaining"]
SETTINGS = {"max_steps": 50, "seed": 0, "precision": "float32"}


def _data(runs: int, episodes: int = 4, seed: int = 0):
    """Integer returns (a Pinball return is a sum of integer rewards), steps, hole flags and
    learned-skill counts for ``runs`` runs of every agent."""
    rng = np.random.default_rng(seed)
    R = {a: rng.integers(-9000, 9000, (runs, episodes)).astype(float) for a in AGENTS}
    S = {a: rng.integers(1, 51, (runs, episodes)) for a in AGENTS}
    D = {a: S[a] < 50 for a in AGENTS}
    chains = {"skill_chaining": [int(c) for c in rng.integers(0, 8, runs)]}
    return R, S, D, chains


def _part(folder: Path, ids, data, of_runs: int = 6, settings=None, digest="d" * 64,
          seconds: float = 10.0):
    """A learn output folder holding runs ``ids`` (rows of ``data``)."""
    R, S, D, chains = data
    ids = np.asarray(ids)
    summary = {"runs": len(ids), "episodes": R["cst"].shape[1], "agents": AGENTS,
               "run_ids": run_span(ids), "of_runs": of_runs,
               "trees": {"folder": "t", "skills": [9], "digest": digest},
               "chains": {a: [v[i] for i in ids] for a, v in chains.items()},
               "settings": settings or SETTINGS, "jobs": 1,
               "seconds": {"cst": seconds, "skill_chaining": 2 * seconds,
                           "total": 3 * seconds + 1}}
    _write(folder, summary, {a: ids for a in AGENTS}, {a: R[a][ids] for a in AGENTS},
           {a: S[a][ids] for a in AGENTS}, {a: D[a][ids] for a in AGENTS})
    return folder


def test_run_span():
    assert run_span([5, 0, 1, 2, 7, 8]) == "0-2,5,7-8"
    assert run_span([3]) == "3"
    assert run_span([]) == ""


def test_parts_in_any_order_join_to_the_whole(tmp_path):
    """Runs 0-5 written whole, and as parts {4, 5}, {0, 1, 2}, {3} given out of order: the
    same curves.csv, and the summary's curves, bands (recomputed with scipy), values, steps,
    hole shares and skill counts; seconds added up."""
    from scipy import stats

    data = _data(6)
    whole = _part(tmp_path / "whole", range(6), data)
    parts = [_part(tmp_path / "p2", [4, 5], data, seconds=1.0),
             _part(tmp_path / "p0", [0, 1, 2], data, seconds=2.0),
             _part(tmp_path / "p1", [3], data, seconds=4.0)]
    got = combine(parts, tmp_path / "joined")
    want = json.loads((whole / "summary.json").read_text())
    assert (tmp_path / "joined" / "curves.csv").read_text() == (
        whole / "curves.csv").read_text()
    for key in ("curves", "ci95", "at", "steps", "reached", "chains", "runs", "episodes"):
        assert got[key] == want[key], key
    R = data[0]["cst"]
    half = stats.t.ppf(0.975, 5) * R.std(axis=0, ddof=1) / np.sqrt(6)
    np.testing.assert_allclose(got["ci95"]["cst"], half, atol=0.006)
    assert got["complete"] and got["run_ids"] == "0-5" and got["of_runs"] == 6
    assert got["seconds"] == {"cst": 7.0, "skill_chaining": 14.0, "total": 24.0}
    assert [p["run_ids"] for p in got["parts"]] == ["4-5", "0-2", "3"]
    assert got["same_code"]  # the hand-made parts carry no code entries
    on_disk = json.loads((tmp_path / "joined" / "summary.json").read_text())
    assert on_disk["curves"] == got["curves"]
    assert (tmp_path / "joined" / "figure11.png").stat().st_size > 1000


def test_missing_runs_need_partial_and_nothing_is_written(tmp_path):
    data = _data(6)
    parts = [_part(tmp_path / "a", [0, 1], data), _part(tmp_path / "b", [4], data)]
    with pytest.raises(ConfigError, match=r"runs 2-3,5 of the 6 are missing.*--partial"):
        combine(parts, tmp_path / "out")
    assert not (tmp_path / "out").exists()
    got = combine(parts, tmp_path / "out", partial=True)
    assert not got["complete"] and got["run_ids"] == "0-1,4" and got["runs"] == 3
    np.testing.assert_allclose(got["curves"]["cst"],
                               data[0]["cst"][[0, 1, 4]].mean(axis=0), atol=0.006)


@pytest.mark.parametrize("change, match", [
    ({"settings": {**SETTINGS, "seed": 1}}, r"settings \(seed\)"),
    ({"digest": "e" * 64}, "other trees"),
    ({"of_runs": 8}, r"\[6, 8\] runs"),
])
def test_parts_of_different_experiments_are_refused(tmp_path, change, match):
    data = _data(6)
    a = _part(tmp_path / "a", [0, 1, 2], data)
    b = _part(tmp_path / "b", [3, 4, 5], data, **change)
    with pytest.raises(ConfigError, match=match):
        combine([a, b], tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_bad_parts_are_refused(tmp_path):
    data = _data(6)
    a = _part(tmp_path / "a", [0, 1, 2, 3], data)
    b = _part(tmp_path / "b", [3, 4, 5], data)
    with pytest.raises(ConfigError, match=r"runs 3 are in both"):
        combine([a, b], tmp_path / "out")
    with pytest.raises(ConfigError, match="is one of the parts"):
        combine([a], a)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="no summary.json or curves.csv"):
        combine([tmp_path / "empty"], tmp_path / "out")
    with pytest.raises(ConfigError, match="at least one part"):
        combine([], tmp_path / "out")
    # a curves.csv that lost rows
    c = _part(tmp_path / "c", [4, 5], data)
    lines = (c / "curves.csv").read_text().splitlines()
    (c / "curves.csv").write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(ConfigError, match="does not hold 4 episodes"):
        combine([_part(tmp_path / "d", [0, 1, 2, 3], data), c], tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_trees_digest_sees_a_changed_file(tmp_path):
    copy = tmp_path / "trees"
    shutil.copytree(TREES, copy)
    assert trees_digest(copy) == trees_digest(TREES)
    demo = sorted(copy.glob("demo*.csv"))[0]
    demo.write_text(demo.read_text() + "\n")
    assert trees_digest(copy) != trees_digest(TREES)


def test_only_runs_out_of_range_is_refused_before_anything_runs(tmp_path):
    from cst_bayes.domains.pinball.figure11 import run

    for bad in ((3, 4), (2, 1), (-1, 2)):
        with pytest.raises(ConfigError, match="--only-runs"):
            run(tmp_path / "o", runs=4, only_runs=bad, trees=TREES)
    assert not (tmp_path / "o").exists()


def test_combine_cli(tmp_path, capsys):
    from cst_bayes import cli

    assert cli.main(["pinball", "combine", "--help"]) == 0
    assert "--partial" in capsys.readouterr().out
    data = _data(6)
    a = _part(tmp_path / "a", [0, 1, 2], data)
    b = _part(tmp_path / "b", [3, 4, 5], data)
    assert cli.main(["pinball", "combine", str(a), "--out", str(tmp_path / "o")]) == 2
    assert "missing" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    assert cli.main(["pinball", "combine", str(b), str(a), "--out", str(tmp_path / "o")]) == 0
    assert "all 6 runs from 2 part(s)" in capsys.readouterr().out
    assert cli.main(["pinball", "learn", "--only-runs", "5", "--trees", str(TREES), "--out",
                     str(tmp_path / "l"), "--quiet"]) == 2
    assert "--only-runs must be A-B" in capsys.readouterr().err
    assert not (tmp_path / "l").exists()


@pytest.mark.slow
def test_learned_parts_join_to_one_learn(tmp_path):
    """``learn`` of runs 0-2 in one call, and as the parts 0-0 (one process) and 1-2 (two
    processes: run 1 here, run 2 in the second): ``combine`` writes the same curves.csv and
    curves (3 episodes, cap 300 steps, the fixture tree: the episode count and cap of the
    other learning tests, whose compiled programs this one then shares)."""
    from cst_bayes.domains.pinball.figure11 import run

    kw = {"runs": 3, "episodes": 3, "agents": ("cst", "flat"), "seed": 2, "trees": TREES,
          "max_steps": 300}
    seen: list[tuple[str, int, int]] = []
    whole = run(tmp_path / "whole", jobs=1, **kw)
    run(tmp_path / "p0", jobs=1, only_runs=(0, 0), **kw)
    part = run(tmp_path / "p1", jobs=2, only_runs=(1, 2), progress=lambda *a: seen.append(a),
               **kw)
    assert part["run_ids"] == "1-2" and part["of_runs"] == 3 and part["runs"] == 2
    assert {s[0] for s in seen} == {f"{a} [runs {r}-{r}]" for a in ("cst", "flat")
                                    for r in (1, 2)}
    got = combine([tmp_path / "p1", tmp_path / "p0"], tmp_path / "joined")
    assert (tmp_path / "joined" / "curves.csv").read_text() == (
        tmp_path / "whole" / "curves.csv").read_text()
    for key in ("curves", "ci95", "at", "steps", "reached"):
        assert got[key] == whole[key], key
    assert got["complete"] and got["trees"]["digest"] == trees_digest(TREES)
    assert got["same_code"] and got["parts"][0]["code"]["jax"] == whole["code"]["jax"]
