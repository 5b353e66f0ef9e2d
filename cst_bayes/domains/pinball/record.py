"""Human demonstrations: play Pinball with the arrow keys in a matplotlib window.

The board is drawn y-down (as in :mod:`.render`), so the arrow keys push the way they point:
right = ``+x`` (action 0), down = ``+y`` (1), left = ``-x`` (2), up = ``-y`` (3); no arrow held
= no-op (4). With several arrows held, the most recently pressed wins. The simulator steps at a
fixed rate (default 20 steps a second) whatever the keys do, as the paper's Java Pinball did;
``q`` or Escape gives up. When the ball reaches the hole the play is written as CSV with the
expert's columns (:data:`~.expert.COLUMNS`); a play given up writes nothing and is reported as
such.

:class:`Recorder` holds the logic without any window (tested with synthetic key events);
:func:`record` opens the window.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cst_bayes.domains.pinball.expert import COLUMNS
from cst_bayes.domains.pinball.sim import Pinball
from cst_bayes.errors import CSTError

__all__ = ["KEY_ACTIONS", "Recorder", "RecordingAborted", "record"]

KEY_ACTIONS = {"right": 0, "down": 1, "left": 2, "up": 3}
"""Arrow key -> action (the board is drawn y-down)."""
QUIT_KEYS = ("q", "escape")


class RecordingAborted(CSTError):
    """The player gave up (or the step limit passed) before the ball reached the hole."""


class Recorder:
    """Key state, fixed-rate stepping and the CSV table of one play.

    Args:
        sim: the map's simulator.
        start: the start state's index.
        max_steps: give up after this many steps.

    >>> rec = Recorder(Pinball.from_name("hard"))
    >>> rec.key_press("right"); rec.tick(); rec.key_release("right"); rec.tick()
    False
    False
    >>> rec.frame()["action"].tolist()
    [0, 4]
    """

    def __init__(self, sim: Pinball, start: int = 0, max_steps: int = 10_000) -> None:
        self.sim = sim
        self.start = start
        self.max_steps = max_steps
        self.state = np.asarray(sim.reset(start))
        self.held: list[str] = []
        self.rows: list[tuple] = []
        self.done = False
        self.quit = False

    def key_press(self, key: str | None) -> None:
        """A key went down (matplotlib key names)."""
        if key in KEY_ACTIONS and key not in self.held:
            self.held.append(key)
        elif key in QUIT_KEYS:
            self.quit = True

    def key_release(self, key: str | None) -> None:
        if key in self.held:
            self.held.remove(key)

    def action(self) -> int:
        """The action of the most recently pressed arrow still held, else the no-op."""
        return KEY_ACTIONS[self.held[-1]] if self.held else 4

    def tick(self) -> bool:
        """One simulator step with the current action; returns whether the play is over."""
        if self.done or self.quit:
            return True
        a = self.action()
        out = self.sim.step(self.state, a)
        s = self.state
        self.rows.append((len(self.rows), s[0], s[1], s[2], s[3], a, float(out.reward)))
        self.state = np.asarray(out.state)
        self.done = bool(out.done)
        if len(self.rows) >= self.max_steps and not self.done:
            self.quit = True
        return self.done or self.quit

    def frame(self) -> pd.DataFrame:
        """The play so far as the demonstration table."""
        frame = pd.DataFrame(self.rows, columns=list(COLUMNS))
        return frame.astype({"t": int, "action": int})

    def write(self, path: str | Path) -> pd.DataFrame:
        """Write the finished play as CSV (atomically).

        Raises:
            RecordingAborted: the ball has not reached the hole.
        """
        from cst_bayes.output import atomic_write

        if not self.done:
            raise RecordingAborted(f"the ball did not reach the hole ({len(self.rows)} steps "
                                   "played); nothing written")
        frame = self.frame()
        atomic_write(Path(path), frame.to_csv(index=False))
        return frame

    def attach(self, fig: Any) -> None:
        """Connect the recorder to a matplotlib figure's key events."""
        fig.canvas.mpl_connect("key_press_event", lambda e: self.key_press(e.key))
        fig.canvas.mpl_connect("key_release_event", lambda e: self.key_release(e.key))


def record(map_name: str | Path, out: str | Path, start: int = 0, rate: float = 20.0,
           max_steps: int = 10_000) -> pd.DataFrame:
    """Open a window, let a person play, write the play to ``out`` when the ball is in the hole.

    Raises:
        RecordingAborted: the window was closed or the player gave up first.
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    from cst_bayes.domains.pinball.maps import load_map
    from cst_bayes.domains.pinball.render import draw_map

    m = load_map(map_name)
    if not 0 <= start < len(m.starts):
        raise CSTError(f"--start must be in 0..{len(m.starts) - 1} for this map, got {start}")
    rec = Recorder(Pinball(m), start, max_steps)
    fig, ax = plt.subplots(figsize=(6, 6))
    draw_map(ax, m, starts=False)
    ax.set_title("arrows push the ball; q gives up")
    ball = Circle(tuple(rec.state[:2]), m.radius, color="tab:blue")
    ax.add_patch(ball)
    rec.attach(fig)
    timer = fig.canvas.new_timer(interval=int(1000 / rate))

    def on_tick():
        over = rec.tick()
        ball.center = tuple(rec.state[:2])
        fig.canvas.draw_idle()
        if over:
            timer.stop()
            plt.close(fig)

    timer.add_callback(on_tick)
    timer.start()
    plt.show()
    return rec.write(out)
