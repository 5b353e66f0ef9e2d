"""Paper Section 8: a small sigma2_v makes segmentation brittle (more segments), a huge one
prefers a single constant-ish model that treats the data as noise."""

from cst_bayes.domains.synthetic import point_robot, point_robot_config
from cst_bayes.inference import exact
from cst_bayes.inference.result import decode


def test_segment_count_moves_with_sigma2_v():
    frame, truth = point_robot(0)
    counts = []
    # beta_v = 20: an informative prior, so sigma2_v matters (with beta_v -> 0 it barely does)
    for sigma2_v in (1e-2, 1e-1, 10.0, 1e6):
        cfg = point_robot_config(sigma2_v=sigma2_v, beta_v=20.0)
        data = cfg.build_library().prepare(cfg.demonstration(frame))
        counts.append(len(decode(exact.exact_map_segmentation(cfg.build_model(), data, cfg.p))))
    assert counts == sorted(counts, reverse=True), counts
    assert counts[0] > len(truth) and counts[1] == len(truth) and counts[-1] == 1, counts
