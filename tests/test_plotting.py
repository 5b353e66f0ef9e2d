"""Chain plots: one dashed line per changepoint, segments coloured by abstraction."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import to_rgba

from cst_bayes import SkillChain
from cst_bayes.domains import synthetic
from cst_bayes.errors import DemonstrationError
from cst_bayes.plotting import abstraction_colors, plot_chain


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _dashed(ax) -> list[float]:
    return sorted(line.get_xdata()[0] for line in ax.lines if line.get_linestyle() == "--")


@pytest.fixture(scope="module")
def robot():
    frame, truth = synthetic.point_robot(seed=0)
    config = synthetic.example_config()
    demo = config.demonstration(frame, "fig5")
    starts = [s for s, _, _ in truth]
    chain = SkillChain.from_labels(starts, [o for _, _, o in truth], T=len(frame),
                                   config=config.to_dict(), demo="fig5")
    return demo, chain, config


def test_one_dashed_line_per_changepoint_in_each_panel(robot):
    demo, chain, config = robot
    fig = plot_chain(chain, demo)
    assert len(fig.axes) == 2
    for ax in fig.axes:
        assert _dashed(ax) == [cp - 0.5 for cp in chain.changepoints]
        assert len(ax.patches) == len(chain)  # one shaded span per segment


def test_segments_coloured_by_abstraction(robot):
    demo, chain, config = robot
    fig = plot_chain(chain, demo, config.build_library())
    colors = abstraction_colors(config.build_library().names)
    ret_ax = fig.axes[0]
    bold = [line for line in ret_ax.lines if line.get_linewidth() == 2.0]
    assert len(bold) == len(chain)
    for line, seg in zip(bold, chain, strict=True):
        assert to_rgba(line.get_color()) == to_rgba(colors[seg.abstraction])
        assert line.get_xdata()[0] == seg.start and line.get_xdata()[-1] == seg.end - 1
    # the return curve is the truncated return of the rewards (-1 per step, gamma = 1)
    full = ret_ax.lines[0].get_ydata()
    np.testing.assert_allclose(full, -np.arange(len(full), 0, -1))
    legend = [t.get_text() for t in ret_ax.get_legend().get_texts()]
    assert legend == ["door", "key", "lock"]


def test_given_axes_and_no_library():
    frame = pd.DataFrame({"reward": np.sin(np.arange(30.0))})
    chain = SkillChain.from_labels([0, 10, 18, 25], ["a", "b", "a", "c"], T=30)
    fig, ax = plt.subplots()
    out = plot_chain(chain, frame, ax=ax, gamma=0.0)
    assert out is fig and fig.axes == [ax]
    assert _dashed(ax) == [9.5, 17.5, 24.5]
    np.testing.assert_allclose(ax.lines[0].get_ydata(), np.sin(np.arange(30.0)))
    assert ax.get_ylabel() == "signal"


def test_length_mismatch_is_an_error(robot):
    demo, chain, _ = robot
    short = SkillChain.from_labels([0, 5], ["door", "key"], T=10)
    with pytest.raises(DemonstrationError, match="covers 10 steps"):
        plot_chain(short, demo)
