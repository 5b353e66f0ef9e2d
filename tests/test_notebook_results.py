"""The facts the tutorial notebooks state, checked through the library.

The notebooks (``notebooks/*.ipynb``) explain and print; they assert nothing. What their text
claims is checked here, with the tolerances the text uses, and the notebooks themselves are
checked to be tutorials with stored outputs: the docs site renders them without executing
them. The Table-1 segmentation that ``corridor.ipynb`` shows is checked by
``tests/domains/test_corridor_cst.py`` and the Table-2 one of ``red_room.ipynb`` by
``tests/domains/test_red_room_experiment.py``.
"""

from __future__ import annotations

import re
from pathlib import Path

import jax.numpy as jnp
import nbformat
import numpy as np
import pandas as pd
import pytest

import cst_bayes

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
ALL = sorted(p.name for p in NOTEBOOKS.glob("*.ipynb"))


def tagged_cells(name: str, *tags: str, **names) -> dict:
    """Run the code cells of notebook ``name`` tagged ``tags`` (in that order) in one
    namespace that starts as ``names``; return the namespace."""
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    namespace = dict(names)
    for tag in tags:
        cells = [c for c in nb.cells if tag in c.metadata.get("tags", ())]
        assert len(cells) == 1, f"{name}: {len(cells)} cells tagged {tag!r}, expected one"
        exec(compile(cells[0].source, f"{name}[{tag}]", "exec"), namespace)
    return namespace


# -- every notebook is a tutorial with stored outputs ------------------------------------------
def test_the_notebooks_are_all_here():
    assert {"your_data.ipynb", "corridor.ipynb", "pinball.ipynb", "red_room.ipynb",
            "reference_validation.ipynb", "skill_trees.ipynb",
            "writing_a_plugin.ipynb"} <= set(ALL)


@pytest.mark.parametrize("name", ALL)
def test_notebook_draws_inline_and_asserts_nothing(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    code = [c.source for c in nb.cells if c.cell_type == "code"]
    assert code[0].startswith("%matplotlib inline"), "first code cell: the inline backend"
    for source in code:
        assert not re.search(r"matplotlib\.use\(|plt\.show\(\)", source), source
        assert not re.search(r"^\s*assert\b", source, re.MULTILINE), source
    assert nb.cells[0].cell_type == "markdown" and nb.cells[0].source.startswith("# ")
    assert sum(c.cell_type == "markdown" for c in nb.cells) >= len(code) // 2


@pytest.mark.parametrize("name", ALL)
def test_notebook_carries_the_outputs_of_one_clean_run(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    rerun = f"store its outputs: .venv/bin/python notebooks/execute.py notebooks/{name}"
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1)), rerun
    outputs = [o for c in code for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"], rerun
    assert any("image/png" in o.get("data", {}) for o in outputs), rerun
    assert nb.metadata.kernelspec.name == "python3"


# -- your_data.ipynb --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def your_data(tmp_path_factory):
    """The notebook's three demonstrations and config, made by its own cells."""
    ns = tagged_cells("your_data.ipynb", "simulator", "config", "demonstrations",
                      np=np, pd=pd, cst_bayes=cst_bayes,
                      workdir=tmp_path_factory.mktemp("your_data"))
    chains = {}
    forest = cst_bayes.build_tree(ns["demos"], ns["config"],
                                  progress=lambda name, chain: chains.__setitem__(name, chain))
    return ns, chains, forest


@pytest.mark.slow
def test_your_data_chains_follow_the_routes(your_data):
    ns, chains, _ = your_data
    for name, (route, *_) in ns["routes"].items():
        assert chains[name].abstractions == list(route), name
    # the segment() call the notebook makes gives the chain build_tree made
    assert cst_bayes.segment(ns["demos"][0], ns["config_path"]).changepoints == [95]


@pytest.mark.slow
def test_your_data_forest_is_one_tree_rooted_at_the_table(your_data):
    _, _, forest = your_data
    assert len(forest.trees) == 1 and len(forest.nodes) == 3
    root = forest.nodes[forest.roots[0]]
    assert root.abstraction == "table"
    assert sorted(s.demo for s in root.segments) == ["fetch1", "fetch2", "recharge"]
    children = {forest.nodes[c].abstraction: forest.nodes[c] for c in root.children}
    assert set(children) == {"shelf", "charger"}
    assert sorted(s.demo for s in children["shelf"].segments) == ["fetch1", "fetch2"]
    assert [s.demo for s in children["charger"].segments] == ["recharge"]


@pytest.mark.slow
def test_your_data_flat_merge_prior_merges_nothing(your_data):
    ns, _, _ = your_data
    config = ns["config"]
    merge = cst_bayes.MergeConfig.from_dict({**config.merge.to_dict(), "beta_v": 1e-4})
    forest = cst_bayes.build_tree(ns["demos"], config.replace(merge=merge))
    assert (len(forest.trees), len(forest.nodes)) == (3, 6)


@pytest.mark.slow
def test_your_data_shelf_skill_initiates_acts_and_values_as_described(your_data):
    ns, _, forest = your_data
    demo = ns["demos"][0]
    shelf = next(s for s in forest.skills.values() if s.abstraction.name == "shelf")
    steps = [0, 30, 60, 90, 120, 150]
    states = demo.states(shelf.abstraction.columns)[steps]
    assert shelf.can_initiate(states).tolist() == [True] * 4 + [False] * 2
    inside = steps[:4]
    demonstrated = demo.frame[["speed", "turn"]].to_numpy()[inside]
    acted = shelf.act(states[:4])
    assert np.abs(acted[:, 0] - demonstrated[:, 0]).max() < 0.5  # speed, cm per step
    assert np.abs(acted[1:, 1] - demonstrated[1:, 1]).max() < 0.05  # turn, rad per step
    # the value is about minus the steps to the changepoint at step 95
    assert np.abs(shelf.value(states[:4]) + (95 - np.array(inside))).max() < 2.0


# -- reference_validation.ipynb ---------------------------------------------------------------
def test_nile_changepoint_is_the_aswan_dam():
    from cst_bayes.models.bayes_linear import BayesLinear

    nile = pd.read_csv(NOTEBOOKS / "data" / "nile.csv", comment="#")
    flow = nile["flow"].to_numpy()
    T = len(flow)
    data = cst_bayes.SegmentationData(jnp.ones((T, 1, 1)), jnp.asarray(flow, float),
                                      jnp.ones((T, 1), bool), jnp.zeros(T, bool),
                                      jnp.ones(T, bool), jnp.zeros(T))
    model = BayesLinear(delta=1e-4, u=150.0**2, v=1.0, gamma=0.0)
    post = cst_bayes.SegmentationPosterior.compute(data, model, p=1 / 50, names=("level",))
    cp = pd.Series(np.asarray(post.changepoint_prob), index=nile["year"].to_numpy())
    assert 1896 <= cp.iloc[1:].idxmax() <= 1900
    assert cp.loc[1895:1901].sum() > 0.5


# -- pinball.ipynb ----------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("start", [0, 1])
def test_stored_pinball_pair_replays_exactly_into_the_hole(start):
    from cst_bayes.domains.pinball import Pinball, load_map

    sim = Pinball(load_map("hard_two_starts"))
    frame = pd.read_csv(NOTEBOOKS / "data" / f"pinball_demo{start}.csv")
    out = sim.rollout(np.asarray(sim.reset(start)), frame["action"].to_numpy())
    assert np.array_equal(np.asarray(out.state)[:-1],
                          frame[["x", "y", "xdot", "ydot"]].to_numpy()[1:])
    assert bool(out.done[-1])
