"""Segmenting many demonstration files on Dask: :func:`segment_files` and :func:`local_client`.

The client plans batches of similar length (:mod:`.batches`), submits one task per batch
(:func:`~cst_bayes.distributed.task.segment_batch`) and writes each result as it arrives:
``STEM.json`` per demonstration (atomically, exactly what ``cst-bayes segment`` writes), then
``segments.parquet`` and ``manifest.json`` at the end. Dask reruns the tasks of a worker that
dies on another worker; a result is written once, when the client receives it.

Dask is imported here, inside the functions, never when :mod:`cst_bayes` is imported.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import uuid
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from cst_bayes.distributed.batches import plan_batches
from cst_bayes.distributed.inputs import expand_inputs, num_rows
from cst_bayes.distributed.manifest import (
    make_manifest,
    prepare_out_dir,
    write_manifest,
)
from cst_bayes.distributed.seeds import SEED_RULE, demo_seed
from cst_bayes.distributed.task import SEGMENT_COLUMNS, failed_record, segment_batch
from cst_bayes.errors import ConfigError, one_line, require_extra
from cst_bayes.output import atomic_write

__all__ = ["SEGMENTS", "local_client", "segment_files"]

SEGMENTS = "segments.parquet"


@contextlib.contextmanager
def local_client(workers: int | None = None, dashboard: bool = True) -> Iterator[Any]:
    """A ``dask.distributed.Client`` of a fresh ``LocalCluster`` on loopback, closed on exit.

    Args:
        workers: the number of worker processes (default: the number of cores), each with one
            thread: JAX parallelises inside a process, Dask across processes.
        dashboard: serve the dashboard on a free loopback port (its pages need ``bokeh``).
    """
    require_extra("dask.distributed", "dask", "segmenting on Dask", ("dask", "distributed"))
    from dask.distributed import Client, LocalCluster

    n = (os.cpu_count() or 1) if workers is None else int(workers)
    if n < 1:
        raise ConfigError(f"workers must be at least 1, got {n}")
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0" if dashboard else None) as cluster, \
            Client(cluster) as client:
        yield client


def _load_config(config):
    from cst_bayes.config import CSTConfig

    config = config if isinstance(config, CSTConfig) else CSTConfig.from_toml(config)
    # every file is segmented on its own, whatever else is in the run: nothing may be
    # estimated from the run's data, so the config must give every option
    return config.resolved(None)


def _frame(rows: list[dict[str, Any]]):
    import pandas as pd

    frame = pd.DataFrame(rows, columns=list(SEGMENT_COLUMNS))
    frame = frame.astype({"demo": str, "start": "int64", "end": "int64", "abstraction": str,
                          "n": "int64", "log_evidence": "float64"})
    return frame.sort_values(["demo", "start"], kind="stable").reset_index(drop=True)


def _rows_of(path: Path) -> list[dict[str, Any]]:
    """The segment rows of a finished ``STEM.json``."""
    chain = json.loads(path.read_text())
    return [{"demo": chain["demo"], **{k: s[k] for k in SEGMENT_COLUMNS[1:]}}
            for s in chain["segments"]]


def segment_files(
    paths: Sequence[str | Path] | str | Path,
    config,
    client=None,
    *,
    out_dir: str | Path | None = None,
    method: str = "online",
    seed: int | None = None,
    batch_size: int = 64,
    workers: int | None = None,
    resume: bool = False,
    with_merge: bool | None = None,
    progress: Callable[[int], None] | None = None,
):
    """Segment many demonstration files on Dask; a DataFrame of their segments.

    Args:
        paths: CSV or Parquet files, directories or globs (:func:`.inputs.expand_inputs`).
        config: a :class:`~cst_bayes.CSTConfig` or the path of its TOML file.
        client: a ``dask.distributed.Client`` (your own cluster); default: a
            :func:`local_client` with ``workers`` processes for this call.
        out_dir: write ``STEM.json`` per demonstration, ``segments.parquet`` and
            ``manifest.json`` here (default: write nothing).
        method: ``"online"`` or ``"exact"``.
        seed: the run's seed (default ``config.seed``); demonstration ``name`` is segmented
            with :func:`~cst_bayes.distributed.seeds.demo_seed` ``(seed, name)``, so results do
            not depend on batches, workers or order.
        batch_size: demonstrations per task (one vmapped ``segment_many`` call).
        workers: worker processes of the local cluster (ignored with ``client``).
        resume: skip the demonstrations whose ``STEM.json`` is in ``out_dir`` already.
        with_merge: as in :func:`~cst_bayes.segmentation.pipeline.segment`.
        progress: called with the number of demonstrations just finished (``tqdm.update``);
            on resume, first with the number finished before.

    Returns:
        A pandas DataFrame with columns ``demo, start, end, abstraction, n, log_evidence``, one
        row per segment of every finished demonstration (this run's and, on resume, the earlier
        ones'), sorted by demo and start. ``frame.attrs["done"]`` and ``frame.attrs["failed"]``
        are the manifest's lists; ``frame.attrs["pid"]`` maps each demonstration segmented in
        this call to the process id of the worker that computed it (a diagnostic).

    Raises:
        ConfigError: bad inputs, batch size or output directory (before any work).

    >>> import tempfile, pathlib
    >>> from cst_bayes.domains import synthetic
    >>> from cst_bayes.distributed import segment_files
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> for i in range(3):
    ...     synthetic.piecewise_linear(200, seed=i)[0].to_csv(d / f"demo{i}.csv", index=False)
    >>> config = synthetic.piecewise_linear_config(max_particles=30, resample_to=15)
    >>> frame = segment_files(sorted(d.glob("*.csv")), config, workers=2)  # doctest: +SKIP
    >>> sorted(frame.demo.unique())  # doctest: +SKIP
    ['demo0', 'demo1', 'demo2']
    """
    from cst_bayes.segmentation.pipeline import _check_method

    _check_method(method)
    config = _load_config(config)
    seed = int(config.seed if seed is None else seed)
    config = config.replace(seed=seed)
    files = expand_inputs([paths] if isinstance(paths, str | Path) else list(paths))
    plan_batches([], batch_size)  # validates batch_size before any work
    out = None if out_dir is None else Path(out_dir)
    done: dict[str, dict[str, Any]] = {}
    failed: dict[str, dict[str, Any]] = {}
    rows: list[dict[str, Any]] = []
    pids: dict[str, int] = {}

    def manifest(complete: bool) -> dict[str, Any]:
        return make_manifest(config.to_dict(), method, seed, SEED_RULE,
                             [done[k] for k in sorted(done)],
                             [failed[k] for k in sorted(failed)], complete)

    todo = files
    if out is not None:
        old = prepare_out_dir(out, manifest(False), resume)
        if old is not None:
            for f in files:
                if (out / f"{f.stem}.json").is_file():
                    done[f.stem] = {"demo": f.stem, "file": str(f),
                                    "seed": demo_seed(seed, f.stem)}
                    rows.extend(_rows_of(out / f"{f.stem}.json"))
            todo = [f for f in files if f.stem not in done]
        write_manifest(out, manifest(False))
    if progress is not None and done:
        progress(len(done))  # a bar over all the inputs starts at what was done before

    if todo:
        with contextlib.ExitStack() as stack:
            if client is None:
                client = stack.enter_context(local_client(workers, dashboard=False))
            _run(client, todo, config, method, seed, batch_size, with_merge, out, done,
                 failed, rows, pids, progress)

    frame = _frame(rows)
    if out is not None:
        buf = io.BytesIO()
        frame.to_parquet(buf, index=False)
        atomic_write(out / SEGMENTS, buf.getvalue())
        write_manifest(out, manifest(True))
    frame.attrs["done"] = [done[k] for k in sorted(done)]
    frame.attrs["failed"] = [failed[k] for k in sorted(failed)]
    frame.attrs["pid"] = pids
    return frame


def _run(client, todo: list[Path], config, method: str, seed: int, batch_size: int,
         with_merge, out: Path | None, done: dict, failed: dict, rows: list, pids: dict,
         progress: Callable[[int], None] | None) -> None:
    """Submit one task per batch and take in each result once, as it completes."""
    require_extra("dask.distributed", "dask", "segmenting on Dask", ("dask", "distributed"))
    from dask.distributed import as_completed

    lengths = [num_rows(f) for f in todo]
    batches = [[str(todo[i]) for i in batch] for batch in plan_batches(lengths, batch_size)]
    run_id = uuid.uuid4().hex[:12]
    futures = {
        client.submit(segment_batch, batch, config, method, seed, with_merge,
                      key=f"cst-segment-batch-{run_id}-{i}"): batch
        for i, batch in enumerate(batches)
    }
    for future in as_completed(futures):
        batch = futures[future]
        try:
            records = future.result()
        except Exception as exc:  # noqa: BLE001 - a task that died (KilledWorker, a bug) fails
            records = [failed_record(p, Path(p).stem, f"{type(exc).__name__}: {one_line(exc)}")
                       for p in batch]
        future.release()
        for rec in records:
            name = rec["demo"]
            if name in done or name in failed:  # a result is taken in once
                continue
            if rec["status"] == "done":
                if out is not None:
                    atomic_write(out / f"{name}.json", rec["json"])
                done[name] = {"demo": name, "file": rec["file"], "seed": rec["seed"]}
                rows.extend(rec["rows"])
            else:
                failed[name] = {"demo": name, "file": rec["file"], "error": rec["error"]}
            pids[name] = rec["pid"]
        if progress is not None:
            progress(len(batch))
