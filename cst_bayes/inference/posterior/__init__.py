"""The exact posterior over segmentations: forward-backward, exact sampling, online filtering.

Three modules, one recursion each: :mod:`.forward_backward` (log evidence, marginals, the count
law), :mod:`.sampling` (exact draws) and :mod:`.filtering` (the online filter of the last
changepoint). Their public names are re-exported here.
"""

from cst_bayes.inference.posterior.filtering import (
    ChangepointFilterState,
    FilterOutput,
    filter_init,
    filter_scan,
    filter_step,
)
from cst_bayes.inference.posterior.forward_backward import (
    BackwardPass,
    ForwardPass,
    PosteriorArrays,
    backward,
    default_block_size,
    default_count_window,
    evidence_rows,
    forward,
    posterior_arrays,
    safe_exp,
    transition_log_probs,
    viterbi_from_forward,
)
from cst_bayes.inference.posterior.sampling import SegmentationSamples, sample_segmentations

__all__ = [
    "BackwardPass", "ChangepointFilterState", "FilterOutput", "ForwardPass", "PosteriorArrays",
    "SegmentationSamples", "backward", "default_block_size", "default_count_window",
    "evidence_rows", "filter_init", "filter_scan", "filter_step", "forward", "posterior_arrays",
    "safe_exp", "sample_segmentations", "transition_log_probs", "viterbi_from_forward",
]
