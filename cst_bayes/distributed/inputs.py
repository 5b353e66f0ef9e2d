"""The demonstrations of a run: files, directories and globs expanded; one file read.

A demonstration is a CSV or a Parquet file, read by
:meth:`cst_bayes.demonstration.Demonstration.read` (as ``cst-bayes segment`` reads it). Its
name, used in outputs and in the seed rule, is its file stem, so two inputs with the same stem
are refused before any work.
"""

from __future__ import annotations

import glob
from collections.abc import Sequence
from pathlib import Path

from cst_bayes.demonstration import SUFFIXES
from cst_bayes.errors import ConfigError

__all__ = ["SUFFIXES", "expand_inputs", "num_rows", "read_demo"]


def _supported(path: Path) -> bool:
    return path.suffix.lower() in SUFFIXES


def expand_inputs(specs: Sequence[str | Path]) -> list[Path]:
    """Every demonstration file named by ``specs``, sorted by name, each once.

    A spec is a file, a directory (its ``*.csv`` and ``*.parquet`` files, not recursive) or a
    glob pattern (``*``, ``?``, ``[``; ``**`` recurses), whose matches are kept when they are
    demonstration files.

    Raises:
        ConfigError: a spec matches nothing, a file has an unsupported extension, or two files
            share a stem (their outputs would collide).
    """
    found: dict[Path, None] = {}
    for spec in specs:
        text = str(spec)
        path = Path(text)
        if path.is_dir():
            hits = sorted(p for p in path.iterdir() if p.is_file() and _supported(p))
        elif path.is_file():
            if not _supported(path):
                raise ConfigError(f"demonstration {text!r}: unsupported extension "
                                  f"{path.suffix!r}; use one of {list(SUFFIXES)}")
            hits = [path]
        elif glob.has_magic(text):
            hits = sorted(Path(p) for p in glob.glob(text, recursive=True)
                          if Path(p).is_file() and _supported(Path(p)))
        else:
            raise ConfigError(f"demonstration {text!r} does not exist")
        if not hits:
            raise ConfigError(f"{text!r} matches no demonstration file ({', '.join(SUFFIXES)})")
        found.update(dict.fromkeys(hits))
    stems: dict[str, Path] = {}
    for path in found:
        other = stems.setdefault(path.stem, path)
        if other != path:
            raise ConfigError(f"demonstrations {str(other)!r} and {str(path)!r} share the name "
                              f"{path.stem!r}, so their outputs would collide; rename one")
    return sorted(found, key=lambda p: (p.stem, str(p)))


def num_rows(path: Path) -> int:
    """The number of steps of a demonstration file, cheaply (Parquet metadata, or the CSV's line
    count less the header); 0 when the file cannot be read (reading it reports why)."""
    try:
        if path.suffix.lower() == ".parquet":
            import pyarrow.parquet as pq

            return int(pq.ParquetFile(path).metadata.num_rows)
        with open(path, "rb") as fh:
            data = fh.read()
        return max(0, data.count(b"\n") - 1 + (not data.endswith(b"\n") and bool(data)))
    except Exception:  # noqa: BLE001 - a bad file is reported when it is read
        return 0


def read_demo(path: str | Path, config):
    """Read one demonstration (CSV or Parquet, by suffix) with the config's reward and motor
    columns: :meth:`~cst_bayes.demonstration.Demonstration.read`.

    Raises:
        DemonstrationError: a missing or malformed file (one line, naming the file).
        MissingExtraError: a Parquet file without pyarrow.
    """
    from cst_bayes.demonstration import Demonstration

    return Demonstration.read(path, reward=config.reward_column, motor=config.motor_column)
