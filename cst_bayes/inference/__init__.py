"""Inference over segmentations: pure functions of arrays (``SegmentationData``) only."""
