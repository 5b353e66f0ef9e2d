"""cst_bayes: Constructing Skill Trees (Konidaris et al., IJRR 2012) in JAX.

The public API, re-exported lazily: ``import cst_bayes`` loads nothing heavy and changes no
global state (JAX's ``jax_enable_x64`` stays as the caller set it; the library scopes float64 to
its own computations, :mod:`cst_bayes.runtime.precision`). A name is imported from its module on
first use, so ``from cst_bayes import segment`` costs what ``segment`` needs and nothing more.
"""

from __future__ import annotations

import importlib as _importlib
import typing as _typing

_EXPORTS = {
    "cst_bayes.abstraction": ("Abstraction", "AbstractionLibrary", "load_abstraction"),
    "cst_bayes.timeseries": ("ChangepointResult", "changepoints"),
    "cst_bayes.estimator": ("ChangepointDetector",),
    "cst_bayes.config": ("CSTConfig", "MergeConfig"),
    "cst_bayes.demonstration": ("Demonstration",),
    "cst_bayes.distributed.api": ("segment_files",),
    "cst_bayes.errors": ("CSTError", "ConfigError", "DemonstrationError", "MissingExtraError",
                         "PluginError", "SegmentationError"),
    "cst_bayes.hyperparameters": ("HyperparameterFit", "fit_hyperparameters"),
    "cst_bayes.inference.data": ("SegmentationData",),
    "cst_bayes.inference.score": ("segmentation_log_map",),
    "cst_bayes.plotting": ("plot_chain", "plot_forest", "plot_posterior"),
    "cst_bayes.priors": ("noise_prior",),
    "cst_bayes.returns": ("truncated_returns",),
    "cst_bayes.segment_model": ("SegmentModel", "load_model"),
    "cst_bayes.segmentation.chain": ("Segment", "SkillChain"),
    "cst_bayes.segmentation.pipeline": ("segment", "segment_many"),
    "cst_bayes.segmentation.posterior": ("SegmentationPosterior", "online_filter"),
    "cst_bayes.trees.build": ("build_tree", "merge_chain"),
    "cst_bayes.trees.forest": ("SkillForest", "SkillTree"),
    "cst_bayes.trees.skill": ("Skill",),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = [
    "ChangepointDetector", "ChangepointResult", "changepoints",
    "Abstraction", "AbstractionLibrary", "CSTConfig", "CSTError", "ConfigError", "Demonstration",
    "DemonstrationError", "HyperparameterFit", "MergeConfig", "MissingExtraError", "PluginError",
    "Segment", "SegmentModel", "SegmentationData", "SegmentationError", "SegmentationPosterior",
    "Skill", "SkillChain", "SkillForest", "SkillTree", "build_tree", "fit_hyperparameters",
    "load_abstraction", "load_model", "merge_chain", "noise_prior", "online_filter", "plot_chain",
    "plot_forest", "plot_posterior", "segment", "segment_files", "segment_many",
    "segmentation_log_map", "truncated_returns",
]


def __getattr__(name: str) -> _typing.Any:
    if name == "__version__":  # from the installed package's metadata
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("cst-bayes")
        except PackageNotFoundError:  # a source tree on sys.path, not installed
            value = "0+unknown"
    else:
        module = _WHERE.get(name)
        if module is None:
            raise AttributeError(f"module 'cst_bayes' has no attribute {name!r}")
        value = getattr(_importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip this hook
    return value


def __dir__() -> list[str]:
    """The public names only (and ``__version__``)."""
    return sorted([*__all__, "__version__"])


if _typing.TYPE_CHECKING:  # for type checkers and IDEs only; nothing is imported at run time
    from cst_bayes.abstraction import Abstraction, AbstractionLibrary, load_abstraction
    from cst_bayes.config import CSTConfig, MergeConfig
    from cst_bayes.demonstration import Demonstration
    from cst_bayes.distributed.api import segment_files
    from cst_bayes.errors import (
        ConfigError,
        CSTError,
        DemonstrationError,
        MissingExtraError,
        PluginError,
        SegmentationError,
    )
    from cst_bayes.estimator import ChangepointDetector
    from cst_bayes.hyperparameters import HyperparameterFit, fit_hyperparameters
    from cst_bayes.inference.data import SegmentationData
    from cst_bayes.inference.score import segmentation_log_map
    from cst_bayes.plotting import plot_chain, plot_forest, plot_posterior
    from cst_bayes.priors import noise_prior
    from cst_bayes.returns import truncated_returns
    from cst_bayes.segment_model import SegmentModel, load_model
    from cst_bayes.segmentation.chain import Segment, SkillChain
    from cst_bayes.segmentation.pipeline import segment, segment_many
    from cst_bayes.segmentation.posterior import SegmentationPosterior, online_filter
    from cst_bayes.timeseries import ChangepointResult, changepoints
    from cst_bayes.trees.build import build_tree, merge_chain
    from cst_bayes.trees.forest import SkillForest, SkillTree
    from cst_bayes.trees.skill import Skill
