"""CST on the Red Room: a demonstration segments into Table 2's ten skills; the experiment
writes its outputs."""

import json

import pytest

import cst_bayes.domains.red_room.experiment as experiment
from cst_bayes.domains.red_room import EXPECTED_SKILLS, record_demonstrations
from cst_bayes.domains.red_room.config import red_room_config
from cst_bayes.domains.red_room.experiment import PAPER_TABLE2, run
from cst_bayes.segmentation import segment


def titles_at_top(fig) -> list[str]:
    """The visible, non-empty titles drawn above a figure's top panel: the figure's own texts
    (a suptitle among them) and the top axes' left, centre and right titles."""
    texts = [t.get_text() for t in fig.texts if t.get_visible()]
    top = fig.axes[0]
    if top.title.get_visible():
        texts += [top.get_title(loc) for loc in ("left", "center", "right")]
    return [t for t in texts if t.strip()]


@pytest.mark.slow
def test_one_demonstration_segments_into_the_ten_skills_of_table2():
    frame = record_demonstrations(n=1, seed=3)[0]
    config = red_room_config(seed=0)
    chain = segment(config.demonstration(frame, name="demo"), config, method="online",
                         with_merge=False)
    assert chain.abstractions == [a for _, a, _ in PAPER_TABLE2]
    # each skill boundary lies within 10 steps (1.25 s) of a controller-phase boundary
    phases = frame["controller"].to_numpy()
    boundaries = [t for t in range(1, len(phases)) if phases[t] != phases[t - 1]]
    for cp in chain.changepoints:
        assert min(abs(cp - b) for b in boundaries) <= 10, (cp, boundaries)


@pytest.mark.slow
def test_experiment_writes_its_outputs(tmp_path, monkeypatch):
    figure15 = []
    make_figure15 = experiment._figure15

    def keep_figure15(*args):
        figure15.append(make_figure15(*args))
        return figure15[-1]

    monkeypatch.setattr(experiment, "_figure15", keep_figure15)
    summary = run(tmp_path, n_demos=2, seed=0, render=True, replay_trials=1,
                  replay_augment=1)
    for name in ("summary.json", "table2.md", "tree.json", "config.toml", "demo0.csv",
                 "demo1.csv", "figure15.png", "room_map.png", "room.png"):
        assert (tmp_path / name).is_file(), name
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["learning"]["episodes"] == summary["learning"]["episodes"] >= 1
    assert saved["learning"]["optimal"] is True
    assert [d["steps"] for d in saved["demonstrations"]] == [
        d["steps"] for d in summary["demonstrations"]]
    assert "| A | torso-button |" in (tmp_path / "table2.md").read_text()
    replay = saved["replay"]
    assert set(replay["by_policy"]) == {"spline", "ridge", "ridge_aug"}
    assert replay["perturbation"]["torso_cm_rad"] == [20.0, 0.3]
    assert set(replay["per_skill"]) <= {f"{r}" for r in EXPECTED_SKILLS}
    assert all(0.0 <= v <= 1.0 for v in replay["per_skill"].values())
    assert 0.0 <= replay["chain"] <= 1.0 and replay["trials"] == 1
    # Figure 15 has one title line at the top, not plot_chain's axes title under a suptitle
    (fig,) = figure15
    (title,) = titles_at_top(fig)
    assert "\n" not in title and "demo0" in title and "Figure 15" in title


def test_red_room_subcommand_rejects_bad_arguments(capsys):
    from cst_bayes.cli import main

    assert main(["red-room", "--demos", "0", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--demos" in err[0]


def test_red_room_subcommand_rejects_negative_replay_trials(capsys):
    from cst_bayes.cli import main

    assert main(["red-room", "--replay-trials", "-1", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--replay-trials" in err[0] and "0 skips" in err[0]


def test_red_room_subcommand_passes_replay_trials_through(monkeypatch, tmp_path):
    import cst_bayes.domains.red_room.experiment as experiment
    from cst_bayes.cli import main

    seen = {}

    def fake_run(out, **kwargs):
        seen.update(kwargs, out=out)
        return {"table2_matches": 0, "skills": 0, "trees": 0}

    monkeypatch.setattr(experiment, "run", fake_run)
    assert main(["red-room", "--replay-trials", "0", "--demos", "1", "--quiet",
                 "--out", str(tmp_path)]) == 0
    assert seen["replay_trials"] == 0 and seen["n_demos"] == 1 and seen["out"] == str(tmp_path)


def test_red_room_subcommand_fails_loudly_when_learning_is_not_optimal(monkeypatch, tmp_path,
                                                                     capsys):
    import cst_bayes.domains.red_room.learning as learning
    import cst_bayes.domains.red_room.recorder as recorder
    from cst_bayes.cli import main

    def stuck(seed=0, **kwargs):
        return learning.LearningResult(
            episodes=30, episode_seconds=[1.0] * 30, episode_sim_seconds=[229.0] * 30,
            episode_controllers=[["navigate_handle"]] * 30, episode_explored=[0] * 30,
            policy=["navigate_handle"], optimal=False, model=learning.TransitionModel())

    def no_demonstrations(*args, **kwargs):
        raise AssertionError("demonstrations recorded after learning failed")

    monkeypatch.setattr(learning, "learn_task", stuck)
    monkeypatch.setattr(recorder, "record_demonstrations", no_demonstrations)
    out = tmp_path / "out"
    assert main(["red-room", "--seed", "5", "--demos", "2", "--replay-trials", "0", "--jobs", "1",
                 "--out", str(out)]) == 2
    captured = capsys.readouterr()
    errors = [line for line in captured.err.splitlines() if "error" in line]
    assert errors == ["cst-bayes: error: learning did not find the optimal controller sequence "
                      "for seed 5 after 30 episodes (found: navigate_handle)"]
    assert "match Table 2" not in captured.err + captured.out
    assert not list(out.glob("demo*.csv")) and not (out / "summary.json").exists()


def stuck_learner(seed: int = 0, **kwargs):
    """A learner that never finds the task (module level: sent to a second process)."""
    import cst_bayes.domains.red_room.learning as learning

    return learning.LearningResult(
        episodes=30, episode_seconds=[1.0] * 30, episode_sim_seconds=[229.0] * 30,
        episode_controllers=[["navigate_handle"]] * 30, episode_explored=[0] * 30,
        policy=["navigate_handle"], optimal=False, model=learning.TransitionModel())


def test_parallel_run_writes_nothing_when_learning_is_not_optimal(tmp_path):
    """With ``parallel``, demonstrations are recorded and merged while the learner runs in a
    second process; its failure must still leave no output that looks like success."""
    from cst_bayes.domains.red_room.learning import LearningError

    out = tmp_path / "out"
    with pytest.raises(LearningError, match="seed 3 after 30 episodes"):
        run(out, n_demos=1, seed=3, render=False, replay_trials=0, parallel=True,
            learner=stuck_learner)
    assert not out.exists() or not any(out.iterdir())


def test_red_room_subcommand_rejects_bad_jobs(capsys):
    from cst_bayes.cli import main

    assert main(["red-room", "--jobs", "3", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--jobs" in err[0]
