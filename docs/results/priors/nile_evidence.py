"""The Nile's log marginal likelihood over the noise prior, with the hand-set and fitted values.

Fits (sigma2_v, beta_v) of notebooks/data/nile.toml to notebooks/data/nile.csv on a 25 x 25
grid and draws the surface (relative to its maximum) with the config's own values and the
fitted ones marked, beside the two segmentations (exact MAP) they give.

    python docs/results/priors/nile_evidence.py docs/images/nile_evidence.png
"""

from __future__ import annotations

import sys

import matplotlib.pyplot as plt
import numpy as np

from cst_bayes import CSTConfig, fit_hyperparameters, segment


def main(out: str) -> None:
    config = CSTConfig.from_toml("notebooks/data/nile.toml")
    demo = config.load_demonstration("notebooks/data/nile.csv")
    fit = fit_hyperparameters(demo, config, params=["sigma2_v", "beta_v"], grid_points=25,
                              ranges={"beta_v": (1e-3, 1e9)})
    points, values = fit.grid
    grid = points[:-1]  # the last row is the config's own values
    k = int(round(np.sqrt(len(grid))))
    x = np.log10(grid[:, 0]).reshape(k, k)
    y = np.log10(grid[:, 1]).reshape(k, k)
    z = (values[:-1] - fit.log_evidence).reshape(k, k)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    levels = [-200, -100, -50, -20, -10, -5, -2, -1, 0]
    cs = ax.contourf(x, y, np.maximum(z, -200), levels=levels, cmap="viridis")
    fig.colorbar(cs, ax=ax, label="log evidence - its maximum")
    given = config.model_options
    ax.plot(np.log10(given["sigma2_v"]), np.log10(given["beta_v"]), "wo", ms=8,
            label=f"config: sigma2_v={given['sigma2_v']:.0f}, beta_v={given['beta_v']:g}")
    ax.plot(np.log10(fit.values["sigma2_v"]), np.log10(fit.values["beta_v"]), "r*", ms=14,
            label=f"fit: sigma2_v={fit.values['sigma2_v']:.0f}, "
                  f"beta_v={fit.values['beta_v']:.3g}")
    ax.set_xlabel("log10 sigma2_v")
    ax.set_ylabel("log10 beta_v")
    ax.set_title("Nile: log marginal likelihood of the noise prior")
    ax.legend(loc="lower left", fontsize=8)
    years = demo.frame["year"].to_numpy()
    bx.plot(years, demo.rewards, color="0.5", lw=1)
    for cfg, style, label in ((config, dict(colors="k", lw=5), "config"),
                              (fit.config, dict(colors="r", lw=2, linestyles="--"), "fit")):
        chain = segment(demo, cfg, method="exact")
        for s in chain.segments:
            level = demo.rewards[s.start:s.end].mean()
            bx.hlines(level, years[s.start], years[s.end - 1], **style,
                      label=f"{label}: starts {[int(years[g.start]) for g in chain.segments]}"
                      if s.start == 0 else None)
    bx.set_xlabel("year")
    bx.set_ylabel("flow")
    bx.set_title("exact MAP segmentations")
    bx.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"sigma2_v {fit.values['sigma2_v']:.1f} (log sd {fit.log_sd['sigma2_v']:.3f}), "
          f"beta_v {fit.values['beta_v']:.4g} (log sd {fit.log_sd['beta_v']:.3g}), "
          f"at bound {fit.at_bound}; log evidence {fit.log_evidence:.3f} vs "
          f"{fit.start_log_evidence:.3f}; wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "nile_evidence.png")
