"""Writing results: validated output paths, atomic writes, figures as bytes.

Every output path is checked before any work (:func:`check_output_path`), and every file is
written through a temporary file in the target directory renamed into place
(:func:`atomic_write`), so no run leaves a half-written file. A command writes its results once
they are all computed (:func:`write_all`), so bad input or a failed computation leaves no output
behind. A figure is the exception: it is drawn after the result it shows has been written, so
that a figure that fails never costs the result (:mod:`cst_bayes.cli.files`).
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from cst_bayes.errors import ConfigError

__all__ = ["PLOT_SUFFIXES", "atomic_write", "check_output_path", "figure_bytes", "write_all"]

PLOT_SUFFIXES = (".png", ".pdf", ".svg")
"""The figure formats the commands write."""


def check_output_path(path: str | Path, suffixes: Sequence[str] | None = None) -> Path:
    """Validate an output path before any work: its directory exists and the suffix is known.

    Raises:
        ConfigError: naming the path and the problem.
    """
    if "\x00" in str(path):
        raise ConfigError(f"output {str(path)!r}: a file name cannot contain a NUL byte")
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"output {str(path)!r}: directory {str(parent)!r} does not exist")
    if path.is_dir():
        raise ConfigError(f"output {str(path)!r} is a directory; give a file name")
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise ConfigError(f"output {str(path)!r}: unsupported extension {path.suffix!r}; "
                          f"use one of {list(suffixes)}")
    return path


def atomic_write(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` atomically: a temporary file in the same directory, flushed
    to disk, then renamed over ``path`` (``os.replace``). On failure nothing is left behind.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> atomic_write(d / "out.txt", "hello").read_text()
    'hello'
    >>> sorted(p.name for p in d.iterdir())
    ['out.txt']
    """
    path = Path(path)
    payload = data.encode() if isinstance(data, str) else bytes(data)
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".",
                               prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def write_all(outputs: Iterable[tuple[Path, str | bytes]]) -> list[Path]:
    """Write every ``(path, payload)`` with :func:`atomic_write`; returns the paths written."""
    return [atomic_write(path, payload) for path, payload in outputs]


def figure_bytes(fig: Any, path: str | Path, dpi: int = 120) -> bytes:
    """Render a matplotlib figure in the format of ``path``'s suffix and close it."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format=Path(path).suffix.lstrip(".").lower(), dpi=dpi)
    finally:
        plt.close(fig)
    return buf.getvalue()
