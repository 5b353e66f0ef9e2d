"""The architecture as tests: no import circles, one public API, an import with no side effects."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import cst_bayes

ROOT = Path(cst_bayes.__file__).parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, modules: set[str]) -> set[str]:
    """Every cst_bayes module ``path`` imports, at any depth (functions, TYPE_CHECKING too)."""
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1]
                                + ([base] if base else []))
            # ``from pkg import sub`` imports the submodule ``pkg.sub`` when there is one
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                     for a in node.names]
        else:
            continue
        out.update(n for n in names if n in modules and n != me)
    return out


def _graph() -> dict[str, set[str]]:
    paths = sorted(ROOT.rglob("*.py"))
    modules = {_module_name(p) for p in paths}
    return {_module_name(p): _imports(p, modules) for p in paths}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_circles_lazy_or_not():
    graph = _graph()
    assert len(graph) > 50  # the walk found the package
    assert _cycles(graph) == []


def test_the_circle_detector_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_engine_modules_never_import_the_package_facade():
    """Modules import from the module that defines a name, never ``from cst_bayes import X``
    (the facade re-exports everything, so that would be a circle through ``__init__``)."""
    graph = _graph()
    offenders = sorted(m for m, deps in graph.items() if "cst_bayes" in deps)
    assert offenders == []


def test_array_layer_never_reads_the_config():
    graph = _graph()
    readers = sorted(m for m, deps in graph.items()
                     if m.startswith("cst_bayes.inference") and "cst_bayes.config" in deps)
    assert readers == []


def test_public_api_resolves_every_name():
    assert sorted(cst_bayes.__all__) == sorted(cst_bayes._WHERE)
    for name in cst_bayes.__all__:
        assert getattr(cst_bayes, name) is not None
    assert set(cst_bayes.__all__) <= set(dir(cst_bayes))


def test_import_has_no_side_effects_and_loads_nothing_heavy():
    """``import cst_bayes`` leaves jax_enable_x64 as it was and imports neither JAX nor
    scikit-learn, numpyro, arviz, pybullet, matplotlib or pandas; nothing on stderr."""
    code = (
        "import sys, json\n"
        "import jax\n"
        "before = bool(jax.config.jax_enable_x64)\n"
        "import cst_bayes\n"
        "heavy = ['sklearn', 'numpyro', 'arviz', 'pybullet', 'matplotlib', 'pandas', "
        "'scipy.signal']\n"
        "print(json.dumps({'before': before, 'after': bool(jax.config.jax_enable_x64), "
        "'loaded': [m for m in heavy if m in sys.modules]}))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, env={"JAX_PLATFORMS": "cpu", "PATH": "/usr/bin:/bin"})
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert out == {"before": False, "after": False, "loaded": []}
    assert run.stderr == ""


def test_cli_help_imports_no_simulator_and_prints_no_banner():
    code = ("import sys\nfrom cst_bayes.cli import main\nrc = main(['--help'])\n"
            "print('LOADED', [m for m in ('pybullet', 'sklearn', 'numpyro') "
            "if m in sys.modules])\nsys.exit(rc)\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, env={"JAX_PLATFORMS": "cpu", "PATH": "/usr/bin:/bin"})
    assert run.returncode == 0, run.stderr
    assert "red-room" in run.stdout and "LOADED []" in run.stdout
    assert run.stderr == ""


def test_the_public_namespace_is_only_the_public_api():
    names = dir(cst_bayes)
    assert sorted(names) == sorted([*cst_bayes.__all__, "__version__"])
    for private in ("Any", "TYPE_CHECKING", "annotations", "importlib"):
        assert private not in names


def test_version_comes_from_the_package_metadata():
    from importlib.metadata import version

    assert cst_bayes.__version__ == version("cst-bayes")
    assert cst_bayes.__version__[0].isdigit()


def test_the_built_in_plugins_install_inside_the_package(tmp_path):
    """Nothing named ``models`` or ``abstractions`` is importable outside the repository; the
    entry points name ``cst_bayes.models`` and ``cst_bayes.abstractions``."""
    code = ("import importlib.util, json\n"
            "from importlib.metadata import entry_points\n"
            "print(json.dumps({'top': [m for m in ('models', 'abstractions') "
            "if importlib.util.find_spec(m) is not None],\n"
            " 'eps': sorted(e.value for g in ('cst_bayes.models', 'cst_bayes.abstractions') "
            "for e in entry_points(group=g))}))\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path, env={"PATH": "/usr/bin:/bin"})
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert out["top"] == []
    assert {v.split(".")[1] for v in out["eps"]} == {"models", "abstractions"}
    assert all(v.startswith("cst_bayes.") for v in out["eps"])


def test_reprs_are_short():
    import numpy as np
    import pandas as pd

    chain = cst_bayes.segment(
        pd.DataFrame({"reward": np.r_[np.zeros(30), np.ones(30)]}),
        cst_bayes.CSTConfig(model_options={"gamma": 0.0, "sigma2_v": 0.01, "beta_v": 1.0},
                            abstractions=({"name": "level", "columns": [],
                                           "basis": "constant"},)),
        method="exact")
    text = repr(chain)
    assert len(text) < 200 and "\n" not in text and "level[0:30]" in text
    assert "stats" not in repr(chain[0]) and len(repr(chain[0])) < 100
