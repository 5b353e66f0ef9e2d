"""How the library uses the machine it runs on.

One concern, five small modules, none imported by ``import cst_bayes``:

- :mod:`~cst_bayes.runtime.precision`: float64 scoped to the library's own computations;
- :mod:`~cst_bayes.runtime.compile_cache`: JAX's persistent compilation cache;
- :mod:`~cst_bayes.runtime.xla_cpu`: XLA's CPU scheduler flags for many tiny operations;
- :mod:`~cst_bayes.runtime.blas_threads`: one BLAS thread for the command line;
- :mod:`~cst_bayes.runtime.cores`: independent work spread over the available cores.
"""
