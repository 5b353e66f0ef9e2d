"""``cst-bayes segment-many`` and :func:`cst_bayes.distributed.segment_files` on Dask.

The cluster tests share one ``LocalCluster`` of 2 worker processes on loopback (module scope,
one xdist group). Every output is checked against ``cst-bayes segment`` run one demonstration at
a time with the demonstration's derived seed: byte-identical JSON, not approximately equal.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cst_bayes.cli import main
from cst_bayes.config import MAX_SEED
from cst_bayes.distributed import api as dist_api
from cst_bayes.distributed import (
    demo_seed,
    expand_inputs,
    plan_batches,
    segment_files,
)
from cst_bayes.domains import synthetic
from cst_bayes.errors import ConfigError
from cst_bayes.segmentation.pipeline import segment

pytestmark = pytest.mark.xdist_group("dask")

CONFIG = synthetic.piecewise_linear_config(max_particles=30, resample_to=15)
LENGTHS = {"a0": 200, "a1": 240, "a2": 200, "a3": 300, "a4": 240}
"""Good CSV demonstrations (two share a length so batches of 2 mix them); plus ``p5`` (a
Parquet file) and three bad files."""
BAD = ("bad_value", "bad_empty", "bad_columns")
ENV = {**os.environ, "JAX_PLATFORMS": "cpu"}


# ---------------------------------------------------------------- the pure helpers (fast)

def test_seed_rule_depends_on_the_seed_and_name_only():
    # pinned: a change of the rule would silently change every distributed result
    assert demo_seed(0, "d3") == 8217101773545653265
    seeds = {demo_seed(s, f"demo{i}") for s in range(3) for i in range(50)}
    assert len(seeds) == 150
    assert all(0 <= s <= MAX_SEED for s in seeds)


def test_plan_batches_groups_by_length_and_covers_every_demo_once():
    rng = np.random.default_rng(0)
    lengths = rng.integers(10, 1000, 103).tolist()
    for size in (1, 7, 64, 200):
        plan = plan_batches(lengths, size)
        flat = [i for b in plan for i in b]
        assert sorted(flat) == list(range(103))
        assert all(1 <= len(b) <= size for b in plan)
        assert [lengths[i] for i in flat] == sorted(lengths)
    with pytest.raises(ConfigError, match="batch size"):
        plan_batches(lengths, 0)


def test_expand_inputs_dirs_globs_and_collisions(tmp_path):
    (tmp_path / "d").mkdir()
    for name in ("x.csv", "y.parquet", "notes.txt"):
        (tmp_path / "d" / name).write_text("a\n")
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "z.csv").write_text("a\n")
    got = expand_inputs([tmp_path / "d", str(tmp_path / "e" / "*.csv"), tmp_path / "d" / "x.csv"])
    assert [p.name for p in got] == ["x.csv", "y.parquet", "z.csv"]
    with pytest.raises(ConfigError, match="does not exist"):
        expand_inputs([tmp_path / "missing.csv"])
    with pytest.raises(ConfigError, match="matches no demonstration"):
        expand_inputs([str(tmp_path / "*.nothing")])
    with pytest.raises(ConfigError, match="unsupported extension"):
        expand_inputs([tmp_path / "d" / "notes.txt"])
    (tmp_path / "e" / "x.parquet").write_text("a\n")
    with pytest.raises(ConfigError, match="share the name 'x'"):
        expand_inputs([tmp_path / "d", tmp_path / "e"])


def test_segment_many_wants_one_key_per_demonstration():
    from cst_bayes.segmentation.pipeline import segment_many

    frames = [synthetic.piecewise_linear(50, seed=i)[0] for i in range(2)]
    with pytest.raises(ConfigError, match="1 keys for 2 demonstrations"):
        segment_many(frames, CONFIG, keys=[3])


def test_import_and_help_do_not_load_dask():
    code = ("import sys\nimport cst_bayes, cst_bayes.distributed\nfrom cst_bayes.cli import main\n"
            "rc = main(['--help'])\n"
            "print('LOADED', [m for m in ('dask', 'distributed', 'pyarrow') if m in sys.modules])\n"
            "sys.exit(rc)\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, env={"JAX_PLATFORMS": "cpu", "PATH": "/usr/bin:/bin"})
    assert run.returncode == 0, run.stderr
    assert "segment-many" in run.stdout and "LOADED []" in run.stdout


# ---------------------------------------------------------------- fixtures

@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    """The demonstrations: five CSV, one Parquet, three bad files; and the config."""
    root = tmp_path_factory.mktemp("demos")
    (root / "demos").mkdir()
    for i, (name, T) in enumerate(LENGTHS.items()):
        synthetic.piecewise_linear(T, seed=i)[0].to_csv(root / "demos" / f"{name}.csv",
                                                        index=False)
    synthetic.piecewise_linear(220, seed=9)[0].to_parquet(root / "demos" / "p5.parquet")
    (root / "demos" / "bad_value.csv").write_text("x,signal\n0.1,1.0\n0.2,abc\n0.3,2.0\n")
    (root / "demos" / "bad_empty.csv").write_text("")
    pd.DataFrame({"x": [0.1, 0.2, 0.3], "other": [1.0, 2.0, 3.0]}).to_csv(
        root / "demos" / "bad_columns.csv", index=False)
    (root / "cfg.toml").write_text(CONFIG.to_toml())
    return root


@pytest.fixture(scope="module")
def reference(inputs, tmp_path_factory) -> dict[str, str]:
    """Every good demonstration's JSON from ``cst-bayes segment --seed SEED --out`` (one at a
    time), and the Parquet one's from :func:`segment` (``cst-bayes segment`` reads CSV)."""
    out = tmp_path_factory.mktemp("one_by_one")
    ref = {}
    for name in LENGTHS:
        target = out / f"{name}.json"
        rc = main(["segment", str(inputs / "demos" / f"{name}.csv"), "--config",
                   str(inputs / "cfg.toml"), "--seed", str(demo_seed(0, name)), "--out",
                   str(target), "--quiet"])
        assert rc == 0
        ref[name] = target.read_text()
    frame = pd.read_parquet(inputs / "demos" / "p5.parquet")
    seeded = CONFIG.replace(seed=demo_seed(0, "p5"))
    ref["p5"] = segment(CONFIG.demonstration(frame, "p5"), seeded).to_json()
    return ref


@pytest.fixture(scope="module")
def client():
    from cst_bayes.distributed import local_client

    with local_client(2, dashboard=False) as c:
        c.wait_for_workers(2, timeout=120)
        yield c


def _outputs(out: Path) -> dict[str, str]:
    return {p.stem: p.read_text() for p in out.glob("*.json") if p.name != "manifest.json"}


# ---------------------------------------------------------------- identical to one-by-one

@pytest.mark.slow
def test_two_workers_api_equals_one_by_one_and_bad_files_fail_alone(inputs, reference, client,
                                                                   tmp_path, monkeypatch):
    writes: list[str] = []
    real = dist_api.atomic_write
    monkeypatch.setattr(dist_api, "atomic_write",
                        lambda path, data: writes.append(Path(path).name) or real(path, data))
    frame = segment_files([inputs / "demos"], inputs / "cfg.toml", client,
                          out_dir=tmp_path / "out", batch_size=2)
    assert _outputs(tmp_path / "out") == reference
    assert sorted(writes) == sorted([f"{n}.json" for n in reference]
                                    + ["segments.parquet"])  # (manifest.json: its own writer)
    failed = {e["demo"]: e["error"] for e in frame.attrs["failed"]}
    assert sorted(failed) == sorted(BAD)
    assert "non-numeric value 'abc' at row 1" in failed["bad_value"]
    assert "malformed CSV" in failed["bad_empty"]
    assert "'signal' is missing" in failed["bad_columns"]
    assert all("\n" not in e for e in failed.values())
    # the DataFrame, segments.parquet and the manifest agree with the JSON files
    parquet = pd.read_parquet(tmp_path / "out" / "segments.parquet")
    pd.testing.assert_frame_equal(frame, parquet, check_dtype=False)
    for name, text in reference.items():
        segs = json.loads(text)["segments"]
        mine = frame[frame.demo == name]
        assert mine.start.tolist() == [s["start"] for s in segs]
        assert mine.log_evidence.tolist() == [s["log_evidence"] for s in segs]
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest["complete"] and manifest["seed"] == 0 and manifest["config"] == CONFIG.to_dict()
    assert {d["demo"]: d["seed"] for d in manifest["done"]} == {
        n: demo_seed(0, n) for n in reference}
    assert {f["demo"] for f in manifest["failed"]} == set(BAD)
    assert set(manifest["versions"]) >= {"cst_bayes", "jax", "dask", "distributed", "pyarrow"}
    assert len(set(frame.attrs["pid"].values())) >= 1


@pytest.mark.slow
def test_one_worker_cli_equals_one_by_one(inputs, reference, tmp_path):
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "cst_bayes.cli", "segment-many", str(inputs / "demos" / "*.csv"),
         str(inputs / "demos" / "p5.parquet"), "--config", str(inputs / "cfg.toml"),
         "--out", str(out), "--jobs", "1", "--batch-size", "5"],
        capture_output=True, text=True, timeout=600, env=ENV)
    assert run.returncode == 1, run.stderr  # some demonstrations failed
    assert "dashboard http://127.0.0.1:" in run.stderr
    assert sum(line.startswith("cst-bayes: failed: ") for line in run.stderr.splitlines()) == 3
    assert _outputs(out) == reference
    manifest = json.loads((out / "manifest.json").read_text())
    assert {f["demo"] for f in manifest["failed"]} == set(BAD)


# ---------------------------------------------------------------- interrupted, resumed

@pytest.mark.slow
def test_killed_cli_leaves_complete_files_and_resume_does_only_the_rest(inputs, reference,
                                                                         client, tmp_path):
    out = tmp_path / "out"
    good = [str(inputs / "demos" / f"{n}.csv") for n in LENGTHS]
    cmd = [sys.executable, "-m", "cst_bayes.cli", "segment-many", *good, "--config",
           str(inputs / "cfg.toml"), "--out", str(out), "--jobs", "1", "--batch-size",
           "1", "--quiet"]
    proc = subprocess.Popen(cmd, env=ENV, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while not _outputs(out) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its local cluster
        proc.wait(timeout=60)
    first = _outputs(out)
    assert 1 <= len(first) < len(LENGTHS), "the run was not interrupted midway"
    assert all(first[n] == reference[n] for n in first)  # whatever exists is complete
    assert not json.loads((out / "manifest.json").read_text())["complete"]
    assert not (out / "segments.parquet").exists()
    before = {n: (out / f"{n}.json").stat().st_mtime_ns for n in first}
    time.sleep(0.05)

    # a mismatching config or seed is refused, with nothing started or written
    other = tmp_path / "other.toml"
    other.write_text(CONFIG.replace(max_particles=31).to_toml())
    for extra, needle in (([], "not empty"), (["--resume", "--seed", "1"], "seed: 0 there"),
                          (["--resume", "--config", str(other)], "max_particles")):
        argv = ["segment-many", *good, "--config", str(inputs / "cfg.toml"), "--out",
                str(out), "--quiet", *extra]
        err = _stderr_of(argv)
        assert err[0] == 2 and needle in err[1], err
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["versions"]["jax"] = "0.0.1"
    (out / "manifest.json").write_text(json.dumps(manifest))
    err = _stderr_of(["segment-many", *good, "--config", str(inputs / "cfg.toml"), "--out",
                      str(out), "--resume", "--quiet"])
    assert err[0] == 2 and "versions.jax: '0.0.1' there" in err[1]
    manifest["versions"] = dist_api.make_manifest({}, "", 0, "", [], [], False)["versions"]
    (out / "manifest.json").write_text(json.dumps(manifest))

    frame = segment_files(good, inputs / "cfg.toml", client, out_dir=out, resume=True,
                          batch_size=2)
    assert _outputs(out) == {n: reference[n] for n in LENGTHS}
    assert {n: (out / f"{n}.json").stat().st_mtime_ns for n in first} == before
    assert set(frame.attrs["pid"]) == set(LENGTHS) - set(first)  # only the rest was segmented
    assert sorted(frame.demo.unique()) == sorted(LENGTHS)  # the old rows are in the table
    done = json.loads((out / "manifest.json").read_text())
    assert done["complete"] and sorted(d["demo"] for d in done["done"]) == sorted(LENGTHS)
    assert not list(out.glob(".*.tmp"))


def _stderr_of(argv: list[str]) -> tuple[int, str]:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stderr(buf):
        rc = main(argv)
    return rc, buf.getvalue()


# ---------------------------------------------------------------- a worker dies (last: it
# leaves the cluster with a restarted worker)

@pytest.mark.slow
def test_a_killed_worker_s_tasks_are_retried_elsewhere(inputs, reference, client, tmp_path,
                                                        monkeypatch):
    """A worker killed while it runs a batch: the batch is computed again by another process.

    The kill races the task (a batch takes about a second): when the task's result reached
    the scheduler before the signal, nothing was lost and nothing was retried. Such an attempt
    proves nothing about retries, so the run is repeated (at most 4 attempts, each with every
    output checked) until one kill lands inside its task.
    """
    writes: list[str] = []
    real = dist_api.atomic_write
    monkeypatch.setattr(dist_api, "atomic_write",
                        lambda path, data: writes.append(Path(path).name) or real(path, data))
    retried = False
    for attempt in range(4):
        writes.clear()
        pids = client.run(os.getpid)
        killed: dict[str, object] = {}

        def kill_one_busy_worker(pids=pids, killed=killed):
            deadline = time.monotonic() + 300
            while time.monotonic() < deadline and not killed:
                for addr, keys in client.processing().items():
                    busy = [k for k in keys if str(k).startswith("cst-segment-batch-")]
                    if busy and addr in pids:
                        time.sleep(0.5)  # inside the task, most of the time
                        if set(client.processing().get(addr, ())) & set(busy):
                            os.kill(pids[addr], signal.SIGKILL)
                            killed.update(pid=pids[addr], keys=busy)
                            return
                time.sleep(0.05)

        killer = threading.Thread(target=kill_one_busy_worker, daemon=True)
        killer.start()
        good = [str(inputs / "demos" / f"{n}.csv") for n in LENGTHS]
        out = tmp_path / f"out{attempt}"
        frame = segment_files(good, inputs / "cfg.toml", client, out_dir=out, batch_size=1)
        killer.join(timeout=10)
        assert killed, "no worker was killed mid-task"
        assert frame.attrs["failed"] == []
        assert _outputs(out) == {n: reference[n] for n in LENGTHS}
        assert sorted(writes) == sorted([f"{n}.json" for n in LENGTHS]
                                        + ["segments.parquet"])  # (manifest.json: its own)
        batch = int(str(killed["keys"][0]).rsplit("-", 1)[1])
        order = plan_batches([LENGTHS[n] for n in LENGTHS], 1)
        victim = list(LENGTHS)[order[batch][0]]
        client.wait_for_workers(len(pids), timeout=60)  # the nanny restarts the killed one
        if frame.attrs["pid"][victim] != killed["pid"]:
            retried = True  # computed again by another process
            break
    assert retried, "every kill landed after its task had finished"


@pytest.mark.slow
def test_cli_on_an_existing_scheduler_starts_no_cluster(inputs, reference, tmp_path):
    """``dask scheduler`` + ``dask worker`` (2 processes) on loopback, then ``--scheduler``."""
    dask_cli = Path(sys.executable).with_name("dask")
    port_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(port_file)],
                              env=ENV, start_new_session=True, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 120
        while not port_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(port_file.read_text())["address"]
        procs.append(subprocess.Popen(
            [str(dask_cli), "worker", address, "--nworkers", "2", "--nthreads", "1",
             "--host", "127.0.0.1", "--no-dashboard"], env=ENV, start_new_session=True,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        names = ["a0", "a1", "a3"]
        run = subprocess.run(
            [sys.executable, "-m", "cst_bayes.cli", "segment-many",
             *[str(inputs / "demos" / f"{n}.csv") for n in names], "--config",
             str(inputs / "cfg.toml"), "--out", str(tmp_path / "out"), "--scheduler",
             address, "--batch-size", "1"],
            capture_output=True, text=True, timeout=600, env=ENV)
    finally:
        for proc in reversed(procs):
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=60)
    assert run.returncode == 0, run.stderr
    assert "local Dask cluster" not in run.stderr
    assert _outputs(tmp_path / "out") == {n: reference[n] for n in names}
    bad = _stderr_of(["segment-many", str(inputs / "demos" / "a0.csv"), "--config",
                      str(inputs / "cfg.toml"), "--out", str(tmp_path / "out2"),
                      "--scheduler", address, "--connect-timeout", "2s", "--quiet"])
    assert bad[0] == 2 and "cannot reach the Dask scheduler" in bad[1], bad
