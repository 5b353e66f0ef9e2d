"""``cst-bayes corridor``: registered as an entry point; bad flags are one-line errors that
write nothing."""

from __future__ import annotations

from cst_bayes import cli, plugins


def test_corridor_is_a_command_entry_point() -> None:
    assert "corridor" in plugins.names(plugins.COMMANDS)


def test_bad_flags_fail_without_writing(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    for flags in (["--demos", "0"], ["--seed", "-1"], ["--replay-trials", "-2"]):
        code = cli.main(["corridor", "--out", str(out), *flags])
        err = capsys.readouterr().err
        assert code != 0 and len(err.strip().splitlines()) == 1 and flags[0] in err
        assert not out.exists()
