"""Human recording, headless: synthetic matplotlib key events drive the recorder."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backend_bases import KeyEvent  # noqa: E402

from cst_bayes.domains.pinball.expert import COLUMNS  # noqa: E402
from cst_bayes.domains.pinball.record import KEY_ACTIONS, Recorder, RecordingAborted  # noqa: E402
from cst_bayes.domains.pinball.sim import Pinball  # noqa: E402


@pytest.fixture(scope="module")
def sim():
    return Pinball.from_name("hard_two_starts")


def _press(fig, key, down=True):
    name = "key_press_event" if down else "key_release_event"
    fig.canvas.callbacks.process(name, KeyEvent(name, fig.canvas, key))


def test_keys_map_to_actions_and_the_csv_replays(sim, tmp_path):
    fig = plt.figure()
    rec = Recorder(sim, start=0)
    rec.attach(fig)
    script = [("right", 3), (None, 2), ("up", 2), ("left", 1)]
    expected = []
    for key, n in script:
        if key is not None:
            _press(fig, key)
        for _ in range(n):
            rec.tick()
            expected.append(KEY_ACTIONS.get(key, 4) if key else 4)
        if key is not None:
            _press(fig, key, down=False)
    # two arrows held: the most recent wins; releasing it falls back to the other
    _press(fig, "down")
    _press(fig, "right")
    rec.tick()
    _press(fig, "right", down=False)
    rec.tick()
    expected += [0, 1]
    plt.close(fig)
    frame = rec.frame()
    assert list(frame.columns) == list(COLUMNS)
    assert frame["action"].tolist() == expected
    out = sim.rollout(np.asarray(sim.reset(0)), np.array(expected))
    np.testing.assert_array_equal(frame[["x", "y", "xdot", "ydot"]].to_numpy()[1:],
                                  np.asarray(out.state)[:-1])
    np.testing.assert_array_equal(frame["reward"].to_numpy(), np.asarray(out.reward))
    # not in the hole: writing refuses and leaves no file
    with pytest.raises(RecordingAborted, match="did not reach the hole"):
        rec.write(tmp_path / "play.csv")
    assert not (tmp_path / "play.csv").exists()


def test_a_finished_play_is_written(sim, tmp_path):
    m = sim.map
    rec = Recorder(sim)
    rec.state = np.array([m.target[0] - 0.07, m.target[1], 0.0, 0.0])  # left of the hole
    rec.key_press("right")
    while not rec.tick():
        pass
    assert rec.done
    frame = rec.write(tmp_path / "play.csv")
    back = pd.read_csv(tmp_path / "play.csv")
    pd.testing.assert_frame_equal(back, frame)
    assert back["reward"].iloc[-1] == 10_000 - 5


def test_quit_key_ends_the_play(sim):
    rec = Recorder(sim)
    rec.tick()
    rec.key_press("q")
    assert rec.tick() is True and not rec.done
