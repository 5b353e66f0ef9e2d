"""``cst-bayes pinball trees`` end to end, its bad input, and the rerun of its outputs with
``cst-bayes segment``."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from cst_bayes import cli


def test_pinball_is_registered(capsys):
    assert cli.main(["pinball", "trees", "--help"]) == 0
    text = capsys.readouterr().out
    for option in ("--pairs", "--seed", "--out", "--quiet"):
        assert option in text
    assert cli.main(["pinball", "record", "--help"]) == 0
    text = capsys.readouterr().out
    for option in ("--map", "--out", "--start", "--rate", "--quiet"):
        assert option in text


@pytest.mark.parametrize("argv, needle", [
    (["--pairs", "0"], "argument --pairs: must be >= 1, got 0"),
    (["--seed", "-1"], "argument --seed: must be >= 0, got -1"),
])
def test_bad_arguments_exit_2_and_write_nothing(tmp_path, capsys, argv, needle):
    out = tmp_path / "out"
    assert cli.main(["pinball", "trees", *argv, "--out", str(out), "--quiet"]) == 2
    assert needle in capsys.readouterr().err
    assert not out.exists()


def test_record_checks_its_output_before_the_play(tmp_path, capsys):
    code = cli.main(["pinball", "record", "--out", str(tmp_path / "no" / "p.csv")])
    assert code == 2 and "does not exist" in capsys.readouterr().err
    code = cli.main(["pinball", "record", "--out", str(tmp_path / "p.json")])
    assert code == 2 and "unsupported extension '.json'" in capsys.readouterr().err


def test_record_refuses_a_bad_map(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[ball]\nstarts = [[0.5, 0.5]]\nradius = 0.01\n")
    code = cli.main(["pinball", "record", "--map", str(bad), "--out", str(tmp_path / "p.csv")])
    assert code == 2
    assert "missing key(s) ['target', 'obstacles']" in capsys.readouterr().err
    assert not (tmp_path / "p.csv").exists()


@pytest.mark.slow
def test_trees_end_to_end(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["pinball", "trees", "--pairs", "1", "--seed", "0", "--out", str(out)]) == 0
    printed = capsys.readouterr()
    assert "1 pair(s):" in printed.out and "pair 0 start 1" in printed.err
    summary = json.loads((out / "summary.json").read_text())
    assert [d["file"] for d in summary["demonstrations"]] == ["demo0.csv", "demo1.csv"]
    assert [d["start"] for d in summary["demonstrations"]] == [0, 1]
    for d in summary["demonstrations"]:
        frame = pd.read_csv(out / d["file"])
        assert d["steps"] == len(frame) and d["return"] == pytest.approx(frame["reward"].sum())
        segs = d["segments"]
        assert segs and segs[-1]["end"] == len(frame)
        assert all(a["end"] <= b["start"] for a, b in zip(segs, segs[1:], strict=False))
    (pair,) = summary["pairs"]
    assert pair["demos"] == [0, 1]
    assert isinstance(pair["merged_with_bias"], bool)
    assert isinstance(pair["merged_without_bias"], bool)
    assert pair["skills"] == sum(len(t["skills"]) for t in summary["trees"][0]["trees"])
    for name in ("config.toml", "map.toml", "tree0.json", "tree0_nobias.json", "figure8.png",
                 "figure9.png", "figure10.png"):
        assert (out / name).stat().st_size > 0, name
    # the written config reruns on the written demonstrations
    seg_out = tmp_path / "seg.json"
    assert cli.main(["segment", str(out / "demo0.csv"), "--config", str(out / "config.toml"),
                     "--out", str(seg_out), "--quiet"]) == 0
    chain = json.loads(seg_out.read_text())
    bounds = [(s["start"], s["end"]) for s in chain["segments"]]
    assert bounds == [(s["start"], s["end"]) for s in summary["demonstrations"][0]["segments"]]
