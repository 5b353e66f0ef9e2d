"""``cst-bayes tree``: success path, bad-input paths (status 2, one line, no output), quiet,
progress on stderr only, the forest on stdout, one-column figures, figures that fail after the
forest is written."""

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
        ("directory", "is a directory: give the demonstration files"),
        ("tsv", "looks tab-separated"),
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
    elif case == "directory":
        args = [demos[0], out.parent / "in"]
    elif case == "tsv":
        import pandas as pd

        pd.read_csv(demos[0]).to_csv(demos[0], sep="\t", index=False)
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
    assert code == 2 and "DEMO" in err and len(err.strip().splitlines()) == 1


def test_progress_goes_to_stderr_and_the_summary_to_stdout(inputs, capsys):
    demos, cfg, out = inputs
    code, stdout, err = _run(capsys, "tree", *demos, "--config", cfg, "--out", out / "t.json",
                             "--method", "exact")
    assert code == 0, err
    assert err.splitlines() == [line for line in err.splitlines() if "segments (exact)" in line]
    assert [line.split(":")[0] for line in err.splitlines()] == ["run0", "run2"]
    assert "segments (exact)" not in stdout
    assert stdout.startswith("1 tree(s), ") and f"wrote {out / 't.json'}" in stdout


def test_the_forest_on_stdout(inputs, capsys):
    demos, cfg, out = inputs
    code, stdout, err = _run(capsys, "tree", *demos, "--config", cfg, "--out", "-",
                             "--method", "exact")
    assert code == 0, err
    assert len(json.loads(stdout)["trees"]) == 1  # stdout is the document alone
    assert err.splitlines()[-1].startswith("1 tree(s), ") and list(out.iterdir()) == []
    code, stdout, err = _run(capsys, "tree", *demos, "--config", cfg, "--out", "-",
                             "--method", "exact", "--quiet")
    assert code == 0 and err == "" and json.loads(stdout)["trees"]


def _one_column_inputs(tmp_path):
    """A demonstration with two one-column abstractions (no ``x, y`` pair)."""
    import numpy as np
    import pandas as pd

    from cst_bayes import CSTConfig

    rng = np.random.default_rng(0)
    x, z = rng.uniform(0, 1, 120), rng.uniform(0, 1, 120)
    signal = np.where(np.arange(120) < 60, 3 + 6 * x, -2 + 7 * z) + 0.3 * rng.normal(size=120)
    demo = tmp_path / "one.csv"
    pd.DataFrame({"u": x, "w": z, "signal": signal}).to_csv(demo, index=False)
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(CSTConfig.from_dict({
        "cst": {"expected_length": 60.0, "delta": 1e-2, "gamma": 0.0, "sigma2_v": 0.09,
                "beta_v": 1.0},
        "columns": {"reward": "signal"},
        "abstraction": [{"name": "on_u", "columns": ["u"], "basis": "polynomial", "order": 1},
                        {"name": "on_w", "columns": ["w"], "basis": "polynomial", "order": 1}],
        "merge": {"order": 1, "delta": 1e-2, "sigma2_v": 0.09, "beta_v": 1.0},
    }).to_toml())
    return demo, cfg


def test_one_state_column_is_drawn_against_the_step(tmp_path, capsys):
    demo, cfg = _one_column_inputs(tmp_path)
    code, _, err = _run(capsys, "tree", demo, "--config", cfg, "--out", tmp_path / "t.json",
                        "--plot", tmp_path / "t.png", "--method", "exact", "--quiet")
    assert code == 0, err
    assert (tmp_path / "t.png").read_bytes()[:8] == PNG_MAGIC
    assert json.loads((tmp_path / "t.json").read_text())["trees"]


def test_a_failed_figure_keeps_the_forest(inputs, capsys, monkeypatch):
    import cst_bayes.plotting
    from cst_bayes.errors import CSTError

    def broken(forest):
        raise CSTError("plot: the figure would need a display")

    demos, cfg, out = inputs
    monkeypatch.setattr(cst_bayes.plotting, "plot_forest", broken)
    code, stdout, err = _run(capsys, "tree", demos[0], "--config", cfg, "--out", out / "t.json",
                             "--plot", out / "t.png", "--method", "exact", "--quiet")
    assert code == 1 and stdout == ""
    assert err.strip().splitlines() == [
        f"cst-bayes: error: plot: the figure would need a display; {out / 't.json'} was written"]
    assert sorted(p.name for p in out.iterdir()) == ["t.json"]
    assert json.loads((out / "t.json").read_text())["trees"]


def test_a_figure_that_cannot_be_drawn_fails_before_any_work(tmp_path, capsys):
    """No abstraction reads a state column: nothing to draw in, said before segmenting."""
    import pandas as pd

    from cst_bayes import CSTConfig

    demo = tmp_path / "flat.csv"
    pd.DataFrame({"signal": [1.0, 1.1, 0.9, 5.0, 5.1, 4.9]}).to_csv(demo, index=False)
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(CSTConfig.from_dict({
        "cst": {"expected_length": 3.0, "sigma2_v": 0.09, "beta_v": 1.0, "gamma": 0.0},
        "columns": {"reward": "signal"},
        "abstraction": [{"name": "level", "columns": [], "basis": "constant"}],
    }).to_toml())
    code, stdout, err = _run(capsys, "tree", demo, "--config", cfg, "--out", tmp_path / "t.json",
                             "--plot", tmp_path / "t.png")
    assert code == 2 and stdout == ""
    (line,) = err.strip().splitlines()
    assert line.startswith("cst-bayes: error: plot: no abstraction reads a state column")
    assert "columns=" not in line  # no Python keyword the command line does not have
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg.toml", "flat.csv"]


def test_state_columns_defaults():
    import pandas as pd

    from cst_bayes import CSTConfig, Demonstration
    from cst_bayes.plotting.tree import state_columns

    demo = Demonstration(pd.DataFrame({"a": [0.0, 1.0], "b": [1.0, 2.0], "r": [0.0, 1.0]}),
                         reward="r")
    lib = CSTConfig.from_dict({
        "cst": {"sigma2_v": 1.0, "beta_v": 1.0}, "columns": {"reward": "r"},
        "abstraction": [{"name": "one", "columns": ["b"], "basis": "polynomial"},
                        {"name": "two", "columns": ["a", "b"], "basis": "polynomial"}],
    }).build_library()
    assert state_columns([demo], lib) == ("a", "b")  # the first abstraction with two
    assert state_columns([demo], [lib["one"]]) == ("b",)  # one column: against the step
    assert state_columns([demo], None, ["a"]) == ("a",)
    with pytest.raises(Exception, match="one or two state columns"):
        state_columns([demo], lib, ["a", "b", "r"])
