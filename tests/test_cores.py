"""Threads over the cores (:mod:`cst_bayes.runtime.cores`): results never depend on their number."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cst_bayes.domains import synthetic
from cst_bayes.errors import ConfigError
from cst_bayes.runtime import cores
from cst_bayes.segmentation import segment_many
from cst_bayes.trees import build_tree


def test_split_is_contiguous_and_balanced():
    assert cores.split(list(range(7)), 3) == [[0, 1, 2], [3, 4], [5, 6]]
    assert cores.split([1, 2], 5) == [[1], [2]]
    assert cores.split([1, 2, 3], 1) == [[1, 2, 3]]


def test_available_reads_the_env(monkeypatch):
    monkeypatch.setenv(cores.ENV, "3")
    assert cores.available() == 3
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv(cores.ENV, bad)
        with pytest.raises(ConfigError, match=cores.ENV):
            cores.available()
    monkeypatch.delenv(cores.ENV)
    assert cores.available() >= 1


def test_thread_map_keeps_order_errors_and_the_callers_precision():
    assert cores.thread_map(lambda x: x * x, range(6), workers=3) == [0, 1, 4, 9, 16, 25]
    with jax.enable_x64(True):  # per-thread in JAX: the workers must get the caller's
        dtypes = cores.thread_map(lambda x: jnp.asarray(np.float64(x)).dtype, [1, 2], workers=2)
    assert dtypes == [jnp.float64, jnp.float64]

    def boom(x):
        if x == 2:
            raise ValueError("two")
        return x

    with pytest.raises(ValueError, match="two"):
        cores.thread_map(boom, [1, 2, 3], workers=2)


def _chains(monkeypatch, threads: str):
    monkeypatch.setenv(cores.ENV, threads)
    cfg = synthetic.piecewise_linear_config()
    frames = [synthetic.piecewise_linear(300 + 40 * i, seed=i)[0] for i in range(5)]
    return segment_many(frames, cfg, seed=3)


def test_segment_many_is_the_same_in_one_thread_and_in_several(monkeypatch):
    one = _chains(monkeypatch, "1")
    three = _chains(monkeypatch, "3")  # batches of 2, 2 and 1 demonstrations
    assert [c.changepoints for c in one] == [c.changepoints for c in three]
    assert [c.log_map for c in one] == [c.log_map for c in three]
    assert any(len(c.changepoints) > 1 for c in one)
    cfg = synthetic.piecewise_linear_config()  # the argument overrides the environment
    frames = [synthetic.piecewise_linear(300 + 40 * i, seed=i)[0] for i in range(5)]
    two = segment_many(frames, cfg, seed=3, threads=2)
    assert [c.log_map for c in two] == [c.log_map for c in one]


def test_build_tree_is_the_same_in_one_thread_and_in_two(monkeypatch):
    cfg = synthetic.point_robot_config()
    demos = [cfg.demonstration(synthetic.point_robot(s)[0], f"demo{s}") for s in range(3)]
    forests = []
    for threads in ("1", "2"):
        monkeypatch.setenv(cores.ENV, threads)
        forests.append(build_tree(demos, cfg))
    assert forests[0].to_json() == forests[1].to_json()
