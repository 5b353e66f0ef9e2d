"""The ``cst-bayes`` command line: success path, every bad-input path, atomic outputs, the shared
vocabulary (``--out``, ``--jobs``, ``--seed``, ``--quiet``), examples in every ``--help``, input
formats, and figures that cannot cost a result."""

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


def _write_bytes(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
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


def _binary(t: Path) -> Path:
    path = t / "noise.csv"
    path.write_bytes(bytes(range(256)) * 4)
    return path


def _parquet_named_csv(t: Path) -> Path:
    path = t / "columns.csv"
    _frame().to_parquet(path)
    return path


ERROR_CASES = {
    # name: (how to break the inputs, text the one-line message must contain)
    "directory": (lambda d, c, t: (t, c, []), "is a directory: use cst-bayes segment-many"),
    "glob": (lambda d, c, t: (t / "*.csv", c, []), "is a glob pattern: use cst-bayes "
                                                   "segment-many"),
    "tsv": (lambda d, c, t: (_write(t / "tab.csv", "x\tz\tsignal\n1\t2\t3\n4\t5\t6\n"), c,
                             []), "looks tab-separated"),
    "semicolons": (lambda d, c, t: (_write(t / "semi.csv", "x;z;signal\n1,5;2;3\n4;5;6\n"), c,
                                    []), "looks ';'-separated"),
    "binary": (lambda d, c, t: (_binary(t), c, []), "not a text file (binary data)"),
    "parquet named csv": (lambda d, c, t: (_parquet_named_csv(t), c, []),
                          "a Parquet file, not CSV text; name it columns.parquet"),
    "latin-1": (lambda d, c, t: (_write_bytes(t / "latin.csv", b"x\xe9,z,signal\n1,2,3\n"), c,
                                 []), "not UTF-8 text (byte 0xe9 at offset 1)"),
    "csv named parquet": (lambda d, c, t: (_write(t / "demo.parquet", "x,z,signal\n1,2,3\n"),
                                           c, []), "not a Parquet file"),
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
    "negative seed": (lambda d, c, t: (d, c, ["--seed", "-3"]), "--seed: must be >= 0"),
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


# -- input formats ------------------------------------------------------------------------------
def test_several_files_point_at_segment_many(inputs, capsys):
    demo, cfg, out = inputs
    code, stdout, err = _run(capsys, "segment", demo, demo, "--config", cfg, "--out",
                             out / "c.json")
    assert code == 2 and stdout == "" and list(out.iterdir()) == []
    assert err.strip().splitlines() == [
        "cst-bayes: error: segment reads one demonstration, got 2 files: use cst-bayes "
        "segment-many (or cst-bayes tree to merge them)"]


def test_parquet_reads_as_the_csv_does(inputs, capsys):
    demo, cfg, out = inputs
    parquet = demo.with_suffix(".parquet")
    pd.read_csv(demo).to_parquet(parquet)
    chains = []
    for path, name in ((demo, "csv.json"), (parquet, "parquet.json")):
        code, _, err = _run(capsys, "segment", path, "--config", cfg, "--out", out / name,
                            "--method", "exact", "--quiet")
        assert code == 0, err
        chains.append(json.loads((out / name).read_text()))
    assert chains[0] == chains[1]  # same name (the stem), same segments, same numbers


def test_comment_lines_before_the_header_are_skipped(inputs, capsys):
    demo, cfg, out = inputs
    commented = demo.parent / "commented.csv"
    commented.write_text("# a note\n# another\n" + demo.read_text())
    code, stdout, err = _run(capsys, "segment", commented, "--config", cfg, "--method", "exact",
                             "--quiet")
    assert code == 0, err
    assert [s["end"] for s in json.loads(stdout)["segments"]] == [80, 160]


def test_parquet_without_pyarrow_names_the_extra(inputs, capsys, monkeypatch):
    demo, cfg, out = inputs
    parquet = demo.with_suffix(".parquet")
    pd.read_csv(demo).to_parquet(parquet)
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # what an uninstalled module looks like
    code, stdout, err = _run(capsys, "segment", parquet, "--config", cfg, "--out",
                             out / "c.json")
    assert code == 2 and stdout == "" and list(out.iterdir()) == []
    (line,) = err.strip().splitlines()
    assert line == ("cst-bayes: error: reading Parquet demonstrations needs pyarrow, which is "
                    'not installed: pip install "cst-bayes[parquet]"')


def test_segment_many_without_dask_names_the_extra(inputs, capsys, monkeypatch):
    demo, cfg, out = inputs
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    code, _, err = _run(capsys, "segment-many", demo, "--config", cfg, "--out", out / "many")
    assert code == 2 and not (out / "many").exists()
    (line,) = err.strip().splitlines()
    assert line.startswith("cst-bayes: error: cst-bayes segment-many needs dask.distributed")
    assert line.endswith('pip install "cst-bayes[dask]"')


@pytest.mark.parametrize("command", ["red-room", "corridor"])
def test_robot_experiments_without_pybullet_name_the_extra(command, tmp_path):
    code = ("import sys\nsys.modules['pybullet'] = None\nfrom cst_bayes.cli import main\n"
            f"sys.exit(main({[command, '--out', str(tmp_path / 'o'), '--quiet']!r}))\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert run.returncode == 2 and run.stdout == ""
    (line,) = run.stderr.strip().splitlines()
    assert line.startswith("cst-bayes: error: ") and 'pip install "cst-bayes[sim]"' in line
    assert not (tmp_path / "o").exists()


# -- figures that cannot cost a result ----------------------------------------------------------
def _failing_plot(*args, **kwargs):
    raise RuntimeError("no display of that kind")


def test_a_failed_figure_keeps_the_chain(inputs, capsys, monkeypatch):
    import cst_bayes.plotting

    demo, cfg, out = inputs
    monkeypatch.setattr(cst_bayes.plotting, "plot_chain", _failing_plot)
    code, stdout, err = _run(capsys, "segment", demo, "--config", cfg, "--out", out / "c.json",
                             "--plot", out / "c.png", "--method", "exact")
    assert code == 1
    assert err.strip().splitlines() == [
        f"cst-bayes: error: plot: RuntimeError: no display of that kind; {out / 'c.json'} was "
        "written"]
    assert sorted(p.name for p in out.iterdir()) == ["c.json"]
    assert len(json.loads((out / "c.json").read_text())["segments"]) == 2
    assert f"wrote {out / 'c.json'}" in stdout and "c.png" not in stdout


def test_a_failed_figure_after_stdout_says_so(inputs, capsys, monkeypatch):
    import cst_bayes.plotting

    demo, cfg, out = inputs
    monkeypatch.setattr(cst_bayes.plotting, "plot_chain", _failing_plot)
    code, stdout, err = _run(capsys, "segment", demo, "--config", cfg, "--plot", out / "c.png",
                             "--method", "exact", "--quiet")
    assert code == 1 and json.loads(stdout)["method"] == "exact"
    assert err.strip().splitlines()[-1].endswith("; the result was printed on stdout")
    assert list(out.iterdir()) == []


def test_summary_goes_to_stderr_when_the_chain_goes_to_stdout(inputs, capsys):
    demo, cfg, out = inputs
    code, stdout, err = _run(capsys, "segment", demo, "--config", cfg, "--out", "-", "--plot",
                             out / "c.png", "--method", "exact")
    assert code == 0 and json.loads(stdout)["segments"]
    assert err.splitlines() == ["demo: 2 segments (exact), log MAP "
                                f"{json.loads(stdout)['log_map']:.4f}", f"wrote {out / 'c.png'}"]
    assert (out / "c.png").read_bytes()[:8] == PNG_MAGIC


# -- one vocabulary, examples, version ----------------------------------------------------------
def _parsers(parser, name="cst-bayes"):
    """Every parser under ``parser`` (itself first), with its command line."""
    import argparse

    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, child in action.choices.items():
                yield from _parsers(child, f"{name} {sub}")


def _options(parser) -> set[str]:
    import argparse

    return {s for a in parser._actions if a.help is not argparse.SUPPRESS
            for s in a.option_strings}


def _leaves():
    import argparse

    return [(name, p) for name, p in _parsers(cli.build_parser())
            if not any(isinstance(a, argparse._SubParsersAction) for a in p._actions)]


def test_every_help_ends_with_examples(capsys):
    import argparse

    seen = []
    for name, parser in _parsers(cli.build_parser()):
        assert parser.formatter_class is argparse.RawDescriptionHelpFormatter, name
        assert (parser.epilog or "").startswith("Examples:\n  # "), name
        code = cli.main([*name.split()[1:], "--help"])
        text = capsys.readouterr().out
        assert code == 0 and "\nExamples:\n  # " in text, name
        commands = [ln.strip() for ln in parser.epilog.splitlines()[1:]
                    if ln.startswith("  cst-bayes ")]
        assert commands and all(c.startswith(name.split()[0]) for c in commands), name
        seen.append(name)
    assert {"cst-bayes", "cst-bayes segment", "cst-bayes pinball learn",
            "cst-bayes check-plugin"} <= set(seen)


def test_examples_name_files_that_exist():
    root = Path(__file__).resolve().parents[1]
    named = set()
    for _, parser in _parsers(cli.build_parser()):
        text = parser.epilog.replace("\\\n", " ")
        named |= {w.strip("'") for w in text.split() if w.strip("'").startswith("notebooks/")}
    assert named
    for path in named:
        assert list(root.glob(path)), path


def test_the_nile_examples_run(tmp_path, capsys, monkeypatch):
    """The Nile examples of ``segment --help`` and ``tree --help``, as written (the shipped
    data, outputs in the working directory)."""
    import shlex

    root = Path(__file__).resolve().parents[1]
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notebooks").symlink_to(root / "notebooks")
    parser = cli.build_parser()
    runs = [line.strip() for _, p in _parsers(parser) if p.prog.split()[-1] in ("segment", "tree")
            for line in p.epilog.replace("\\\n", " ").splitlines()
            if line.strip().startswith("cst-bayes") and "nile" in line]
    assert len(runs) == 2
    for line in runs:
        code = cli.main(shlex.split(line)[1:])
        out, err = capsys.readouterr()
        assert code == 0, (line, err)
    assert json.loads((tmp_path / "nile-tree.json").read_text())["trees"]
    assert (tmp_path / "nile-tree.png").read_bytes()[:8] == PNG_MAGIC


def test_version(capsys):
    import cst_bayes

    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out == f"cst-bayes {cst_bayes.__version__}\n"
    assert cst_bayes.__version__[0].isdigit()


def test_one_vocabulary():
    """``--out`` everywhere but check-plugin; ``--quiet`` everywhere; ``--seed`` on every
    command with randomness; ``--jobs``, never ``--workers`` or ``--out-dir``, in any help."""
    random = {"segment", "tree", "segment-many", "red-room", "corridor", "check-plugin",
              "pinball trees", "pinball learn"}
    leaves = dict((name.removeprefix("cst-bayes "), p) for name, p in _leaves())
    assert random <= set(leaves)
    for name, parser in leaves.items():
        opts = _options(parser)
        assert "--quiet" in opts, name
        assert ("--out" in opts) == (name != "check-plugin"), name
        assert not opts & {"--out-dir", "--workers", "--out-file", "--threads"}, name
        if name in random:
            assert "--seed" in opts, name
    for name in ("segment-many", "red-room", "pinball learn"):
        assert "--jobs" in _options(leaves[name]), name


def test_renamed_options_still_parse_with_a_note(tmp_path, capsys):
    args = cli.build_parser().parse_args(["segment-many", "d.csv", "--config", "c.toml",
                                          "--out-dir", "o", "--workers=2"])
    assert args.out == "o" and args.jobs == 2
    assert args.deprecated_options == ["--out-dir is deprecated and will be removed: use --out",
                                       "--workers is deprecated and will be removed: use --jobs"]
    code, _, err = _run(capsys, "segment-many", tmp_path / "none.csv", "--config",
                        tmp_path / "c.toml", "--out-dir", tmp_path / "o")
    assert code == 2 and err.splitlines()[0] == (
        "cst-bayes: note: --out-dir is deprecated and will be removed: use --out")
    assert cli.build_parser().parse_args(["segment", "d.csv", "--config", "c"]).out == "-"


def test_bad_numbers_are_usage_errors_naming_the_option(capsys):
    for argv, needle in ((["segment-many", "d", "--config", "c", "--out", "o", "--jobs", "0"],
                          "argument --jobs: must be >= 1, got 0"),
                         (["red-room", "--jobs", "3"], "argument --jobs: must be 1 to 2, got 3"),
                         (["pinball", "learn", "--runs", "x"],
                          "argument --runs: must be a whole number >= 1, got 'x'"),
                         (["check-plugin", "fourier", "--seed", "-1"],
                          "argument --seed: must be >= 0, got -1")):
        code, stdout, err = _run(capsys, *argv)
        assert code == 2 and stdout == ""
        (line,) = err.strip().splitlines()
        assert line.startswith("cst-bayes ") and needle in line, line


def test_check_plugin_quiet_prints_only_failures(capsys, monkeypatch):
    code, stdout, err = _run(capsys, "check-plugin", "constant", "--quiet")
    assert code == 0 and stdout == "" and err == ""
    monkeypatch.syspath_prepend(str(Path(__file__).parent / "broken_plugins"))
    code, stdout, _ = _run(capsys, "check-plugin", "broken_range", "--kind", "abstraction",
                           "--quiet")
    assert code == 1 and stdout.splitlines()
    assert all(line.startswith("FAIL ") for line in stdout.splitlines())


def test_a_third_party_command_gets_the_same_help(monkeypatch, capsys):
    """The example plugin package's ``describe`` declares its options with
    :mod:`cst_bayes.cli.options`, like the built-ins."""
    monkeypatch.syspath_prepend(str(Path(__file__).parent / "plugins"))
    try:
        assert cli.main(["describe", "--help"]) == 0
        text = capsys.readouterr().out
    finally:
        for name in ("cst_thirdparty", "cst_thirdparty.commands"):
            sys.modules.pop(name, None)
    assert "--config CFG.toml" in text and "\nExamples:\n  # " in text
