"""``cst-bayes tree``: success path, bad-input paths (status 2, one line, no output), quiet."""

from __future__ import annotations

import json

import pytest

from cst_bayes import MergeConfig, cli
from cst_bayes.domains import synthetic

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def inputs(tmp_path):
    """Two point-robot CSVs (one with a wait) and a config with a [merge] table."""
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    out.mkdir()
    config = synthetic.point_robot_config().replace(merge=MergeConfig(
        model_options={"delta": 1e-4, "sigma2_v": 4.0, "beta_v": 100.0}, wait_tolerance=5.0))
    cfg = src / "cfg.toml"
    cfg.write_text(config.to_toml())
    demos = []
    for seed, kw in [(0, {}), (2, {"wait_steps": 40})]:
        path = src / f"run{seed}.csv"
        synthetic.point_robot(seed, **kw)[0].to_csv(path, index=False)
        demos.append(path)
    return demos, cfg, out


def _run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.slow
def test_tree_writes_json_and_png(inputs, capsys):
    demos, cfg, out = inputs
    code, stdout, err = _run(capsys, "tree", *demos, "--config", cfg, "--out", out / "t.json",
                             "--plot", out / "t.png", "--method", "exact", "--actions", "vx,vy")
    assert code == 0, err
    doc = json.loads((out / "t.json").read_text())
    (tree,) = doc["trees"]
    assert [s["abstraction"] for s in tree["skills"]] == ["lock", "key", "door"]
    for skill in tree["skills"]:
        assert {"id", "parent", "abstraction", "segments"} <= set(skill)
        assert [seg["demo"] for seg in skill["segments"]] == ["run0", "run2"]
        assert all({"demo", "start", "end"} <= set(seg) for seg in skill["segments"])
    assert tree["skills"][0]["parent"] is None
    assert [w["demo"] for w in doc["excised_waits"]] == ["run2"] * len(doc["excised_waits"])
    assert doc["excised_waits"] and len(doc["skills"]) == 3
    assert all(s["policy_lambda"] is not None for s in doc["skills"].values())
    assert (out / "t.png").read_bytes()[:8] == PNG_MAGIC
    assert "1 tree(s), 3 skills" in stdout and "excised wait skill: run2[" in stdout
    assert "merge decisions" in stdout and f"wrote {out / 't.json'}" in stdout
    assert sorted(p.name for p in out.iterdir()) == ["t.json", "t.png"]  # no temporaries


def test_tree_quiet_prints_nothing(inputs, capsys):
    demos, cfg, out = inputs
    code, stdout, err = _run(capsys, "tree", demos[0], "--config", cfg, "--out", out / "t.json",
                             "--method", "exact", "--quiet")
    assert code == 0 and stdout == "" and err == ""
    assert len(json.loads((out / "t.json").read_text())["trees"]) == 1


def _bad_merge(cfg, text):
    cfg.write_text(cfg.read_text().replace("overlap = \"bounding_box\"", text))
    return cfg


@pytest.mark.parametrize(
    "case, expect",
    [
        ("missing_demo", "does not exist"),
        ("missing_config", "does not exist"),
        ("bad_out_suffix", "unsupported extension"),
        ("missing_out_dir", "does not exist"),
        ("same_stem", "repeat: ['run0']"),
        ("bad_action", "action column(s) ['speed'] missing"),
        ("bad_overlap", "[merge] overlap must be one of the installed"),
        ("bad_merge_key", "unknown key(s) ['sigma_v']"),
        ("missing_column", "door_dist"),
    ],
)
def test_tree_bad_input_exits_2_with_one_line(inputs, capsys, case, expect):
    demos, cfg, out = inputs
    target = out / "t.json"
    extra: list = []
    args = [*demos]
    if case == "missing_demo":
        args = [demos[0], out.parent / "in" / "nope.csv"]
    elif case == "missing_config":
        cfg = out.parent / "nope.toml"
    elif case == "bad_out_suffix":
        target = out / "t.txt"
    elif case == "missing_out_dir":
        target = out / "sub" / "t.json"
    elif case == "same_stem":
        (out.parent / "copy").mkdir()
        dup = out.parent / "copy" / "run0.csv"
        dup.write_bytes(demos[0].read_bytes())
        args = [demos[0], dup]
    elif case == "bad_action":
        extra = ["--actions", "vx,speed"]
    elif case == "bad_overlap":
        _bad_merge(cfg, 'overlap = "boxes"')
    elif case == "bad_merge_key":
        _bad_merge(cfg, 'overlap = "bounding_box"\nsigma_v = 3.0')
    elif case == "missing_column":
        import pandas as pd

        frame = pd.read_csv(demos[0]).drop(columns=["door_dist"])
        frame.to_csv(demos[0], index=False)
    code, stdout, err = _run(capsys, "tree", *args, "--config", cfg, "--out", target, *extra)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cst-bayes: error: ")
    assert expect in lines[0], lines[0]
    assert "Traceback" not in err and stdout == ""
    assert list(out.rglob("*.json")) == []


def test_tree_is_registered_and_documents_its_options(capsys):
    code = cli.main(["tree", "--help"])
    out = capsys.readouterr().out
    assert code == 0
    for flag in ("--config", "--out", "--plot", "--quiet", "--method", "--actions"):
        assert flag in out
    code, _, err = _run(capsys, "tree", "--config", "c.toml", "--out", "t.json")
    assert code == 2 and "DEMO.csv" in err and len(err.strip().splitlines()) == 1
