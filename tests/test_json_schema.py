"""The JSON schemas of the outputs (``cst_bayes/schemas/``) against real outputs.

Every document here is written by the library itself: chains from ``segment`` (online and
exact, with and without merge statistics, with and without statistics at all), a forest from
``build_tree`` with merge decisions, an excised wait segment and fitted skills, and the files of
``cst-bayes segment --out`` and ``cst-bayes tree --out``. Each schema must also reject a document
with one misspelled key, so that ``additionalProperties: false`` is known to bite.
"""

from __future__ import annotations

import copy
import json
from importlib.resources import files

import jsonschema
import numpy as np
import pandas as pd
import pytest

from cst_bayes import CSTConfig, MergeConfig, SkillChain, build_tree, cli, segment


def _schema(name: str) -> dict:
    return json.loads(files("cst_bayes").joinpath(f"schemas/{name}.schema.json").read_text())


def _validator(name: str) -> jsonschema.Draft202012Validator:
    schema = _schema(name)
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _walk(first: str, T_first: int, hold: int, seed: int) -> pd.DataFrame:
    """51 steps: along ``first`` (``x`` or ``y``) from 0 to 1 in ``T_first`` steps, ``hold``
    steps standing still, then along the other column from 0 to 1; -1 reward a step, 2 mm of
    position noise on ``x``."""
    rng = np.random.default_rng(seed)
    rest = 51 - T_first - hold
    a = np.r_[np.linspace(0, 1, T_first), np.ones(hold + rest)]
    b = np.r_[np.zeros(T_first + hold), np.linspace(0, 1, rest)]
    x, y = (a, b) if first == "x" else (b, a)
    return pd.DataFrame({"x": x + 0.002 * rng.standard_normal(51), "y": y, "vx": np.gradient(x),
                         "vy": np.gradient(y), "reward": -1.0})


@pytest.fixture(scope="module")
def walk():
    """A config with two linear abstractions and a [merge] table; a demonstration that walks
    along ``x`` then up ``y``, one that stands still 12 steps in between (a wait skill, excised)
    and one that walks up first (its final skill has another abstraction: a second tree)."""
    config = CSTConfig(
        expected_length=40.0, max_particles=20, resample_to=10,
        model_options={"delta": 1e-4, "gamma": 1.0, "sigma2_v": 0.01, "beta_v": 1.0},
        abstractions=(
            {"name": "along", "columns": ["x"], "basis": "polynomial", "order": 1,
             "ranges": [[-0.1, 1.1]]},
            {"name": "up", "columns": ["y"], "basis": "polynomial", "order": 1,
             "ranges": [[-0.1, 1.1]]}),
        merge=MergeConfig(order=3, model_options={"delta": 1e-4, "sigma2_v": 0.01,
                                                  "beta_v": 10.0}, wait_tolerance=0.05))
    return config, [config.demonstration(_walk(*spec), name) for name, spec in
                    (("plain", ("x", 32, 0, 0)), ("waits", ("x", 20, 12, 1)),
                     ("reverse", ("y", 25, 0, 2)))]


@pytest.fixture(scope="module")
def forest(walk):
    config, demos = walk
    return build_tree(demos, config, method="exact", actions=["vx", "vy"])


@pytest.mark.parametrize("method", ["online", "exact"])
@pytest.mark.parametrize("with_merge", [True, False])
def test_chain_from_segment_is_valid(walk, method, with_merge):
    config, (plain, _, _) = walk
    chain = segment(plain, config, method=method, with_merge=with_merge)
    doc = json.loads(chain.to_json())
    _validator("chain").validate(doc)
    assert doc["method"] == method and doc["config"]["merge"]["order"] == 3
    assert all((s["merge_stats"] is not None) == with_merge for s in doc["segments"])
    assert all(s["stats"]["type"] == "BayesLinearStats" for s in doc["segments"])
    _validator("chain").validate(json.loads(chain.to_json(with_stats=False)))


def test_chain_without_config_or_demo_is_valid():
    """A chain built from labels carries no configuration, no name and no statistics."""
    doc = json.loads(SkillChain.from_labels([0, 5], ["a", "b"], 9).to_json())
    assert doc["config"] is None and doc["demo"] is None
    assert [s["stats"] for s in doc["segments"]] == [None, None]
    _validator("chain").validate(doc)


def test_forest_from_build_tree_is_valid(forest):
    doc = json.loads(forest.to_json())
    assert len(doc["trees"]) == 2 and doc["excised_waits"] and doc["skills"]
    hypotheses = [h for d in doc["decisions"] for h in d["hypotheses"]]
    assert {h["log_prob"] is None for h in hypotheses} == {True, False}  # abstraction differs
    assert {d["chosen"] is None for d in doc["decisions"]} == {True, False}
    assert {s["policy_lambda"] is None for s in doc["skills"].values()} == {False}
    _validator("forest").validate(doc)
    _validator("forest").validate(json.loads(forest.to_json(with_stats=False)))


def test_cli_out_files_are_valid(walk, tmp_path, capsys):
    config, demos = walk
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(config.to_toml())
    paths = []
    for demo in demos:
        paths.append(tmp_path / f"{demo.name}.csv")
        demo.frame.to_csv(paths[-1], index=False)
    chain_out, tree_out = tmp_path / "chain.json", tmp_path / "tree.json"
    assert cli.main(["segment", str(paths[0]), "--config", str(cfg), "--method", "exact",
                     "--out", str(chain_out), "--quiet"]) == 0
    assert cli.main(["tree", *map(str, paths), "--config", str(cfg), "--method", "exact",
                     "--actions", "vx,vy", "--out", str(tree_out), "--quiet"]) == 0
    assert capsys.readouterr() == ("", "")
    _validator("chain").validate(json.loads(chain_out.read_text()))
    tree = json.loads(tree_out.read_text())
    _validator("forest").validate(tree)
    assert tree["excised_waits"] and tree["decisions"]


def _misspell(doc: dict, path: tuple, key: str, wrong: str) -> dict:
    doc = copy.deepcopy(doc)
    node = doc
    for step in path:
        node = node[step]
    node[wrong] = node.pop(key)
    return doc


@pytest.mark.parametrize("path, key, wrong", [
    ((), "segments", "segmnets"),
    (("segments", 0), "abstraction", "abstration"),
    (("config", "columns"), "reward", "rewards"),
    (("segments", 0, "stats"), "fields", "field"),
])
def test_chain_schema_rejects_a_misspelled_key(walk, path, key, wrong):
    config, (plain, _, _) = walk
    doc = json.loads(segment(plain, config, method="exact").to_json())
    with pytest.raises(jsonschema.ValidationError, match=wrong):
        _validator("chain").validate(_misspell(doc, path, key, wrong))


@pytest.mark.parametrize("path, key, wrong", [
    ((), "excised_waits", "excised_wait"),
    (("trees", 0, "skills", 0), "children", "childs"),
    (("decisions", 0, "hypotheses", 0), "eligible", "elligible"),
    (("skills", "0"), "num_inside", "n_inside"),
])
def test_forest_schema_rejects_a_misspelled_key(forest, path, key, wrong):
    doc = json.loads(forest.to_json(with_stats=False))
    with pytest.raises(jsonschema.ValidationError, match=wrong):
        _validator("forest").validate(_misspell(doc, path, key, wrong))


def _described(node, where: str) -> list[str]:
    """Paths of the properties (and ``$defs``) that have no description."""
    missing = []
    if isinstance(node, dict):
        for name, sub in node.get("properties", {}).items():
            if not sub.get("description"):
                missing.append(f"{where}/properties/{name}")
        for name, sub in node.get("$defs", {}).items():
            if not sub.get("description"):
                missing.append(f"{where}/$defs/{name}")
        for key, sub in node.items():
            missing += _described(sub, f"{where}/{key}")
    elif isinstance(node, list):
        for i, sub in enumerate(node):
            missing += _described(sub, f"{where}/{i}")
    return missing


@pytest.mark.parametrize("name", ["chain", "forest"])
def test_every_property_is_described(name):
    schema = _schema(name)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert _described(schema, name) == []


def test_shared_definitions_are_the_same_in_both_files():
    chain, forest = _schema("chain")["$defs"], _schema("forest")["$defs"]
    shared = sorted(set(chain) & set(forest))
    assert shared == ["config", "numbers", "stats"]
    assert all(chain[k] == forest[k] for k in shared)
