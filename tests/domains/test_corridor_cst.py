"""CST on one teleoperated corridor demonstration: the six skills of Table 1 (slow)."""

from __future__ import annotations

import numpy as np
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


def test_the_standstill_while_the_door_swings_is_idle_and_driving_is_not() -> None:
    """The operator stands while the door swings clear (the door's marker moves, so the
    engine's state-stillness rule misses it): every commanded action there is zero, so the
    corridor's idle rule makes it a wait skill; no stretch of driving or pushing is idle."""
    from cst_bayes.domains.corridor.experiment import is_idle
    from cst_bayes.domains.corridor.sim import ACTION_COLUMNS

    rec = record_demonstrations(4, seed=2)[3]  # seed 2's demo3: it segmented as b, idle, c
    frame = rec.frame
    acts = frame[list(ACTION_COLUMNS)].to_numpy(float)
    phase = frame["phase"].to_numpy()
    after_push = int(np.flatnonzero(phase == "push_door")[-1]) + 1
    v = frame["act_v"].to_numpy()
    moving = after_push + int(np.flatnonzero(np.abs(v[after_push:]) > 0)[0])
    assert moving - after_push >= 8  # a standstill of at least 1 s
    assert is_idle(acts[after_push:moving])
    for name in ("drive_door", "push_door", "turn", "drive_panel", "press_panel"):
        idx = np.flatnonzero(phase == name)
        assert not is_idle(acts[idx[0]:idx[-1] + 1]), name
