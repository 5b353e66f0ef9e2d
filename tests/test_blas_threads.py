"""One BLAS thread for the command line (:mod:`cst_bayes.runtime.blas_threads`)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from cst_bayes.runtime import blas_threads


def _blas_threads() -> set[int]:
    return {pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"}


def test_limit_caps_every_blas_pool(monkeypatch):
    import scipy.linalg  # noqa: F401  (loads SciPy's own OpenBLAS)

    monkeypatch.delenv(blas_threads.ENV, raising=False)
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    with threadpool_limits(limits=2, user_api="blas"):  # restored afterwards
        assert blas_threads.limit() == 1
        assert _blas_threads() == {1}
        # NumPy's and SciPy's (which JAX's CPU LAPACK uses) are separate libraries
        assert len([p for p in threadpool_info() if p["user_api"] == "blas"]) >= 2
        assert blas_threads.limit(2) == 2
        assert _blas_threads() <= {2} and _blas_threads()


def test_env_chooses_or_turns_it_off(monkeypatch):
    with threadpool_limits(limits=1, user_api="blas"):
        monkeypatch.setenv(blas_threads.ENV, "off")
        assert blas_threads.limit() is None
        assert _blas_threads() == {1}  # left as it was
        monkeypatch.setenv(blas_threads.ENV, " 2 ")
        assert blas_threads.limit() == 2


@pytest.mark.parametrize("bad", ["0", "-3", "many"])
def test_bad_env_is_named(monkeypatch, bad):
    monkeypatch.setenv(blas_threads.ENV, bad)
    with pytest.raises(ValueError, match=blas_threads.ENV):
        blas_threads.limit()


def test_command_line_reports_a_bad_env_in_one_line(monkeypatch, capsys):
    from cst_bayes.cli import main

    monkeypatch.setenv(blas_threads.ENV, "many")
    assert main(["segment", "nothing.csv", "--config", "nothing.toml"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and blas_threads.ENV in err[0]


def test_libraries_loaded_later_start_capped(tmp_path):
    """Called first thing (as the command line does), before NumPy and SciPy are loaded."""
    code = ("from cst_bayes.runtime import blas_threads; import sys\n"
            "assert 'numpy' not in sys.modules\n"
            "blas_threads.limit()\n"
            "import numpy, scipy.linalg; from threadpoolctl import threadpool_info\n"
            "print(sorted({p['num_threads'] for p in threadpool_info() "
            "if p['user_api'] == 'blas'}), len(threadpool_info()))")
    env = {k: v for k, v in os.environ.items()
           if k not in (blas_threads.ENV, "OPENBLAS_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    threads, pools = out.stdout.split("]")
    assert threads + "]" == "[1]" and int(pools) >= 2
