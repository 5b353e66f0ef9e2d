"""The configuration schema: every key the parser accepts is declared, and described."""

import dataclasses

import pytest

from cst_bayes import ConfigError, CSTConfig, MergeConfig, load_abstraction, load_model, plugins
from cst_bayes.config import ENGINE_KEYS, config_keys
from cst_bayes.schema import REQUIRED

BUILT_IN_MODELS = ("bayes_linear", "mniw")
BUILT_IN_ABSTRACTIONS = ("fourier", "polynomial", "constant")


def test_every_key_has_a_type_a_default_and_a_description():
    keys = config_keys()
    built_in = [k for k in keys if k.owner == "engine"
                or k.owner.split()[-1] in BUILT_IN_MODELS + BUILT_IN_ABSTRACTIONS]
    assert len(built_in) > 30
    missing = [(k.table, k.name, k.owner) for k in built_in
               if not (k.type and k.default and k.description.strip())]
    assert missing == []
    assert {k.table for k in keys} == {"cst", "columns", "abstraction", "merge"}


def test_keys_are_unique_per_owner():
    seen = [(k.table, k.name, k.owner) for k in config_keys()]
    assert len(seen) == len(set(seen))


@pytest.mark.parametrize("name", BUILT_IN_MODELS)
def test_a_model_documents_exactly_the_keys_it_accepts(name):
    cls = load_model(name)
    assert sorted(o.name for o in cls.documented()) == sorted(cls.OPTIONS)


@pytest.mark.parametrize("name", BUILT_IN_ABSTRACTIONS)
def test_an_abstraction_documents_exactly_the_keys_it_accepts(name):
    cls = load_abstraction(name)
    assert sorted(o.name for o in cls.documented()) == sorted(cls.option_names())


def test_the_engine_declares_exactly_the_fields_it_parses():
    """Every field of CSTConfig / MergeConfig that a TOML key sets is declared (and nothing
    else): a field added without a declaration fails here."""
    cst = {k.name for k in ENGINE_KEYS if k.table == "cst"}
    fields = {f.name for f in dataclasses.fields(CSTConfig)}
    # the fields that are not [cst] keys: the tables and the plugin options
    others = {"model_options", "reward_column", "motor_column", "action_columns",
              "abstractions", "merge"}
    assert cst == fields - others
    merge = {k.name for k in ENGINE_KEYS if k.table == "merge"}
    assert merge == {f.name for f in dataclasses.fields(MergeConfig)} - {"model_options"}
    columns = {k.name for k in ENGINE_KEYS if k.table == "columns"}
    assert columns == {"reward", "motor", "actions"}


def test_a_config_with_every_engine_key_parses_and_an_undeclared_key_is_rejected():
    table = {
        "cst": {"expected_length": 50.0, "max_particles": 40, "resample_to": 20,
                "model": "bayes_linear", "resampler": "systematic", "seed": 3,
                "gamma": 0.0, "delta": 1e-3, "sigma2_v": 2.0, "beta_v": 1.0},
        "columns": {"reward": "y", "motor": "m", "actions": ["a"]},
        "abstraction": [{"name": "x", "columns": ["x"], "basis": "fourier", "order": 2,
                         "ranges": [[0.0, 1.0]], "clip": True, "motor": "m0"}],
        "merge": {"order": 3, "alignment_variance": 0.1, "wait_tolerance": 0.01,
                  "excise_waits": False, "overlap": "none", "policy_order": 2,
                  "policy_folds": 3, "sigma2_v": 4.0, "beta_v": 1.0},
    }
    declared = {(k.table, k.name) for k in config_keys()}
    # a model's options are keys of [merge] too (the merge model's)
    declared |= {("merge", k.name) for k in config_keys() if k.owner.startswith("model ")}
    used = {(t, key) for t, body in table.items() if t != "abstraction" for key in body}
    used |= {("abstraction", key) for key in table["abstraction"][0]}
    assert used <= declared
    config = CSTConfig.from_dict(table)
    assert config.to_dict()["merge"]["policy_folds"] == 3
    for bad in ({"cst": {**table["cst"], "gama": 0.0}},
                {"columns": {"rewards": "y"}},
                {"merge": {"orders": 3}}):
        with pytest.raises(ConfigError, match="unknown key"):
            CSTConfig.from_dict({**table, **bad})


def test_required_keys_are_marked_required():
    req = {(k.table, k.name) for k in ENGINE_KEYS if k.default == REQUIRED}
    assert req == {("abstraction", "name"), ("abstraction", "columns"),
                   ("abstraction", "basis")}


def test_third_party_plugins_appear_with_their_options():
    names = {k.owner for k in config_keys()}
    for name in plugins.names(plugins.MODELS):
        cls = load_model(name)
        if cls.documented():
            assert f"model {name}" in names
