"""The work of one Dask task: segment a batch of demonstration files on a worker.

A task reads its files, drops those that cannot be read or validated (each becomes a ``failed``
record with its one-line error), runs the vmapped
:func:`~cst_bayes.segmentation.pipeline.segment_many` over the rest with every demonstration's
own seed (:func:`~cst_bayes.distributed.seeds.demo_seed`) and returns one record per file. It
writes nothing: the client writes each result once, as it arrives, so a task that is rerun
after its worker died cannot write an output twice.

A task is pure (its records depend on its arguments only), which is what lets the scheduler
rerun it elsewhere when a worker dies.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from typing import Any

from cst_bayes.distributed.inputs import read_demo
from cst_bayes.distributed.seeds import demo_seed
from cst_bayes.errors import CSTError, one_line

__all__ = ["SEGMENT_COLUMNS", "chain_record", "failed_record", "segment_batch"]

SEGMENT_COLUMNS = ("demo", "start", "end", "abstraction", "n", "log_evidence")
"""The columns of ``segments.parquet`` and of :func:`~cst_bayes.distributed.segment_files`'s
DataFrame."""


def failed_record(path: str, name: str, error: str) -> dict[str, Any]:
    """The record of a demonstration that could not be segmented."""
    return {"file": str(path), "demo": name, "status": "failed", "error": error,
            "pid": os.getpid()}


def chain_record(path: str, chain, seed: int, config) -> dict[str, Any]:
    """The record of a segmented demonstration: its JSON exactly as ``cst-bayes segment --seed
    SEED --out`` writes it (the chain's config carries the demonstration's own seed) and its
    segment rows."""
    chain = dataclasses.replace(chain, config=config.replace(seed=seed).to_dict())
    rows = [{"demo": chain.demo, **{k: s.to_dict(with_stats=False)[k] for k in SEGMENT_COLUMNS[1:]}}
            for s in chain.segments]
    return {"file": str(path), "demo": chain.demo, "status": "done", "seed": seed,
            "json": chain.to_json(), "rows": rows, "pid": os.getpid()}


def segment_batch(paths: Sequence[str], config, method: str, seed: int,
                  with_merge: bool | None = None) -> list[dict[str, Any]]:
    """Segment the demonstrations in ``paths`` (one task); one record per path, in order.

    Args:
        paths: demonstration files (CSV or Parquet), ideally of similar lengths.
        config: the :class:`~cst_bayes.CSTConfig`.
        method: ``"online"`` or ``"exact"``.
        seed: the run's seed; demonstration ``name`` uses ``demo_seed(seed, name)``.
        with_merge: as in :func:`~cst_bayes.segmentation.pipeline.segment`.

    A demonstration whose segmentation fails (a numerical failure is a
    :class:`~cst_bayes.errors.CSTError`) fails alone: the batch is then segmented one
    demonstration at a time, which gives the same chains (each has its own key).
    """
    from cst_bayes.segmentation.pipeline import segment_many

    library = config.build_library()
    records: dict[str, dict[str, Any]] = {}
    demos, where = [], []
    for path in paths:
        name = os.path.splitext(os.path.basename(path))[0]
        try:
            demo = read_demo(path, config)
            library.validate(demo)
        except (CSTError, OSError) as exc:
            records[path] = failed_record(path, name, one_line(exc))
            continue
        demos.append(demo)
        where.append(path)
    seeds = [demo_seed(seed, d.name) for d in demos]

    def run(ds, ss):
        # one thread: Dask already runs one task per core, in processes
        return segment_many(ds, config, method=method, keys=ss, with_merge=with_merge,
                            threads=1)

    if demos:
        try:
            chains = run(demos, seeds)
        except CSTError:
            chains = []
            for demo, path, s in zip(demos, where, seeds, strict=True):
                try:
                    chains.append(run([demo], [s])[0])
                except CSTError as exc:
                    chains.append(None)
                    records[path] = failed_record(path, demo.name, one_line(exc))
        for chain, path, s in zip(chains, where, seeds, strict=True):
            if chain is not None:
                records[path] = chain_record(path, chain, s, config)
    return [records[p] for p in paths]
