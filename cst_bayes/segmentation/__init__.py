"""Segmentation as a user sees it: ``segment`` a demonstration, get a ``SkillChain``.

``pipeline`` (demonstration -> features -> detector -> chain), ``chain`` (the result types) and
``posterior`` (the exact posterior over segmentations as a result object).
"""

from cst_bayes.segmentation.chain import Segment, SkillChain
from cst_bayes.segmentation.pipeline import segment, segment_many
from cst_bayes.segmentation.posterior import SegmentationPosterior, online_filter

__all__ = ["Segment", "SegmentationPosterior", "SkillChain", "online_filter", "segment",
           "segment_many"]
