"""Entry-point plugins: built-ins are found like third-party ones; unknown names list all."""

import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from scipy.stats import multivariate_normal

from cst_bayes import CSTConfig, PluginError, load_abstraction, load_model, plugins
from cst_bayes.cli import main
from cst_bayes.plugins import ABSTRACTIONS, MODELS, installed

PLUGIN_DIR = Path(__file__).parent / "plugins"


@pytest.fixture
def thirdparty(monkeypatch):
    """Put the third-party package (with its dist-info entry points) on sys.path."""
    monkeypatch.syspath_prepend(str(PLUGIN_DIR))
    yield
    for name in ("cst_thirdparty", "cst_thirdparty.commands"):
        sys.modules.pop(name, None)


def test_builtins_register_through_entry_points():
    assert {"fourier", "polynomial", "constant"} <= set(installed(ABSTRACTIONS))
    assert "bayes_linear" in installed(MODELS)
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
    cfg = CSTConfig(model_options={"gamma": 0.0},
                    abstractions=({"name": "a", "columns": ["x"], "basis": "wavelet"},))
    with pytest.raises(PluginError, match="wavelet.*fourier"):
        cfg.build_library()


def test_thirdparty_plugins_are_found(thirdparty):
    assert "radial" in installed(ABSTRACTIONS)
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


def test_every_extension_point_is_an_entry_point_group():
    assert plugins.GROUPS == ("cst_bayes.models", "cst_bayes.abstractions",
                              "cst_bayes.resamplers", "cst_bayes.overlap_tests",
                              "cst_bayes.commands")
    for group in plugins.GROUPS:
        assert plugins.names(group), f"no built-in entry in {group}"


def test_plugins_module_imports_nothing_from_the_package():
    import ast

    tree = ast.parse((Path(plugins.__file__)).read_text())
    imported = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    imported += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    assert not [m for m in imported if m and m.startswith("cst_bayes")]


def test_thirdparty_plugin_of_every_kind_end_to_end(thirdparty, tmp_path, capfd):
    """One TOML names the third-party abstraction, model, resampler and overlap test;
    ``cst-bayes tree`` runs them all, and the third-party ``describe`` command is a subcommand
    whose import-time banner stays off stdout."""
    import json

    import cst_thirdparty

    rng = np.random.default_rng(5)
    paths = []
    for k in range(2):
        x = np.linspace(0, 1, 60)
        signal = np.where(np.arange(60) < 30, 2.0, -2.0) + 0.3 * rng.normal(size=60)
        path = tmp_path / f"run{k}.csv"
        pd.DataFrame({"x": x, "signal": signal}).to_csv(path, index=False)
        paths.append(str(path))
    toml = tmp_path / "cfg.toml"
    toml.write_text(
        '[cst]\nmodel = "known_noise_regression"\ns2 = 0.09\nt2 = 25.0\nexpected_length = 30\n'
        'max_particles = 6\nresample_to = 3\nresampler = "keep_heaviest"\n'
        '[columns]\nreward = "signal"\n'
        '[[abstraction]]\nname = "bumps"\ncolumns = ["x"]\nbasis = "radial"\n'
        'centres = [0.0, 0.5, 1.0]\nwidth = 0.3\n'
        '[merge]\noverlap = "centroids_near"\ns2 = 0.09\nt2 = 25.0\n'
    )
    before = dict(cst_thirdparty.TRACES)
    out = tmp_path / "tree.json"
    assert main(["tree", *paths, "--config", str(toml), "--out", str(out), "--quiet"]) == 0
    forest = json.loads(out.read_text())
    assert forest["config"]["cst"]["resampler"] == "keep_heaviest"
    assert forest["config"]["merge"]["overlap"] == "centroids_near"
    assert cst_thirdparty.TRACES["keep_heaviest"] > before["keep_heaviest"]  # it was traced
    assert cst_thirdparty.TRACES["centroids_near"] > before["centroids_near"]  # it was asked
    assert forest["decisions"] and all(s["abstraction"] == "bumps"
                                       for t in forest["trees"] for s in t["skills"])
    capfd.readouterr()
    assert main(["describe", "--config", str(toml), "--group", "cst_bayes.resamplers"]) == 0
    printed, _ = capfd.readouterr()
    assert "banner" not in printed
    assert json.loads(printed) == {"abstractions": ["bumps"],
                                   "installed": ["keep_heaviest", "stratified_optimal",
                                                 "systematic"]}
    assert main(["describe", "--config", str(toml), "--group", "nope"]) == 2
    _, err = capfd.readouterr()
    assert err.strip().startswith("cst-bayes: error: --group must be one of")
