"""Execute the tutorial notebooks in place, so that they carry their outputs.

The docs site renders the notebooks with their stored outputs (text and PNG figures) and does
not execute them; this script is how those outputs are made. Run it with the repository's
environment, one notebook at a time or all of them in turn::

    .venv/bin/python notebooks/execute.py notebooks/your_data.ipynb
    .venv/bin/python notebooks/execute.py            # every notebooks/*.ipynb

Each notebook runs in a fresh ``python3`` kernel (the kernelspec of the interpreter running
this script, so the repository's ``.venv``) with ``notebooks/`` as its working directory,
JAX on the CPU, and figures drawn at :data:`FIGURE_DPI` dots per inch. A notebook is written
back only when every cell ran; an error names the notebook and the failing cell and leaves the
file as it was. Cell timing metadata is not recorded, so re-executing an unchanged notebook
changes only what its computations print.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

HERE = Path(__file__).resolve().parent
KERNEL = "python3"
"""The kernelspec every notebook runs in."""
TIMEOUT = 900
"""Seconds one cell may run (the test suite's nbmake timeout)."""
FIGURE_DPI = 80
"""Resolution of the stored figures: small files, still sharp on screen."""
MAX_OUTPUT_BYTES = 500_000
"""A notebook whose outputs exceed this is reported (the docs page would be heavy)."""


def notebooks(paths: Sequence[str]) -> list[Path]:
    """The notebooks to run: ``paths``, or every ``*.ipynb`` next to this script.

    Raises:
        SystemExit: a path is not an existing ``.ipynb`` file.
    """
    if not paths:
        return sorted(HERE.glob("*.ipynb"))
    out = []
    for p in map(Path, paths):
        if p.suffix != ".ipynb" or not p.is_file():
            raise SystemExit(f"execute.py: {str(p)!r} is not a notebook file (*.ipynb)")
        out.append(p.resolve())
    return out


@contextmanager
def kernel_environment() -> Iterator[None]:
    """Environment of the kernels: CPU JAX, the inline backend, figures at FIGURE_DPI."""
    saved = dict(os.environ)
    with tempfile.TemporaryDirectory(prefix="cst-notebooks-") as rc_dir:
        Path(rc_dir, "matplotlibrc").write_text(f"figure.dpi: {FIGURE_DPI}\n")
        os.environ["MATPLOTLIBRC"] = rc_dir
        os.environ.setdefault("JAX_PLATFORMS", "cpu")
        os.environ.pop("MPLBACKEND", None)  # the notebooks select the inline backend
        try:
            yield
        finally:
            os.environ.clear()
            os.environ.update(saved)


def output_bytes(nb) -> int:
    """Total size of a notebook's stored outputs (text and base64 images), in bytes."""
    import json

    return sum(len(json.dumps(o)) for cell in nb.cells for o in cell.get("outputs", ()))


def clean(nb) -> None:
    """Drop per-run noise: cell ids stay, timing and scroll metadata go."""
    for cell in nb.cells:
        for key in ("execution", "scrolled", "collapsed"):
            cell.metadata.pop(key, None)
    nb.metadata.pop("widgets", None)


def execute(path: Path, timeout: int = TIMEOUT) -> int:
    """Execute one notebook in place.

    Args:
        path: the ``.ipynb`` file.
        timeout: seconds one cell may run.

    Returns:
        The size of the stored outputs in bytes.

    Raises:
        nbclient.exceptions.CellExecutionError: a cell failed (the file is left unchanged).
    """
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=timeout, kernel_name=KERNEL, record_timing=False,
                            resources={"metadata": {"path": str(path.parent)}})
    with kernel_environment():
        client.execute()
    clean(nb)
    nbformat.validate(nb)
    nbformat.write(nb, path)
    return output_bytes(nb)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``execute.py [NOTEBOOK ...] [--timeout S]``; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="*", metavar="NOTEBOOK",
                        help="notebooks to execute (default: every notebooks/*.ipynb)")
    parser.add_argument("--timeout", type=int, default=TIMEOUT,
                        help=f"seconds one cell may run (default {TIMEOUT})")
    args = parser.parse_args(argv)
    from nbclient.exceptions import CellExecutionError

    status = 0
    for path in notebooks(args.paths):
        print(f"executing {path.name} ...", flush=True)
        try:
            size = execute(path, args.timeout)
        except CellExecutionError as exc:
            first = str(exc).strip().splitlines()[-1] if str(exc).strip() else repr(exc)
            print(f"{path.name}: a cell failed, notebook left unchanged: {first}",
                  file=sys.stderr)
            status = 1
            continue
        note = " (large: trim figures or printed tables)" if size > MAX_OUTPUT_BYTES else ""
        print(f"{path.name}: {size / 1000:.0f} kB of outputs{note}", flush=True)
    return status


if __name__ == "__main__":
    sys.exit(main())
