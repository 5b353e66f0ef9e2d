"""Test setup: CPU only, float64, fixed seeds, persistent compilation cache, Agg backend."""

import os
import warnings

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_platforms", "cpu")
jax.config.update("jax_enable_x64", True)
_cache = os.path.join(os.path.dirname(__file__), "..", ".jax_cache")
jax.config.update("jax_compilation_cache_dir", os.path.abspath(_cache))
# the same cache for the processes the tests start (the CLI, spawned learners, Dask workers)
os.environ.setdefault("CST_BAYES_CACHE_DIR", os.path.abspath(_cache))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
warnings.filterwarnings("ignore", category=FutureWarning, module="arviz")

# one BLAS thread per test worker, as the command line has (cst_bayes.runtime.blas_threads): the
# suite runs two workers on two cores, and small factorisations lose to thread hand-offs
from cst_bayes.runtime import blas_threads  # noqa: E402

blas_threads.limit(1)


@pytest.fixture
def rng():
    """A NumPy generator with a fixed seed, fresh for every test."""
    return np.random.default_rng(20121213)
