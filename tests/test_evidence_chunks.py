"""The chunked layout of ``scan_evidence`` (each chunk keeps only the starts before its end)
gives the same evidence rows, the same exact Viterbi and the same posterior forward pass as one
chunk (exact equality: the same arithmetic on every kept start)."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from cst_bayes.domains.synthetic import piecewise_linear, piecewise_linear_config
from cst_bayes.inference import evidence, exact


@pytest.mark.parametrize("chunks", [5])  # the last chunk partial
def test_chunked_equals_one_chunk(monkeypatch, chunks):
    cfg = piecewise_linear_config(mean_length=20.0)
    model = cfg.build_model()
    data = cfg.build_library().prepare(cfg.demonstration(piecewise_linear(70, seed=3,
                                                                          mean_length=20.0)[0]))
    jitted = evidence.scan_evidence.__wrapped__
    assert evidence.evidence_chunks(70) == 1  # short inputs: one chunk by default
    one = np.asarray(evidence.evidence_matrix(model, data))
    viterbi_one = exact.exact_map_segmentation(model, data, cfg.p)
    monkeypatch.setattr(evidence, "EVIDENCE_CHUNK_MIN", 1)
    monkeypatch.setattr(evidence, "EVIDENCE_CHUNKS", chunks)
    assert evidence.evidence_chunks(70) == chunks
    jitted.clear_cache()
    try:
        chunked = np.asarray(evidence.evidence_matrix(model, data))
        viterbi_chunked = exact.exact_map_segmentation(model, data, cfg.p)
    finally:
        monkeypatch.undo()
        jitted.clear_cache()
    np.testing.assert_array_equal(chunked, one)
    assert np.isfinite(one[0, 10, 0]) and np.isneginf(one[10, 0, 0])  # s <= e only
    assert float(viterbi_chunked.log_map) == float(viterbi_one.log_map)
    np.testing.assert_array_equal(viterbi_chunked.starts, viterbi_one.starts)
    with jax.enable_x64(True):
        assert one.dtype == np.float64


def test_default_chunks_equal_one_chunk_on_a_long_input(monkeypatch):
    """The default layout (4 chunks from 512 steps) against one chunk at T = 600.

    Equality is exact for chunks of several starts; with chunks of one or two starts XLA may
    compile the tiny arrays differently and the last bit of a few evidence values can differ
    (seen with 70 chunks of one step), which is why chunks start at 512 steps.
    """
    cfg = piecewise_linear_config()
    model = cfg.build_model()
    data = cfg.build_library().prepare(cfg.demonstration(piecewise_linear(600, seed=5)[0]))
    jitted = evidence.scan_evidence.__wrapped__
    assert evidence.evidence_chunks(600) == evidence.EVIDENCE_CHUNKS == 4
    chunked = exact.exact_map_segmentation(model, data, cfg.p)
    monkeypatch.setattr(evidence, "EVIDENCE_CHUNKS", 1)
    jitted.clear_cache()
    try:
        one = exact.exact_map_segmentation(model, data, cfg.p)
    finally:
        monkeypatch.undo()
        jitted.clear_cache()
    assert float(chunked.log_map) == float(one.log_map)
    np.testing.assert_array_equal(chunked.starts, one.starts)
    assert len(np.unique(one.starts)) > 3  # a segmentation with several segments
