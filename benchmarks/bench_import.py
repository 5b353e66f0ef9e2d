"""Import cost of cst_bayes: wall time of fresh processes, measured side by side.

Four commands run as fresh processes, interleaved round-robin (one untimed warm-up round, so
that bytecode is cached, then ``--rounds`` timed rounds):

* ``python -c "import jax"`` (the floor: cst_bayes needs jax),
* ``python -c "import cst_bayes"``,
* ``python -c "from cst_bayes import segment"``,
* ``cst-bayes --help`` (the console script next to the interpreter, else
  ``python -m cst_bayes.cli --help``).

For each it reports the median and minimum wall time, whether anything was written on stderr
(pybullet prints a banner when imported), and which heavy modules the same statement leaves in
``sys.modules`` (:data:`HEAVY`, checked in a separate process). The headline is
``cst_bayes - jax`` (target: <= 0.3 s). ``-X importtime`` then lists the ten imports of
``import cst_bayes`` with the largest cumulative time, and the ten costliest third-party imports
made directly by cst_bayes modules (which module pulls in sklearn, pandas, ...).

Only ``import cst_bayes``, ``from cst_bayes import segment`` and the command line are used, so
the script does not depend on the package's internal layout.

Usage: ``python benchmarks/bench_import.py [--rounds 7] [--no-importtime]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

HEAVY = ("sklearn", "numpyro", "arviz", "pybullet", "matplotlib", "scipy.signal", "pandas")
"""Modules that ``import cst_bayes`` should not need to load."""

TARGET_S = 0.3
"""Budget for ``import cst_bayes`` on top of ``import jax`` (seconds)."""

MARKER = "@@heavy="


@dataclass
class Case:
    """One command to time.

    Attributes:
        label: the row name.
        argv: the command line.
        probe: Python statements doing the same thing in-process, for the heavy-module check.
        times: wall times of the timed rounds (seconds).
        stderr: the first line any run wrote on stderr ("" if none did).
        heavy: the :data:`HEAVY` modules loaded by ``probe``.
    """

    label: str
    argv: list[str]
    probe: str
    times: list[float] = field(default_factory=list)
    stderr: str = ""
    heavy: list[str] | str = field(default_factory=list)


def cases(python: str) -> list[Case]:
    """The four commands, with the interpreter ``python``."""
    script = Path(python).with_name("cst-bayes")
    if script.is_file() and os.access(script, os.X_OK):
        cli, cli_label = [str(script), "--help"], "cst-bayes --help"
    else:
        cli, cli_label = [python, "-m", "cst_bayes.cli", "--help"], "python -m cst_bayes.cli --help"
    cli_probe = ("import contextlib, io\nfrom cst_bayes.cli import main\n"
                 "with contextlib.redirect_stdout(io.StringIO()):\n    main(['--help'])")
    return [
        Case('python -c "import jax"', [python, "-c", "import jax"], "import jax"),
        Case('python -c "import cst_bayes"', [python, "-c", "import cst_bayes"],
             "import cst_bayes"),
        Case('python -c "from cst_bayes import segment"',
             [python, "-c", "from cst_bayes import segment"], "from cst_bayes import segment"),
        Case(cli_label, cli, cli_probe),
    ]


def child_env() -> dict[str, str]:
    """The environment of every child: CPU-only jax and a non-interactive matplotlib backend,
    as ``./run`` sets them."""
    env = dict(os.environ)
    env.setdefault("JAX_PLATFORMS", "cpu")
    env.setdefault("MPLBACKEND", "Agg")
    return env


def time_once(case: Case, env: dict[str, str]) -> float:
    """Run ``case`` once; record its stderr; return its wall time."""
    t0 = time.perf_counter()
    proc = subprocess.run(case.argv, capture_output=True, text=True, env=env, check=False)
    dt = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{case.label} exited {proc.returncode}: {proc.stderr.strip()[-500:]}")
    if proc.stderr.strip() and not case.stderr:
        case.stderr = proc.stderr.strip().splitlines()[0]
    return dt


def heavy_modules(python: str, case: Case, env: dict[str, str]) -> list[str] | str:
    """The :data:`HEAVY` modules left in ``sys.modules`` by ``case.probe`` (a fresh process)."""
    code = (f"{case.probe}\nimport sys\n"
            f"print({MARKER!r} + ','.join(sorted(m for m in {HEAVY!r} if m in sys.modules)))")
    proc = subprocess.run([python, "-c", code], capture_output=True, text=True, env=env,
                          check=False)
    for line in proc.stdout.splitlines():
        if line.startswith(MARKER):
            found = line[len(MARKER):]
            return found.split(",") if found else []
    return f"probe failed: {proc.stderr.strip()[-200:]}"


def importtime(python: str, env: dict[str, str]) -> list[tuple[int, int, str, str]]:
    """``-X importtime`` of ``import cst_bayes``: every import as ``(cumulative_us, self_us,
    name, importer)``, where ``importer`` is the module whose import triggered it ("" for the
    top level)."""
    proc = subprocess.run([python, "-X", "importtime", "-c", "import cst_bayes"],
                          capture_output=True, text=True, env=env, check=False)
    parsed = []
    for line in proc.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        parts = line[len("import time:"):].split("|")
        try:
            self_us, cum_us = int(parts[0]), int(parts[1])
        except ValueError:  # the header line
            continue
        name = parts[2].rstrip()
        depth = (len(name) - len(name.lstrip(" "))) // 2
        parsed.append((cum_us, self_us, name.strip(), depth))
    # importtime prints children before their parent: walk backwards to see parents first
    rows, stack = [], []
    for cum_us, self_us, name, depth in reversed(parsed):
        del stack[depth:]
        rows.append((cum_us, self_us, name, stack[-1] if stack else ""))
        stack.append(name)
    return rows


def _print_importtime(rows: list[tuple[int, int, str, str]], top: int = 10) -> None:
    print('\nTop-10 cumulative imports of `python -X importtime -c "import cst_bayes"`:')
    print("| cumulative (s) | self (s) | module | imported by |")
    print("|---:|---:|---|---|")
    for cum, own, name, parent in sorted(rows, reverse=True)[:top]:
        print(f"| {cum / 1e6:.3f} | {own / 1e6:.3f} | `{name}` | {parent or '-'} |")
    ours = [r for r in rows if r[3].startswith("cst_bayes") and not r[2].startswith("cst_bayes")]
    print("\nTop-10 imports made directly by cst_bayes modules (third-party cost):")
    print("| cumulative (s) | module | imported by |")
    print("|---:|---|---|")
    for cum, _, name, parent in sorted(ours, reverse=True)[:top]:
        print(f"| {cum / 1e6:.3f} | `{name}` | {parent} |")


def machine() -> str:
    """CPU model, core count, load average, Python version and platform."""
    from _machine import cpu_model, load_average

    return (f"{cpu_model()}, {os.cpu_count()} logical CPUs, load average {load_average()}, "
            f"Python {platform.python_version()}, {platform.system()}")


def _fmt_heavy(heavy: list[str] | str) -> str:
    if isinstance(heavy, str):
        return heavy
    return ", ".join(heavy) if heavy else "-"


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7, help="timed rounds (default 7)")
    ap.add_argument("--python", default=sys.executable, help="interpreter (default: this one)")
    ap.add_argument("--no-importtime", action="store_true", help="skip the -X importtime list")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error("--rounds must be >= 1")

    env = child_env()
    todo = cases(args.python)
    print(f"Machine: {machine()}")
    print(f"Interpreter: {args.python}; {args.rounds} timed rounds after one warm-up, "
          f"interleaved; JAX_PLATFORMS={env['JAX_PLATFORMS']}\n")
    for case in todo:  # warm-up: bytecode caches, page cache
        time_once(case, env)
    for _ in range(args.rounds):
        for case in todo:
            case.times.append(time_once(case, env))
    for case in todo:
        case.heavy = heavy_modules(args.python, case, env)

    width = max(len(c.label) for c in todo)
    print(f"| {'process':{width}} | median (s) | min (s) | heavy modules imported | stderr |")
    print(f"|{'-' * (width + 2)}|-----------:|--------:|---|---|")
    for c in todo:
        err = repr(c.stderr[:60]) if c.stderr else "-"
        print(f"| {c.label:{width}} | {statistics.median(c.times):10.3f} | {min(c.times):7.3f} "
              f"| {_fmt_heavy(c.heavy)} | {err} |")

    jax_case, pkg = todo[0], todo[1]
    d_med = statistics.median(pkg.times) - statistics.median(jax_case.times)
    d_min = min(pkg.times) - min(jax_case.times)
    verdict = "within" if d_med <= TARGET_S else "OVER"
    print(f"\ncst_bayes - jax: median {d_med:+.3f} s, min {d_min:+.3f} s "
          f"(target <= {TARGET_S} s: {verdict} target)")
    for c in todo[2:]:
        print(f"{c.label} - jax: median "
              f"{statistics.median(c.times) - statistics.median(jax_case.times):+.3f} s")

    if not args.no_importtime:
        _print_importtime(importtime(args.python, env))
    return 0


if __name__ == "__main__":
    sys.exit(main())
