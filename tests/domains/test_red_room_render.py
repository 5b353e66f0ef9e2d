"""Rendering: a camera image and the top-down map."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image
import numpy as np
from matplotlib.figure import Figure

from cst_bayes.domains.red_room import RedRoom, draw_room, render_image


def test_render_image_writes_a_png(tmp_path: Path) -> None:
    with RedRoom(seed=0) as sim:
        path = render_image(sim, tmp_path / "room.png")
    img = matplotlib.image.imread(path)
    assert img.shape[:2] == (240, 320)
    assert float(np.std(img[..., :3])) > 0.05  # not a blank image


def test_draw_room_draws_walls_objects_and_takes_trajectories() -> None:
    fig = Figure()
    ax = fig.add_subplot()
    draw_room(ax, door_open=True)
    ax.plot([55, 100, 100], [45, 145, 195])
    assert len(ax.patches) >= 9  # 8 walls, the door, the start arrow
    assert {t.get_text() for t in ax.texts} >= {"button", "handle", "entrance", "switch"}
    x0, x1 = ax.get_xlim()
    assert x0 < 0 and x1 > 480
