"""CST on one teleoperated corridor demonstration: the six skills of Table 1 (slow)."""

from __future__ import annotations

import pytest

from cst_bayes.domains.corridor.config import corridor_config
from cst_bayes.domains.corridor.demos import record_demonstrations
from cst_bayes.domains.corridor.experiment import EXPECTED, MIN_SKILL_STEPS, skill_letters


def test_config_has_the_six_abstractions_and_the_paper_settings() -> None:
    config = corridor_config()
    names = [a["name"] for a in config.abstractions]
    assert sorted(names) == sorted({*EXPECTED, "hand-orange", "hand-yellow"})
    assert config.motor_column == "motor_mode"
    opts = config.model_options
    assert (config.expected_length, config.max_particles, config.resample_to) == (50, 120, 60)
    assert opts["sigma2_v"] == 64.0 and opts["beta_v"] == 1e-5
    assert config.merge_settings.order == 5
    assert config.merge_settings.model_options["sigma2_v"] == 90.0**2


@pytest.mark.slow
def test_one_demonstration_segments_into_a_to_f() -> None:
    from cst_bayes.segmentation.pipeline import segment

    # seed 0's demo1 (demo0 is the one of its 11 usable runs whose drive to the panel splits
    # in two: 10 of 11 segment into a-f, see docs/corridor.md)
    rec = record_demonstrations(2, seed=0)[1]
    assert rec.usable
    config = corridor_config()
    demo = config.demonstration(rec.frame, rec.name)
    chain = segment(demo, config, with_merge=False)
    kept = [s for s in chain.segments if s.end - s.start >= MIN_SKILL_STEPS]
    assert skill_letters([s.abstraction for s in kept]) == list("abcdef")
    # each skill covers the operator's phase it is named for
    phase = rec.frame["phase"].to_numpy()
    expect = ["drive_door", "push_door", "drive_wall", "turn", "drive_panel", "press_panel"]
    for seg, name in zip(kept, expect, strict=True):
        share = (phase[seg.start:seg.end] == name).mean()
        assert share > 0.8, (seg, name, share)
