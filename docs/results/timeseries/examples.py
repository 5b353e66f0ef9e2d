"""The worked examples of docs/timeseries.md: the Nile and a two-piece trend, no setting given.

    python docs/results/timeseries/examples.py docs/images/timeseries_examples.png
"""

from __future__ import annotations

import sys

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from cst_bayes import changepoints


def _panel(ax, bx, series: pd.Series, title: str) -> None:
    result = changepoints(series)
    x = series.index.to_numpy()
    ax.plot(x, series.to_numpy(), color="0.55", lw=1)
    t = np.arange(len(series))
    for _, row in result.segments.iterrows():
        s, e = int(row["start"]), int(row["end"])
        line = row["value_start"] + row["slope"] * (t[s:e] - s)
        ax.plot(x[s:e], line, color="tab:red", lw=2)
    for loc in result.locations:
        ax.axvline(x[loc], color="tab:red", ls=":", lw=1)
        bx.axvline(x[loc], color="tab:red", ls=":", lw=1)
    bx.fill_between(x, result.changepoint_prob, step="mid", color="tab:blue", alpha=0.6)
    bx.set_ylim(0, 1.05)
    bx.set_ylabel("P(change)")
    ax.set_title(f"{title}: {len(result.locations)} change(s) at "
                 f"{[series.index[i] for i in result.locations]}")
    print(title, result.segments.round(3).to_string(index=False), sep="\n")


def main(out: str) -> None:
    nile = pd.read_csv("notebooks/data/nile.csv", comment="#").set_index("year")["flow"]
    rng = np.random.default_rng(0)
    t = np.arange(300)
    trend = pd.Series(np.where(t < 150, 0.05 * t, 7.5 - 0.03 * (t - 150))
                      + rng.normal(0, 1, 300), name="signal")
    fig, axes = plt.subplots(2, 2, figsize=(11, 5), sharex="col",
                             gridspec_kw={"height_ratios": [3, 1]})
    _panel(axes[0, 0], axes[1, 0], nile, "Nile flow")
    _panel(axes[0, 1], axes[1, 1], trend, "two linear pieces")
    axes[1, 0].set_xlabel("year")
    axes[1, 1].set_xlabel("step")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "timeseries_examples.png")
