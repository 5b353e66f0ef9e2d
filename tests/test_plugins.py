"""Entry-point plugins: built-ins are found like third-party ones; unknown names list all."""

import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from scipy.stats import multivariate_normal

from cst_bayes import CSTConfig, PluginError, load_abstraction, load_model
from cst_bayes.plugins import ABSTRACTION_GROUP, MODEL_GROUP, installed

PLUGIN_DIR = Path(__file__).parent / "plugins"


@pytest.fixture
def thirdparty(monkeypatch):
    """Put the third-party package (with its dist-info entry points) on sys.path."""
    monkeypatch.syspath_prepend(str(PLUGIN_DIR))
    yield
    sys.modules.pop("cst_thirdparty", None)


def test_builtins_register_through_entry_points():
    assert {"fourier", "polynomial", "constant"} <= set(installed(ABSTRACTION_GROUP))
    assert "bayes_linear" in installed(MODEL_GROUP)
    assert load_model("bayes_linear").__name__ == "BayesLinear"


def test_engine_never_imports_plugin_modules_by_name():
    """No engine module names ``models.`` or ``abstractions.`` in an import statement."""
    root = Path(__file__).parents[1] / "cst_bayes"
    offenders = []
    for path in root.rglob("*.py"):
        for line in path.read_text().splitlines():
            s = line.strip()
            if s.startswith(("import models", "from models", "import abstractions",
                             "from abstractions")):
                offenders.append(f"{path.relative_to(root)}: {s}")
    assert offenders == []


@pytest.mark.parametrize("loader,name,group", [(load_model, "bayes_lin", "models"),
                                               (load_abstraction, "fourir", "abstractions")])
def test_unknown_name_lists_installed(loader, name, group):
    with pytest.raises(PluginError, match=f"unknown .*{name}.*installed {group}: .*"):
        loader(name)


def test_unknown_basis_in_config_is_a_plugin_error():
    cfg = CSTConfig(abstractions=({"name": "a", "columns": ["x"], "basis": "wavelet"},))
    with pytest.raises(PluginError, match="wavelet.*fourier"):
        cfg.build_library()


def test_thirdparty_plugins_are_found(thirdparty):
    assert "radial" in installed(ABSTRACTION_GROUP)
    radial = load_abstraction("radial")("bumps", ["x"], centres=[0.0, 1.0])
    assert radial.features(jnp.zeros((4, 1))).shape == (4, 3)
    model = load_model("known_noise_regression")(s2=0.5, t2=4.0)
    phi = np.random.default_rng(0).normal(size=(6, 2))
    y = np.random.default_rng(1).normal(size=6)
    ref = multivariate_normal(np.zeros(6), 0.5 * np.eye(6) + 4.0 * phi @ phi.T).logpdf(y)
    assert float(model.log_evidence(model.stats_of(phi, y), 6)) == pytest.approx(ref, rel=1e-9)


def test_thirdparty_plugins_used_by_name_from_a_config_file(thirdparty, tmp_path):
    """End to end: TOML names the third-party basis and model; features and evidence flow."""
    toml = tmp_path / "cfg.toml"
    toml.write_text(
        '[cst]\nmodel = "known_noise_regression"\ns2 = 0.25\nt2 = 25.0\nexpected_length = 20\n'
        'max_particles = 30\nresample_to = 15\n'
        '[columns]\nreward = "signal"\n'
        '[[abstraction]]\nname = "bumps"\ncolumns = ["x"]\nbasis = "radial"\n'
        'centres = [0.0, 0.5, 1.0]\nwidth = 0.3\n'
    )
    cfg = CSTConfig.from_toml(toml)
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 1, 40)
    signal = np.where(np.arange(40) < 20, 2.0, -2.0) + 0.5 * rng.normal(size=40)
    demo = cfg.demonstration(pd.DataFrame({"x": x, "signal": signal}))
    library, model = cfg.build_library(), cfg.build_model()
    assert type(model).__name__ == "KnownNoiseRegression"
    data = library.prepare(demo)
    assert data.phi.shape == (40, 1, 4)
    from cst_bayes import segment

    chain = segment(demo, cfg, method="exact")
    assert chain.abstractions[0] == "bumps"
    assert any(abs(c - 20) <= 2 for c in chain.changepoints)


def test_thirdparty_model_options_validated(thirdparty):
    with pytest.raises(Exception, match="s3"):
        CSTConfig(model="known_noise_regression", model_options={"s3": 1.0})
