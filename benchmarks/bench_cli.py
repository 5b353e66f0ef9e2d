"""Wall time of what users run: whole ``cst-bayes`` processes, old checkout beside new.

Every case runs as a fresh process, twice in a row (the second run is what a user sees once
the persistent compilation cache is warm), old and new interleaved in the same run, so the
ratios hold under the machine's load even where the absolute times do not. The new code gets a
temporary, initially empty cache (``CST_BAYES_CACHE_DIR``); the old code has none, or one of
its own with ``--old-cache``.

    python benchmarks/bench_cli.py --old /work/main --red-room DIR [--rounds 1]

``--old`` and ``--new`` are checkouts with their own ``.venv``; ``DIR`` holds the Red Room's
``demo0..4.csv`` and ``config.toml`` (``cst-bayes red-room --out DIR``). Outputs of old and new
are compared (parsed JSON, ``config`` aside) and a difference is reported.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import cpu_model, load_average  # noqa: E402

FIRST_CALL = """
import sys, time
sys.path.insert(0, {repo!r})
import pandas as pd
from cst_bayes.config import CSTConfig
from cst_bayes.segmentation.pipeline import segment
cfg = CSTConfig.from_toml({cfg!r})
demo = cfg.demonstration(pd.read_csv({csv!r}))
t0 = time.perf_counter(); segment(demo, cfg); print(time.perf_counter() - t0)
"""


def _env(cache: Path | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "CST_BAYES", "XLA"))}
    env["JAX_PLATFORMS"] = "cpu"
    env["CST_BAYES_CACHE_DIR"] = str(cache) if cache else "off"
    return env


def _timed(cmd: list[str], env: dict[str, str], cwd: Path) -> tuple[float, str]:
    t0 = time.perf_counter()
    out = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{out.stderr[-2000:]}")
    return dt, out.stdout


def _float_diffs(a, b, out: list[float]) -> bool:
    """Walk two parsed JSON documents; True when they agree in everything but float values,
    whose relative differences are appended to ``out``."""
    if isinstance(a, float) and isinstance(b, float):
        if a != b:
            out.append(abs(a - b) / max(abs(a), abs(b), 1e-300))
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_float_diffs(a[k], b[k], out) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_float_diffs(x, y, out) for x, y in zip(a, b, strict=True))
    return a == b


def _compare(old: dict, new: dict) -> str:
    """"same", or what differs: only float values (and by how much), or more."""
    if old == new:
        return "same"
    rel: list[float] = []
    if not _float_diffs(old, new, rel):
        return "DIFFERENT OUTPUT"
    return f"same but {len(rel)} floats (max rel. diff {max(rel):.1e})"


def _parsed(path: Path) -> dict:
    d = json.loads(path.read_text())
    d.pop("config", None)
    return d


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", type=Path, required=True)
    ap.add_argument("--new", type=Path, default=Path(__file__).resolve().parents[1])
    ap.add_argument("--red-room", type=Path, help="a directory with demo0..4.csv, config.toml")
    ap.add_argument("--rounds", type=int, default=1, help="repeat each pair of runs")
    ap.add_argument("--old-cache", action="store_true",
                    help="give the old checkout a fresh compilation cache too (an old checkout "
                         "that has the cache feature; without this flag it runs with none)")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_cli_"))
    sys.path.insert(0, str(args.new))
    from cst_bayes.domains.synthetic import piecewise_linear, piecewise_linear_config

    for T in (1000, 10_000):
        piecewise_linear(T, seed=0)[0].to_csv(work / f"d{T}.csv", index=False)
    (work / "cfg.toml").write_text(piecewise_linear_config().to_toml())
    cases = [
        ("segment, 1,000-step CSV, 1 abstraction", ["segment", "d1000.csv", "--config",
                                                    "cfg.toml"], work, "<= 1.5 s"),
        ("segment --method exact, same CSV", ["segment", "d1000.csv", "--config", "cfg.toml",
                                              "--method", "exact"], work, "<= 2 s"),
    ]
    rr = args.red_room
    if rr is not None:
        cases += [
            ("segment, one Red Room demo (7 abstractions)",
             ["segment", "demo0.csv", "--config", "config.toml"], rr, "<= 2.5 s"),
            ("tree, five Red Room demos",
             ["tree", *[f"demo{i}.csv" for i in range(5)], "--config", "config.toml"], rr,
             "<= 6 s"),
        ]
    load0 = load_average()
    rows = []
    for name, argv, cwd, target in cases:
        times: dict[str, list[float]] = {"old": [], "new": []}
        outs = {}
        for _ in range(args.rounds):
            for which, repo in (("old", args.old), ("new", args.new)):
                cache = Path(tempfile.mkdtemp(dir=work)) if which == "new" or args.old_cache \
                    else None
                exe = str(repo / ".venv" / "bin" / "cst-bayes")
                out = work / f"{which}.json"
                for _run in range(2):
                    dt, _ = _timed([exe, *argv, "--out", str(out), "--quiet"], _env(cache), cwd)
                    times[which].append(dt)
                outs[which] = _parsed(out)
        same = _compare(outs["old"], outs["new"])
        rows.append((name, times, target, same))
        print(name, {k: [round(x, 2) for x in v] for k, v in times.items()}, same, flush=True)
    # the first segment() call in a fresh Python process, T = 10^4 (import excluded)
    times = {"old": [], "new": []}
    for _ in range(args.rounds):
        for which, repo in (("old", args.old), ("new", args.new)):
            cache = Path(tempfile.mkdtemp(dir=work)) if which == "new" or args.old_cache \
                else None
            code = FIRST_CALL.format(repo=str(repo), cfg=str(work / "cfg.toml"),
                                     csv=str(work / "d10000.csv"))
            for _run in range(2):
                _, out = _timed([str(repo / ".venv" / "bin" / "python"), "-c", code],
                                _env(cache), work)
                times[which].append(float(out.split()[-1]))
    rows.append(("first segment() in a fresh process, T = 10^4 (compile incl.)", times,
                 "<= 0.5 s warm cache", "-"))
    print(f"\nMachine: {cpu_model()}, {os.cpu_count()} logical CPUs; load average {load0} at "
          f"start, {load_average()} at end; Python {sys.version.split()[0]}. Each process run "
          f"twice in a row, {args.rounds} round(s), old = {args.old}, new = {args.new} (fresh "
          "compilation cache). Seconds; 'old/new' compares the second runs.\n")
    print("| what a user runs | old 1st | old 2nd | new 1st (cold cache) | new 2nd (warm) | "
          "old/new | target | output |")
    print("|---|---:|---:|---:|---:|---:|---|---|")
    for name, t, target, same in rows:
        o1, o2 = min(t["old"][0::2]), min(t["old"][1::2])
        n1, n2 = min(t["new"][0::2]), min(t["new"][1::2])
        print(f"| {name} | {o1:.2f} | {o2:.2f} | {n1:.2f} | {n2:.2f} | {o2 / n2:.2f}x | "
              f"{target} | {same} |")


if __name__ == "__main__":
    main()
