"""Checks a core-only install of cst-bayes (no extras), run by ``./run core-check``.

Run with the Python of a fresh virtual environment where only ``pip install .`` was done, from a
directory outside the repository. It checks that no extra came with the core, that nothing named
``models`` or ``abstractions`` is importable, that a CSV is segmented through the command line
and the Python API, and that commands needing an extra exit 2 with one line naming it.
Exits non-zero on the first failure.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

CLI = [sys.executable, "-m", "cst_bayes.cli"]
CONFIG = {"cst": {"gamma": 0.0},
          "abstraction": [{"name": "level", "columns": [], "basis": "constant"}]}


def fail(message: str) -> None:
    print(f"core-check: FAILED: {message}", file=sys.stderr)
    sys.exit(1)


def run(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, timeout=600)


def main() -> None:
    where = Path.cwd()
    if (where / "cst_bayes").exists():
        fail("run me outside the repository, so that the installed package is tested")
    extras = [m for m in ("pybullet", "dask", "distributed", "pyarrow", "numpyro", "arviz",
                          "pynball_rl", "pygame") if importlib.util.find_spec(m) is not None]
    if extras:
        fail(f"the core install pulled optional packages: {extras}")
    generic = [m for m in ("models", "abstractions") if importlib.util.find_spec(m) is not None]
    if generic:
        fail(f"top-level packages with generic names are importable: {generic}")

    rng = np.random.default_rng(0)
    signal = np.repeat([0.0, 3.0, -1.0], 200) + rng.normal(0.0, 1.0, 600)
    pd.DataFrame({"reward": signal}).to_csv(where / "signal.csv", index=False)
    import tomli_w

    (where / "config.toml").write_text(tomli_w.dumps(CONFIG))

    cli = run([*CLI, "segment", "signal.csv", "--config", "config.toml", "--out", "chain.json",
               "--plot", "chain.png"])
    if cli.returncode != 0:
        fail(f"cst-bayes segment exited {cli.returncode}: {cli.stderr.strip()}")
    chain = json.loads((where / "chain.json").read_text())
    if len(chain["segments"]) != 3 or not (where / "chain.png").stat().st_size:
        fail(f"cst-bayes segment: {len(chain['segments'])} segments (want 3) or no figure")
    if "sigma2_v" not in chain["config"]["cst"]:
        fail("the chain does not record the estimated noise prior")

    import cst_bayes

    api = cst_bayes.segment(pd.read_csv(where / "signal.csv"), where / "config.toml")
    if [s.start for s in api] != [s["start"] for s in chain["segments"]]:
        fail(f"the API and the CLI disagree: {api!r} vs {chain['segments']}")

    for args, extra in ((["red-room", "--out", "rr"], "sim"),
                        (["corridor", "--out", "cor"], "sim"),
                        (["segment-many", "signal.csv", "--config", "config.toml",
                          "--out", "many"], "dask")):
        res = run([*CLI, *args])
        lines = res.stderr.strip().splitlines()
        want = f'pip install "cst-bayes[{extra}]"'
        if res.returncode != 2 or len(lines) != 1 or want not in lines[0]:
            fail(f"cst-bayes {args[0]} without the {extra!r} extra: exit {res.returncode}, "
                 f"stderr {res.stderr!r} (want exit 2 and one line naming {want})")
        if any((where / d).exists() for d in ("rr", "cor", "many")):
            fail(f"cst-bayes {args[0]} wrote output although it could not run")
    print(f"core-check: OK on Python {sys.version.split()[0]} (cst-bayes "
          f"{cst_bayes.__version__}): segment CLI and API, 3 segments; red-room, corridor and "
          "segment-many name their extras")


if __name__ == "__main__":
    main()
