"""``./run demo``'s pipeline without the replay: old checkout beside new, whole processes.

Runs ``cst-bayes red-room --replay-trials 0 --render`` (learning, five demonstrations,
segmentation, merging, figures: what ``./run demo`` does before its replay) as fresh
processes, interleaved, each twice in a row with its own warm compilation cache, for the old
checkout and for the new one with ``--jobs 2`` (learning in a second process) and
``--jobs 1``. Checks that every run wrote the same ``tree.json``, ``table2.md`` and
demonstrations, and prints seconds and ratios measured in this one run.

    python benchmarks/bench_demo.py --old /path/to/old/checkout [--rounds 1]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import cpu_model, load_average  # noqa: E402

OUTPUTS = ("tree.json", "table2.md", "config.toml", *[f"demo{i}.csv" for i in range(5)])


def _digest(out: Path) -> str:
    h = hashlib.sha256()
    for name in OUTPUTS:
        h.update((out / name).read_bytes())
    return h.hexdigest()[:12]


def _tree_difference(a: Path, b: Path) -> str:
    """How two runs' outputs differ: "identical", or the demonstrations and tables equal and
    the tree equal but for float values (max relative difference), or "DIFFERENT"."""
    from bench_cli import _compare

    if _digest(a) == _digest(b):
        return "identical"
    if any((a / n).read_bytes() != (b / n).read_bytes() for n in OUTPUTS if n != "tree.json"):
        return "DIFFERENT demonstrations or tables"
    return "tree " + _compare(json.loads((a / "tree.json").read_text()),
                              json.loads((b / "tree.json").read_text()))


def _run(exe: Path, extra: list[str], cache: Path, work: Path) -> tuple[float, Path]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "CST_BAYES", "XLA"))}
    env.update(JAX_PLATFORMS="cpu", CST_BAYES_CACHE_DIR=str(cache))
    out = Path(tempfile.mkdtemp(dir=work))
    cmd = [str(exe), "red-room", "--replay-trials", "0", "--render", "--quiet",
           "--out", str(out), *extra]
    t0 = time.perf_counter()
    res = subprocess.run(cmd, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{res.stderr[-2000:]}")
    return dt, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", type=Path, required=True, help="an old checkout with its .venv")
    ap.add_argument("--new", type=Path, default=Path(__file__).resolve().parents[1])
    ap.add_argument("--rounds", type=int, default=1)
    a = ap.parse_args()
    variants = {"old": (a.old, []), "new, --jobs 2": (a.new, ["--jobs", "2"]),
                "new, --jobs 1": (a.new, ["--jobs", "1"])}
    load0 = load_average()
    times: dict[str, list[float]] = {k: [] for k in variants}
    runs: dict[str, list[Path]] = {k: [] for k in variants}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        caches = {k: Path(tempfile.mkdtemp(dir=work)) for k in variants}
        for _ in range(a.rounds):
            for name, (repo, extra) in variants.items():
                for _run_twice in range(2):
                    dt, out = _run(repo / ".venv" / "bin" / "cst-bayes", extra, caches[name],
                                   work)
                    times[name].append(dt)
                    runs[name].append(out)
                    print(name, f"{dt:.1f} s", _digest(out), flush=True)
        ref = runs["new, --jobs 1"][0]
        vs = {name: sorted({_tree_difference(ref, r) for r in rs}) for name, rs in runs.items()}
    print(f"\nMachine: {cpu_model()}, {os.cpu_count()} logical CPUs; load average {load0} at "
          f"start, {load_average()} at end. `cst-bayes red-room --replay-trials 0 --render`, "
          f"each variant twice in a row with its own compilation cache, {a.rounds} round(s); "
          "the second (warm-cache) run is reported. Outputs compared with the first "
          "`--jobs 1` run's (tree.json, table2.md, config, demonstrations).\n")
    print("| variant | 1st run (cold cache) s | 2nd run s | old / this | outputs vs --jobs 1 |")
    print("|---|---:|---:|---:|---|")
    old = min(times["old"][1::2])
    for name, t in times.items():
        warm = min(t[1::2])
        print(f"| {name} | {min(t[0::2]):.1f} | {warm:.1f} | {old / warm:.2f}x | "
              f"{'; '.join(vs[name])} |")
    if any("DIFFERENT" in v for vs_ in vs.values() for v in vs_):
        raise SystemExit("outputs differ between variants")


if __name__ == "__main__":
    main()
