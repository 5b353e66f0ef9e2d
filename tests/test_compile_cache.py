"""The persistent compilation cache: where it goes, how to move or disable it, never at import.

Each check runs in a fresh process (JAX decides on its first compilation whether a cache is
used), with a temporary cache directory, never the user's.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from cst_bayes.runtime import compile_cache

ROOT = Path(__file__).resolve().parents[1]

SEGMENT = """
import jax, sys
from cst_bayes.runtime import compile_cache
from cst_bayes.domains.synthetic import piecewise_linear, piecewise_linear_config
cfg = piecewise_linear_config()
import cst_bayes.segmentation.pipeline as P
assert jax.config.jax_compilation_cache_dir is None, "set at import"
P.segment(cfg.demonstration(piecewise_linear(80, seed=0)[0]), cfg)
print(jax.config.jax_compilation_cache_dir)
"""


def _python(code: str, env: dict[str, str]) -> str:
    full = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "CST_BAYES"))}
    full.update(env, JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", code], env=full, cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()[-1]


def test_env_var_moves_the_cache(tmp_path):
    where = tmp_path / "jaxcache"
    assert _python(SEGMENT, {compile_cache.ENV: str(where)}) == str(where)
    assert any(where.iterdir()), "nothing was written to the cache"


def test_env_var_off_disables_it(tmp_path):
    home = tmp_path / "home"
    env = {compile_cache.ENV: "off", "HOME": str(home), "XDG_CACHE_HOME": str(home / ".c")}
    assert _python(SEGMENT, env) == "None"
    assert not home.exists()


def test_default_is_the_per_user_cache_dir(tmp_path):
    env = {"HOME": str(tmp_path), "XDG_CACHE_HOME": str(tmp_path / "xdg")}
    assert _python(SEGMENT, env) == str(tmp_path / "xdg" / "cst_bayes" / "jax")


def test_callers_own_setting_is_kept(tmp_path):
    code = (f"import jax; jax.config.update('jax_compilation_cache_dir', {str(tmp_path)!r})\n"
            + SEGMENT.replace('assert jax.config.jax_compilation_cache_dir is None, "set at '
                              'import"', ""))
    assert _python(code, {compile_cache.ENV: str(tmp_path / "not-this")}) == str(tmp_path)
    assert not (tmp_path / "not-this").exists()


def test_cli_flags(tmp_path):
    import pandas as pd

    from cst_bayes.domains.synthetic import piecewise_linear, piecewise_linear_config

    frame: pd.DataFrame = piecewise_linear(80, seed=1)[0]
    frame.to_csv(tmp_path / "d.csv", index=False)
    (tmp_path / "c.toml").write_text(piecewise_linear_config().to_toml())
    cli = ("import sys; from cst_bayes.cli import main; import jax\n"
           "code = main(sys.argv[1:]); print(code, jax.config.jax_compilation_cache_dir)")
    base = ["segment", str(tmp_path / "d.csv"), "--config", str(tmp_path / "c.toml"), "--quiet",
            "--out", str(tmp_path / "o.json")]
    where = tmp_path / "flag"
    env = {compile_cache.ENV: str(tmp_path / "env")}
    run = [sys.executable, "-c", cli]
    full = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "CST_BAYES"))}
    full.update(env, JAX_PLATFORMS="cpu")
    out = subprocess.run([*run, "--cache-dir", str(where), *base], env=full, cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert out.stdout.split()[-2:] == ["0", str(where)], out.stderr
    assert any(where.iterdir()) and not (tmp_path / "env").exists()
    out = subprocess.run([*run, "--no-cache", *base], env=full, cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert out.stdout.split()[-2:] == ["0", "None"], out.stderr
    assert not (tmp_path / "env").exists()


@pytest.mark.parametrize(("value", "expected"), [("off", None), ("OFF ", None), ("", None),
                                                  ("0", None), ("/x/y", Path("/x/y"))])
def test_resolve(monkeypatch, value, expected):
    monkeypatch.setenv(compile_cache.ENV, value)
    assert compile_cache.resolve() == expected
    assert compile_cache.resolve(False) is None
    assert compile_cache.resolve("/a") == Path("/a")
