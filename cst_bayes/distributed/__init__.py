"""Segmenting many demonstrations on Dask distributed (``cst-bayes segment-many``).

:func:`segment_files` segments demonstration files (CSV or Parquet) on a Dask cluster, a
``LocalCluster`` of worker processes by default or your own ``Client``, and returns their
segments as a pandas DataFrame; with ``out_dir`` it writes one ``STEM.json`` per demonstration
(exactly what ``cst-bayes segment STEM.csv --seed SEED --out STEM.json`` writes, ``SEED`` being
:func:`demo_seed` of the run's seed and the stem), ``segments.parquet`` and ``manifest.json``.
See ``docs/distributed.md``.

Importing this package does not import Dask; :func:`segment_files` does.
"""

from __future__ import annotations

from cst_bayes.distributed.api import SEGMENTS, local_client, segment_files
from cst_bayes.distributed.batches import plan_batches
from cst_bayes.distributed.inputs import expand_inputs, read_demo
from cst_bayes.distributed.manifest import MANIFEST
from cst_bayes.distributed.seeds import SEED_RULE, demo_seed

__all__ = ["MANIFEST", "SEED_RULE", "SEGMENTS", "demo_seed", "expand_inputs", "local_client",
           "plan_batches", "read_demo", "segment_files"]
