"""Built-in bases against direct formulas; the library's validation and motor rule."""

import itertools

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

from cst_bayes import AbstractionLibrary, ConfigError, Demonstration, DemonstrationError
from cst_bayes.abstractions.constant import Constant
from cst_bayes.abstractions.fourier import Fourier
from cst_bayes.abstractions.polynomial import Polynomial


def test_fourier_is_eq5_full_basis(rng):
    ranges = [[0.0, 400.0], [-np.pi, np.pi]]
    f = Fourier("tb", ["d", "a"], order=3, ranges=ranges)
    assert f.num_features == 16
    s = np.stack([rng.uniform(0, 400, 50), rng.uniform(-np.pi, np.pi, 50)], axis=1)
    x = (s - np.array([0.0, -np.pi])) / np.array([400.0, 2 * np.pi])
    ref = np.stack([np.cos(np.pi * x @ np.array(c)) for c in itertools.product(range(4), repeat=2)],
                   axis=1)
    np.testing.assert_allclose(f.features(jnp.asarray(s)), ref, atol=1e-12)


def test_fourier_out_of_range_names_column_value_and_range():
    f = Fourier("tb", ["dist"], order=1, ranges=[[0.0, 10.0]])
    with pytest.raises(DemonstrationError, match=r"'dist'.*12.5.*row 2.*\[0, 10\]"):
        f.check_states(np.array([[1.0], [2.0], [12.5]]))


def test_fourier_clip_accepts_and_clips():
    f = Fourier("tb", ["dist"], order=1, ranges=[[0.0, 10.0]], clip=True)
    f.check_states(np.array([[12.5]]))
    np.testing.assert_allclose(f.features(jnp.array([[12.5], [10.0]])), [[1, -1], [1, -1]])


@pytest.mark.parametrize(
    "kwargs,match",
    [({"order": -1}, "order"), ({"order": 1.5}, "order"), ({"ranges": None}, "ranges"),
     ({"ranges": [[1.0, 0.0]]}, "lo < hi"), ({"ranges": [[0.0, 1.0], [0.0, 1.0]]}, "ranges"),
     ({"clip": "yes"}, "clip")],
)
def test_fourier_bad_options(kwargs, match):
    opts = {"order": 1, "ranges": [[0.0, 1.0]], **kwargs}
    with pytest.raises(ConfigError, match=match):
        Fourier("tb", ["d"], **opts)


def test_polynomial_total_degree_and_order_zero(rng):
    p = Polynomial("p", ["x", "y"], order=2)
    assert p.num_features == 6
    s = rng.normal(size=(5, 2))
    got = np.asarray(p.features(jnp.asarray(s)))
    x, y = s[:, 0], s[:, 1]
    ref = np.stack([np.ones(5), y, x, y**2, x * y, x**2], axis=1)
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    np.testing.assert_allclose(Polynomial("c", ["x"], order=0).features(jnp.asarray(s[:, :1])),
                               np.ones((5, 1)))


def test_constant_basis():
    assert Constant("c").features(jnp.zeros((3, 0))).shape == (3, 1)


def test_with_options_rebuilds_with_new_order():
    f = Fourier("tb", ["d"], order=1, ranges=[[0.0, 1.0]], motor="torso")
    g = f.with_options(order=5)
    assert (g.order, g.num_features, g.motor, g.ranges) == (5, 6, "torso", f.ranges)


def test_from_config_unknown_key_lists_valid():
    with pytest.raises(ConfigError, match=r"'oder'.*valid keys.*order"):
        Fourier.from_config({"name": "a", "columns": ["d"], "oder": 2, "ranges": [[0, 1]]})


def demo():
    frame = pd.DataFrame({"d": [1.0, 2.0, 3.0, 4.0], "e": [0.5, 0.2, 0.1, 0.0],
                          "reward": [-1.0] * 4, "mode": ["torso", "torso", "hand", "hand"]})
    return Demonstration(frame, motor="mode", name="toy")


def test_library_pads_to_largest_m_and_computes_once():
    lib = AbstractionLibrary([
        Fourier("a", ["d"], order=3, ranges=[[0, 5]], motor="torso"),
        Constant("b", [], motor="hand"),
    ])
    phi = np.asarray(lib.features(demo()))
    assert phi.shape == (4, 2, 4)
    np.testing.assert_array_equal(phi[:, 1, 1:], 0.0)
    np.testing.assert_array_equal(phi[:, 1, 0], 1.0)


def test_library_motor_rule_and_forced_changepoints():
    lib = AbstractionLibrary([Constant("t", [], motor="torso"), Constant("h", [], motor="hand"),
                              Constant("any", [])])
    data = lib.prepare(demo())
    np.testing.assert_array_equal(np.asarray(data.allowed),
                                  [[1, 0, 1], [1, 0, 1], [0, 1, 1], [0, 1, 1]])
    np.testing.assert_array_equal(np.asarray(data.forced), [0, 0, 1, 0])


def test_library_rejects_duplicates_missing_columns_and_orphan_modes():
    with pytest.raises(ConfigError, match="duplicated"):
        AbstractionLibrary([Constant("a"), Constant("a")])
    with pytest.raises(ConfigError, match="empty"):
        AbstractionLibrary([])
    lib = AbstractionLibrary([Fourier("a", ["zz"], order=1, ranges=[[0, 1]])])
    with pytest.raises(DemonstrationError, match="'zz'"):
        lib.features(demo())
    lib = AbstractionLibrary([Constant("t", [], motor="torso")])
    with pytest.raises(DemonstrationError, match="row 2.*'hand'"):
        lib.allowed(demo())
