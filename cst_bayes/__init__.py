"""cst_bayes: Constructing Skill Trees (Konidaris et al., IJRR 2012) in JAX.

The public API is re-exported here; nothing is defined in this module.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)  # the statistics need float64

from cst_bayes.abstraction import Abstraction, AbstractionLibrary, SegmentationData  # noqa: E402
from cst_bayes.chain import Segment, SkillChain  # noqa: E402
from cst_bayes.config import CSTConfig, MergeConfig  # noqa: E402
from cst_bayes.demonstration import Demonstration  # noqa: E402
from cst_bayes.errors import ConfigError, CSTError, DemonstrationError, PluginError  # noqa: E402
from cst_bayes.inference.score import segmentation_log_map  # noqa: E402
from cst_bayes.plugins import load_abstraction, load_model  # noqa: E402
from cst_bayes.posterior import SegmentationPosterior  # noqa: E402
from cst_bayes.priors import noise_prior, truncated_returns  # noqa: E402
from cst_bayes.segment_model import SegmentModel  # noqa: E402
from cst_bayes.segmentation import segment, segment_demo, segment_many  # noqa: E402
from cst_bayes.skill import Skill  # noqa: E402
from cst_bayes.tree import SkillForest, SkillTree, build_tree, merge_chain  # noqa: E402

__all__ = [
    "Abstraction", "AbstractionLibrary", "SegmentationData", "Segment", "SkillChain",
    "CSTConfig", "MergeConfig", "Demonstration", "CSTError", "ConfigError", "DemonstrationError",
    "PluginError", "segmentation_log_map", "load_abstraction", "load_model", "noise_prior",
    "truncated_returns", "SegmentModel", "segment", "segment_demo", "segment_many",
    "SegmentationPosterior", "Skill", "SkillForest", "SkillTree", "build_tree", "merge_chain",
]
