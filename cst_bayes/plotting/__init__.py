"""Figures: free functions over the result types (chains, forests, posteriors).

matplotlib is imported inside each function, so importing this package is cheap.
"""

from cst_bayes.plotting.chain import CHANGEPOINT_STYLE, abstraction_colors, plot_chain
from cst_bayes.plotting.posterior import plot_num_segments, plot_posterior
from cst_bayes.plotting.tree import plot_forest, skill_colors, tree_layout

__all__ = ["CHANGEPOINT_STYLE", "abstraction_colors", "plot_chain", "plot_forest",
           "plot_num_segments", "plot_posterior", "skill_colors", "tree_layout"]
