"""CSTConfig: the TOML schema, its validation (a typo is never ignored) and its round trip."""

import pytest

from cst_bayes import ConfigError, CSTConfig, PluginError

GOOD = """
[cst]
expected_length = 150
max_particles = 120
resample_to = 60
gamma = 1.0
delta = 1e-4
sigma2_v = 3600.0
beta_v = 1e-6
[columns]
reward = "reward"
motor = "motor_mode"
[[abstraction]]
name = "torso-button"
columns = ["button_dist", "button_angle"]
basis = "fourier"
order = 1
ranges = [[0.0, 400.0], [-3.1416, 3.1416]]
motor = "torso"
[merge]
order = 5
sigma2_v = 250000.0
beta_v = 1e-6
"""


def write(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


def test_issue_schema_parses(tmp_path):
    cfg = CSTConfig.from_toml(write(tmp_path, GOOD))
    assert (cfg.expected_length, cfg.max_particles, cfg.resample_to) == (150, 120, 60)
    assert cfg.motor_column == "motor_mode" and cfg.p == pytest.approx(1 / 150)
    model = cfg.build_model()
    assert (model.u, model.v, model.delta) == pytest.approx((3.6e-3, 1e-6, 1e-4))
    lib = cfg.build_library()
    assert lib.names == ("torso-button",) and lib[0].motor == "torso"
    merge_lib = cfg.build_merge_library()
    assert merge_lib[0].num_features == 36
    mm = cfg.build_merge_model()
    assert mm.u == pytest.approx(0.25) and mm.gamma == 1.0


def test_toml_round_trip(tmp_path):
    cfg = CSTConfig.from_toml(write(tmp_path, GOOD))
    again = CSTConfig.from_toml(write(tmp_path, cfg.to_toml()))
    assert again == cfg


@pytest.mark.parametrize(
    "old,new,exc,match",
    [("max_particles = 120", "max_partcles = 120", ConfigError, "max_partcles"),
     ("resample_to = 60", "resample_to = 130", ConfigError, "resample_to .* must be < max_part"),
     ("delta = 1e-4", "delta = -1.0", ConfigError, "delta"),
     ("gamma = 1.0", "gamma = 2.0", ConfigError, "gamma"),
     ("beta_v = 1e-6\n[columns]", "beta_v = 1e-6\nu = 1.0\nv = 1.0\n[columns]", ConfigError,
      "not both"),
     ("expected_length = 150", "expected_length = 0.5", ConfigError, "expected_length"),
     ('reward = "reward"', 'rewards = "reward"', ConfigError, "rewards"),
     ("[merge]", "[merg]", ConfigError, "merg"),
     ("order = 5", "order = -5", ConfigError, "order"),
     ('basis = "fourier"', 'basis = "fourir"', PluginError, "fourir"),
     ("order = 1\n", "order = 1\nordr = 2\n", ConfigError, "ordr")],
)
def test_bad_configs_name_the_key(tmp_path, old, new, exc, match):
    assert old in GOOD
    with pytest.raises(exc, match=match):
        cfg = CSTConfig.from_toml(write(tmp_path, GOOD.replace(old, new, 1)))
        cfg.build_library()


def test_malformed_and_missing_files(tmp_path):
    with pytest.raises(ConfigError, match="malformed TOML"):
        CSTConfig.from_toml(write(tmp_path, "[cst\nx = "))
    with pytest.raises(ConfigError, match="does not exist"):
        CSTConfig.from_toml(tmp_path / "nope.toml")


def test_python_construction_matches_toml(tmp_path):
    cfg = CSTConfig.from_toml(write(tmp_path, GOOD))
    same = CSTConfig(
        expected_length=150, max_particles=120, resample_to=60,
        model_options={"gamma": 1.0, "delta": 1e-4, "sigma2_v": 3600.0, "beta_v": 1e-6},
        motor_column="motor_mode", abstractions=cfg.abstractions, merge=cfg.merge,
    )
    assert same == cfg
    with pytest.raises(ConfigError, match="resample_to"):
        cfg.replace(resample_to=500)


def test_actions_and_policy_keys(tmp_path):
    text = GOOD.replace('motor = "motor_mode"', 'motor = "motor_mode"\nactions = ["v", "w"]')
    text = text.replace("order = 5", "order = 5\npolicy_order = 3\npolicy_folds = 5")
    cfg = CSTConfig.from_toml(write(tmp_path, text))
    assert cfg.action_columns == ("v", "w")
    assert (cfg.merge.policy_order, cfg.merge.policy_folds) == (3, 5)
    assert CSTConfig.from_toml(write(tmp_path, cfg.to_toml())) == cfg
    with pytest.raises(ConfigError, match="policy_folds"):
        CSTConfig.from_toml(write(tmp_path, text.replace("policy_folds = 5", "policy_folds = 1")))
    with pytest.raises(ConfigError, match="actions"):
        CSTConfig(action_columns="v")
