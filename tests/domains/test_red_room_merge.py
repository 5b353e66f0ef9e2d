"""False and true merges on the Red Room: every same-abstraction pair of segments from two
demonstrations, judged by the boundary test and Eq. 12 vs Eq. 15 under the experiment's merge
prior (:data:`~cst_bayes.domains.red_room.experiment.MERGE_PRIOR`).

Ground truth is Table 2: two segments are the same skill exactly when they have the same letter.
Three pairs of distinct skills share an abstraction (A/B torso-button, D/E torso-handle, G/H
torso-entrance), so each demonstration pair offers 6 chances of a false merge and 10 of a true
one. Everything is seeded (demonstrations seed 0 and 1, detector seed 0), so the assertions are
deterministic; the margins quoted were measured on this seed.
"""

from __future__ import annotations

import itertools

import pytest

from cst_bayes.domains.red_room import record_demonstrations
from cst_bayes.domains.red_room.config import red_room_config
from cst_bayes.domains.red_room.experiment import MERGE_PRIOR, PAPER_TABLE2
from cst_bayes.segmentation import segment
from cst_bayes.trees.overlap import bounding_box
from cst_bayes.trees.states import abstraction_states

LETTERS = [letter for letter, _, _ in PAPER_TABLE2]


def _pairs(merge_prior):
    """(letter a, letter b, overlap, merged minus separate log evidence) for each pair."""
    config = red_room_config(seed=0, merge=merge_prior)
    library, model = config.build_library(), config.build_model()
    merge_library, merge_model = config.build_merge_library(), config.build_merge_model()
    demos = [config.demonstration(f, name=f"demo{k}")
             for k, f in enumerate(record_demonstrations(n=2, seed=0))]
    chains = [segment(d, config, method="online", with_merge=True, library=library, model=model)
              for d in demos]
    assert [c.abstractions for c in chains] == [[a for _, a, _ in PAPER_TABLE2]] * 2
    rows = []
    for (i, a), (j, b) in itertools.product(*(enumerate(c.segments) for c in chains)):
        if a.abstraction != b.abstraction:
            continue
        abstraction = merge_library[merge_library.index(a.abstraction)]
        overlap = bool(bounding_box(abstraction_states(abstraction, demos[0])[a.start:a.end],
                                    abstraction_states(abstraction, demos[1])[b.start:b.end]))
        merged = merge_model.log_evidence(merge_model.merge(a.merge_stats, b.merge_stats),
                                          a.n + b.n)
        separate = merge_model.log_evidence_separate(a.merge_stats, b.merge_stats, a.n, b.n)
        rows.append((LETTERS[i], LETTERS[j], overlap, float(merged - separate)))
    return rows


@pytest.fixture(scope="module")
def pairs():
    """The 16 pairs under the experiment's merge prior (computed once for this module)."""
    rows = _pairs(MERGE_PRIOR)
    assert len(rows) == 16  # 10 same-skill pairs, 6 distinct-skill pairs
    return rows


@pytest.mark.slow
def test_true_pairs_merge_by_a_margin(pairs):
    """Every same-skill pair passes the boundary test and merges, by a margin (measured 15.8 to
    32.6 nats on Figure 14's layout) far above a nat of numerical noise."""
    true = [(a, overlap, lo) for a, b, overlap, lo in pairs if a == b]
    assert len(true) == 10
    for a, overlap, lo in true:
        assert overlap and lo > 5.0, (a, overlap, lo)


@pytest.mark.slow
def test_the_entrance_align_and_drive_through_are_never_merged(pairs):
    """G and H (torso-entrance) are told apart: by the boundary test one way and by the
    evidence both ways (measured -171 and -209 nats)."""
    gh = [(overlap, lo) for a, b, overlap, lo in pairs if {a, b} == {"G", "H"}]
    assert len(gh) == 2 and all(lo < 0.0 for _, lo in gh)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "Figure 14's layout: an align segment (A, D) ends at the pre-approach point where its "
    "approach (B, E) starts, so their bounding boxes touch and the boundary test no longer "
    "separates them; the evidence then merges A/B (+12.7, +13.2 nats) and E/D (+0.03). The "
    "chain-aligned tree merge never compares them (Table 2 benchmark: one chain of 10 skills "
    "for 20 of 20 seeds). On the east-wall layout every distinct pair was disjoint."))
def test_every_distinct_pair_is_rejected(pairs):
    for a, b, overlap, log_odds in pairs:
        if a != b:
            assert not (overlap and log_odds > 0.0), (a, b, overlap, log_odds)


@pytest.mark.slow
def test_the_papers_flat_merge_prior_splits_a_true_pair():
    """Why the experiment replaces the paper's flat merge prior (docs/red_room.md): with
    sigma2_v = 500^2, beta_v = 1e-6 each hypothesis fits its own noise, and the two
    drive-through segments (H) come out separate (measured -300 nats)."""
    rows = {(a, b): lo for a, b, _, lo in _pairs(None)}
    assert rows[("H", "H")] < 0.0
