"""Figures of a skill chain over its demonstration.

* :func:`plot_chain`: a segmented demonstration (the paper's Figures 5 and 15): the sample
  return, the abstractions' state variables, changepoints as dashed lines and each segment
  coloured by its abstraction.

Plots are free functions over the result types; no result type imports this module.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from cst_bayes.config import CSTConfig
from cst_bayes.demonstration import Demonstration
from cst_bayes.errors import DemonstrationError
from cst_bayes.returns import truncated_returns

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from cst_bayes.abstraction import AbstractionLibrary
    from cst_bayes.demonstration import Demonstration
    from cst_bayes.segmentation.chain import SkillChain

__all__ = ["abstraction_colors", "plot_chain"]

CHANGEPOINT_STYLE = {"color": "0.2", "linestyle": "--", "linewidth": 1.0}
"""How changepoints are drawn (dashed vertical lines, as in the paper)."""


def abstraction_colors(names: Sequence[str]) -> dict[str, Any]:
    """A stable colour per abstraction name (tab10, then tab20, in library order)."""
    import matplotlib as mpl

    cmap = mpl.colormaps["tab10" if len(names) <= 10 else "tab20"]
    return {name: cmap(i % cmap.N) for i, name in enumerate(names)}


def _config_of(chain: SkillChain) -> CSTConfig | None:
    return None if chain.config is None else CSTConfig.from_dict(chain.config)


def _scaled(values: np.ndarray) -> np.ndarray:
    lo, hi = np.nanmin(values), np.nanmax(values)
    return np.zeros_like(values) if hi - lo <= 0 else (values - lo) / (hi - lo)


def _shade(ax: Axes, chain: SkillChain, colors: dict[str, Any]) -> None:
    for seg in chain:
        ax.axvspan(seg.start - 0.5, seg.end - 0.5, color=colors.get(seg.abstraction, "0.8"),
                   alpha=0.12, linewidth=0)
    for cp in chain.changepoints:
        ax.axvline(cp - 0.5, **CHANGEPOINT_STYLE)


def plot_chain(
    chain: SkillChain,
    demo: Demonstration,
    library: AbstractionLibrary | None = None,
    ax: Axes | Sequence[Axes] | None = None,
    gamma: float | None = None,
) -> Figure:
    """Plot a skill chain over its demonstration (the paper's Figures 5 and 15).

    Top panel: the sample return ``R_t`` (discounted sum of rewards from ``t`` to the end; the
    signal itself when ``gamma = 0``), drawn in each segment's abstraction colour. Bottom panel:
    every abstraction's state variables, each min-max scaled to [0, 1], thin; the variables of
    the abstraction chosen for a segment drawn bold inside it. Both panels shade each segment in
    its abstraction's colour and draw every changepoint as a dashed vertical line.

    Args:
        chain: the segmentation.
        demo: its demonstration (a :class:`~cst_bayes.Demonstration`, or a DataFrame read
            with the chain's config).
        library: the abstraction library (for the state variables and the colour order);
            default: built from ``chain.config``; without either, only the return is drawn.
        ax: one Axes (the return panel only) or two (return, features); default: a new figure.
        gamma: the discount of the return; default: the chain's config ``gamma``, else 1.

    Returns:
        The matplotlib Figure.

    >>> import pandas as pd
    >>> from cst_bayes import SkillChain
    >>> frame = pd.DataFrame({"reward": [-1.0] * 6})
    >>> chain = SkillChain.from_labels([0, 2, 4], ["a", "b", "a"], T=6)
    >>> fig = plot_chain(chain, frame)
    >>> sum(line.get_linestyle() == "--" for line in fig.axes[0].lines)
    2
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    config = _config_of(chain)
    if config is not None:
        demo = config.demonstration(demo, "demonstration")
    elif not isinstance(demo, Demonstration):
        demo = Demonstration(demo, name="demonstration")
    T = demo.num_steps
    if chain.segments and chain.segments[-1].end != T:
        raise DemonstrationError(
            f"plot_chain: the chain covers {chain.segments[-1].end} steps but the "
            f"demonstration {demo.name!r} has {T}"
        )
    if library is None and config is not None and config.abstractions:
        library = config.build_library()
    if gamma is None:
        gamma = float(config.model_options.get("gamma", 1.0)) if config is not None else 1.0

    names = list(library.names) if library is not None else list(dict.fromkeys(chain.abstractions))
    colors = abstraction_colors(names)
    with_features = library is not None and any(a.columns for a in library)

    if ax is None:
        rows = 2 if with_features else 1
        fig, axes = plt.subplots(rows, 1, sharex=True, figsize=(10, 3 + 2.5 * rows),
                                 squeeze=False)
        axes = list(axes[:, 0])
    else:
        axes = [ax] if not isinstance(ax, Sequence | np.ndarray) else list(ax)
        fig = axes[0].figure
    ret_ax = axes[0]
    feat_ax = axes[1] if len(axes) > 1 and with_features else None

    steps = np.arange(T)
    returns = truncated_returns(demo.rewards, gamma)
    ret_ax.plot(steps, returns, color="0.75", linewidth=1.0, zorder=1)
    for seg in chain:
        sl = slice(seg.start, seg.end)
        ret_ax.plot(steps[sl], returns[sl], color=colors.get(seg.abstraction, "0.3"),
                    linewidth=2.0, zorder=2)
    ret_ax.set_ylabel("return" if gamma > 0 else "signal")
    title = f"{chain.demo or demo.name}: {len(chain)} skills ({chain.method}"
    title += f", log MAP {chain.log_map:.1f})" if np.isfinite(chain.log_map) else ")"
    ret_ax.set_title(title)
    _shade(ret_ax, chain, colors)
    if len(chain) <= 30:
        for seg in chain:
            ret_ax.text(0.5 * (seg.start + seg.end - 1), 0.98, seg.abstraction, ha="center",
                        va="top", fontsize=8, rotation=90 if len(chain) > 8 else 0,
                        transform=ret_ax.get_xaxis_transform())

    if feat_ax is not None:
        scaled = {c: _scaled(demo.states([c])[:, 0]) for c in library.columns}
        for a in library:
            for c in a.columns:
                feat_ax.plot(steps, scaled[c], color=colors[a.name], linewidth=0.6, alpha=0.45)
        for seg in chain:
            if seg.abstraction not in names:
                continue
            sl = slice(seg.start, seg.end)
            for c in library[seg.abstraction].columns:
                feat_ax.plot(steps[sl], scaled[c][sl], color=colors[seg.abstraction],
                             linewidth=2.0)
        feat_ax.set_ylabel("state variables (scaled)")
        _shade(feat_ax, chain, colors)
    axes[-1].set_xlabel("step")
    used = [n for n in names if n in set(chain.abstractions)]
    ret_ax.legend(handles=[Patch(color=colors[n], label=n) for n in used], loc="lower right",
                  fontsize=8, title="abstraction")
    ret_ax.set_xlim(-0.5, T - 0.5)
    if ax is None:
        fig.tight_layout()
    return fig
