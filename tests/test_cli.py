"""The ``cst-bayes`` command line: success path, every bad-input path, atomic outputs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cst_bayes import CSTConfig, cli, output

CONSOLE_SCRIPT = Path(sys.executable).with_name("cst-bayes")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _frame(T: int = 160, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    x, z = rng.uniform(0, 1, T), rng.uniform(0, 1, T)
    y = np.where(np.arange(T) < 80, 3.0 + 6.0 * x, -2.0 + 7.0 * z)
    return pd.DataFrame({"x": x, "z": z, "signal": y + 0.3 * rng.standard_normal(T)})


def _config_dict() -> dict:
    return {
        "cst": {"expected_length": 80.0, "max_particles": 40, "resample_to": 20, "delta": 1e-2,
                "gamma": 0.0, "sigma2_v": 0.09, "beta_v": 1.0},
        "columns": {"reward": "signal"},
        "abstraction": [
            {"name": "on_x", "columns": ["x"], "basis": "polynomial", "order": 1},
            {"name": "on_z", "columns": ["z"], "basis": "polynomial", "order": 1},
        ],
    }


@pytest.fixture
def inputs(tmp_path):
    """A demonstration CSV and a config TOML in ``tmp_path/in``; outputs go to ``tmp_path/out``."""
    src = tmp_path / "in"
    src.mkdir()
    (tmp_path / "out").mkdir()
    demo, cfg = src / "demo.csv", src / "cfg.toml"
    _frame().to_csv(demo, index=False)
    cfg.write_text(CSTConfig.from_dict(_config_dict()).to_toml())
    return demo, cfg, tmp_path / "out"


def _run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_segment_writes_json_and_png(inputs, capsys):
    demo, cfg, out = inputs
    code, stdout, err = _run(capsys, "segment", demo, "--config", cfg, "--out", out / "c.json",
                             "--plot", out / "c.png", "--method", "exact")
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["c.json", "c.png"]  # no temporary left
    chain = json.loads((out / "c.json").read_text())
    assert chain["method"] == "exact" and np.isfinite(chain["log_map"])
    segs = chain["segments"]
    assert [(s["start"], s["end"], s["abstraction"]) for s in segs] == [
        (0, 80, "on_x"), (80, 160, "on_z")]
    assert all({"start", "end", "abstraction", "n", "log_evidence"} <= set(s) for s in segs)
    assert (out / "c.png").read_bytes()[:8] == PNG_MAGIC
    assert "2 segments (exact)" in stdout and "wrote" in stdout


def test_json_to_stdout_and_seed(inputs, capsys):
    demo, cfg, _ = inputs
    code, stdout, _ = _run(capsys, "segment", demo, "--config", cfg, "--seed", 7, "--quiet")
    assert code == 0
    chain = json.loads(stdout)
    assert chain["method"] == "online" and chain["config"]["cst"]["seed"] == 7
    assert chain["demo"] == "demo"


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _toml(d: dict) -> str:
    """A minimal TOML writer for test configs (the schema's subset), bypassing validation."""
    def value(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines = []
    for table in ("cst", "columns"):
        lines.append(f"[{table}]")
        lines += [f"{k} = {value(v)}" for k, v in d[table].items()]
    for a in d["abstraction"]:
        lines.append("[[abstraction]]")
        lines += [f"{k} = {value(v)}" for k, v in a.items()]
    return "\n".join(lines) + "\n"


def _nan_frame() -> pd.DataFrame:
    f = _frame()
    f.loc[17, "z"] = np.nan
    return f


ERROR_CASES = {
    # name: (how to break the inputs, text the one-line message must contain)
    "missing demo": (lambda d, c, t: (t / "nope.csv", c, []), "does not exist"),
    "missing config": (lambda d, c, t: (d, t / "nope.toml", []), "does not exist"),
    "malformed csv": (lambda d, c, t: (_write(t / "bad.csv", "x,z,signal\n1,2,3\n1,2,3,4,5\n"),
                                       c, []), "malformed CSV"),
    "empty csv": (lambda d, c, t: (_write(t / "empty.csv", ""), c, []), "malformed CSV"),
    "malformed toml": (lambda d, c, t: (d, _write(t / "bad.toml", "[cst\nexpected_length ="),
                                        []), "malformed TOML"),
    "unknown basis": (lambda d, c, t: (d, _write(t / "bad.toml", _toml({
        **_config_dict(), "abstraction": [{"name": "r", "columns": ["x"], "basis": "radial"}]})),
        []), "'radial'"),
    "unknown config key": (lambda d, c, t: (d, _write(t / "bad.toml", _toml({
        **_config_dict(), "cst": {**_config_dict()["cst"], "expected_lenght": 80.0}})), []),
        "expected_lenght"),
    "unknown abstraction option": (lambda d, c, t: (d, _write(t / "bad.toml", _toml({
        **_config_dict(), "abstraction": [{"name": "p", "columns": ["x"], "basis": "polynomial",
                                           "degree": 2}]})), []), "degree"),
    "unknown column": (lambda d, c, t: (d, _write(t / "bad.toml", _toml({
        **_config_dict(), "abstraction": [{"name": "w", "columns": ["w"],
                                           "basis": "polynomial"}]})), []), "'w'"),
    "nan in used column": (lambda d, c, t: (_nan_csv(t), c, []), "'z'"),
    "negative seed": (lambda d, c, t: (d, c, ["--seed", "-3"]), "seed"),
    "bad plot suffix": (lambda d, c, t: (d, c, ["--plot", t.parent / "out" / "c.jpgx"]),
                        ".jpgx"),
    "missing out dir": (lambda d, c, t: (d, c, ["--out", t / "no" / "c.json"]),
                        "does not exist"),
    "bad method": (lambda d, c, t: (d, c, ["--method", "viterbi"]), "viterbi"),
}


def _nan_csv(t: Path) -> Path:
    path = t / "nan.csv"
    _nan_frame().to_csv(path, index=False)
    return path


@pytest.mark.parametrize("case", list(ERROR_CASES))
def test_bad_input_exits_2_with_one_line_and_no_output(case, inputs, capsys):
    demo, cfg, out = inputs
    breaker, needle = ERROR_CASES[case]
    demo, cfg, extra = breaker(demo, cfg, demo.parent)
    (out / "keep.json").write_text("old")  # an earlier result must survive a failed run
    code, stdout, err = _run(capsys, "segment", demo, "--config", cfg, "--out", out / "c.json",
                             "--plot", out / "c.png", *extra)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("cst-bayes") and needle in lines[0], lines[0]
    assert "Traceback" not in err and stdout == ""
    assert sorted(p.name for p in out.iterdir()) == ["keep.json"]
    assert (out / "keep.json").read_text() == "old"


def test_failed_run_keeps_the_previous_result(inputs, capsys):
    demo, cfg, out = inputs
    (out / "c.json").write_text("previous")
    code, _, _ = _run(capsys, "segment", _nan_csv(demo.parent), "--config", cfg,
                      "--out", out / "c.json")
    assert code == 2 and (out / "c.json").read_text() == "previous"


def test_atomic_write_leaves_nothing_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "x.json"
    target.write_text("old")

    def boom(src, dst):
        raise OSError(28, "No space left on device", str(dst))

    monkeypatch.setattr(output.os, "replace", boom)
    with pytest.raises(OSError):
        output.atomic_write(target, b"new")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]
    assert target.read_text() == "old"


def test_usage_errors_are_one_line(capsys):
    code, _, err = _run(capsys, "segment", "demo.csv")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--config" in err
    code, _, err = _run(capsys)
    assert code == 2 and "segment" in err  # no subcommand: help on stderr
    code, out, _ = _run(capsys, "--help")
    assert code == 0 and "segment" in out


def test_subcommands_are_entry_points(monkeypatch, capsys):
    """The built-in subcommands are entries of ``cst_bayes.commands``; a broken command is a
    one-line error naming it, not a traceback."""
    from cst_bayes import plugins

    assert {"segment", "tree", "red-room"} <= set(plugins.names(plugins.COMMANDS))

    def broken(group, name, base=None, error=LookupError):
        raise error(f"command plugin {name!r} of group {group!r} failed to load: boom")

    monkeypatch.setattr(plugins, "load", broken)
    assert cli.main(["--help"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "failed to load: boom" in err


@pytest.mark.slow
def test_progress_bar_on_long_demonstrations(tmp_path, capsys):
    demo, cfg = tmp_path / "long.csv", tmp_path / "cfg.toml"
    _frame(T=1200).to_csv(demo, index=False)
    cfg.write_text(_toml(_config_dict()))
    code, _, err = _run(capsys, "segment", demo, "--config", cfg, "--out", tmp_path / "o.json")
    assert code == 0 and "segment (online)" in err
    code, _, err = _run(capsys, "segment", demo, "--config", cfg, "--out", tmp_path / "o.json",
                        "--quiet")
    assert code == 0 and err == ""


def test_console_script_entry_point(inputs):
    demo, cfg, out = inputs
    assert CONSOLE_SCRIPT.exists(), CONSOLE_SCRIPT
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "MPLBACKEND": "Agg"}
    ok = subprocess.run([str(CONSOLE_SCRIPT), "segment", str(demo), "--config", str(cfg),
                         "--quiet"], capture_output=True, text=True, env=env, timeout=300)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["segments"][0]["abstraction"] == "on_x"
    bad = subprocess.run([str(CONSOLE_SCRIPT), "segment", str(demo), "--config",
                          str(out / "missing.toml")], capture_output=True, text=True, env=env,
                         timeout=300)
    assert bad.returncode == 2 and bad.stdout == ""
    assert bad.stderr.strip().splitlines() == [
        f"cst-bayes: error: config file {str(out / 'missing.toml')!r} does not exist"]


@pytest.mark.slow
def test_demo_writes_chain_plot_and_report(tmp_path, capsys):
    from cst_bayes.cli import demo

    assert demo.main(["--example", "figure5", "--out", str(tmp_path / "out"), "--seed", "0"]) == 0
    stdout = capsys.readouterr().out
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["demo.csv", "config.toml", "chain.json", "chain_exact.json", "chain.png", "report.md"])
    chain = json.loads((out / "chain.json").read_text())
    assert [s["abstraction"] for s in chain["segments"]] == ["door", "key", "lock"]
    assert (out / "chain.png").read_bytes()[:8] == PNG_MAGIC
    report = (out / "report.md").read_text()
    assert "3 of 3 true segments got the right abstraction" in report
    assert "3 skills" in stdout
    # the written inputs reproduce the chain through the CLI
    code = cli.main(["segment", str(out / "demo.csv"), "--config", str(out / "config.toml"),
                     "--out", str(tmp_path / "again.json"), "--quiet"])
    again = json.loads((tmp_path / "again.json").read_text())
    assert code == 0 and again["log_map"] == chain["log_map"]
    assert [s["start"] for s in again["segments"]] == [s["start"] for s in chain["segments"]]
