"""The blocked layout of ``scan_evidence`` (starts in blocks, idle blocks skipped) gives the
same evidence rows and the same exact Viterbi as one block (exact equality: same arithmetic)."""

from __future__ import annotations

import jax
import numpy as np

from cst_bayes.domains.synthetic import piecewise_linear, piecewise_linear_config
from cst_bayes.inference import evidence, exact


def test_blocked_equals_one_block(monkeypatch):
    cfg = piecewise_linear_config(mean_length=20.0)
    model = cfg.build_model()
    data = cfg.build_library().prepare(cfg.demonstration(piecewise_linear(70, seed=3,
                                                                          mean_length=20.0)[0]))
    jitted = evidence.scan_evidence.__wrapped__
    one = np.asarray(evidence.evidence_matrix(model, data))
    viterbi_one = exact.exact_map_segmentation(model, data, cfg.p)
    monkeypatch.setattr(evidence, "EVIDENCE_BLOCK", 16)  # 5 blocks, the last one partial
    jitted.clear_cache()
    try:
        blocked = np.asarray(evidence.evidence_matrix(model, data))
        viterbi_blocked = exact.exact_map_segmentation(model, data, cfg.p)
    finally:
        monkeypatch.undo()
        jitted.clear_cache()
    np.testing.assert_array_equal(blocked, one)
    assert np.isfinite(one[0, 10, 0]) and np.isneginf(one[10, 0, 0])  # s <= e only
    assert float(viterbi_blocked.log_map) == float(viterbi_one.log_map)
    np.testing.assert_array_equal(viterbi_blocked.starts, viterbi_one.starts)
    with jax.enable_x64(True):
        assert one.dtype == np.float64
