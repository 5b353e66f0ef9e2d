"""Demonstrations: a table of states, a reward column and an optional motor-mode column.

:meth:`Demonstration.read` reads a file in either format (:data:`SUFFIXES`): CSV
(comma-separated UTF-8 text with a header row) or Parquet (``.parquet``, with the ``parquet``
extra). Every command and :mod:`cst_bayes.distributed` read files through it. pandas is
imported when a table is built or read, so that importing this module (for :data:`SUFFIXES`,
say) stays cheap.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cst_bayes.errors import DemonstrationError, require_extra

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["PARQUET_MAGIC", "SUFFIXES", "Demonstration"]

SUFFIXES = (".csv", ".parquet")
"""The demonstration file formats, by suffix (:meth:`Demonstration.read`)."""

PARQUET_MAGIC = b"PAR1"
"""The four bytes a Parquet file starts (and ends) with."""

_SNIFF_BYTES = 1 << 16
"""How much of a file is looked at before it is parsed."""


def _numeric(frame: pd.DataFrame, column: str, name: str) -> np.ndarray:
    import pandas as pd

    col = frame[column]
    values = pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        row = int(bad[0])
        raw = col.iloc[row]
        what = "non-numeric" if pd.isna(values[row]) and not pd.isna(raw) else "non-finite"
        if isinstance(raw, float) and np.isnan(raw):
            what = "NaN"
        raise DemonstrationError(
            f"{name}: column {column!r} has a {what} value {raw!r} at row {row} "
            f"({bad.size} bad value(s) in that column); clean or drop those rows"
        )
    return values


def _existing_file(path: str | Path) -> Path:
    path = Path(path)
    if path.is_dir():
        raise DemonstrationError(f"demonstration {str(path)!r} is a directory, not a file")
    if not path.is_file():
        raise DemonstrationError(f"demonstration file {str(path)!r} does not exist")
    return path


def _is_binary(data: bytes) -> bool:
    """Whether ``data`` looks like binary rather than text: a NUL byte, or more than 2% of
    control characters other than tab, newline, carriage return and form feed."""
    if b"\x00" in data:
        return True
    controls = sum(data.count(bytes([c])) for c in range(32) if c not in (9, 10, 12, 13))
    return controls > 0.02 * max(len(data), 1)


def _not_utf8(path: Path, exc: UnicodeDecodeError) -> str:
    byte = exc.object[exc.start:exc.start + 1].hex()
    return (f"{path}: not UTF-8 text (byte 0x{byte} at offset {exc.start}); save the file as "
            "UTF-8")


def _check_text(path: Path, reward: str) -> int:
    """Refuse a file that is not comma-separated UTF-8 text, naming what it is; return the
    number of ``#`` comment lines before the header."""
    with open(path, "rb") as fh:
        head = fh.read(_SNIFF_BYTES)
    if head.startswith(PARQUET_MAGIC):
        raise DemonstrationError(f"{path}: a Parquet file, not CSV text; name it "
                                 f"{path.stem}.parquet")
    if _is_binary(head):
        raise DemonstrationError(f"{path}: not a text file (binary data); a demonstration is a "
                                 f"CSV ({SUFFIXES[0]}, comma-separated text) or a Parquet file "
                                 f"({SUFFIXES[1]})")
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 3:  # not just a character cut at the end of the sample
            raise DemonstrationError(_not_utf8(path, exc)) from exc
        text = head[:exc.start].decode("utf-8")
    lines = text.removeprefix("\ufeff").splitlines()
    skip = next((i for i, line in enumerate(lines) if not line.startswith("#")), len(lines))
    if skip < len(lines):
        _check_delimiter(path, lines[skip], reward)
    return skip


def _check_delimiter(path: Path, header: str, reward: str) -> None:
    """Refuse a tab- or ``;``-separated header that has no reward column as a comma-separated
    field."""
    if reward in (f.strip().strip('"').strip() for f in header.split(",")):
        return
    for sep, name in (("\t", "tab"), (";", "';'")):
        if sep in header:
            raise DemonstrationError(
                f"{path}: looks {name}-separated (no reward column {reward!r}; the header is "
                f"{header[:60]!r}): the CSV must be comma-separated")


class Demonstration:
    """One demonstration trajectory.

    Args:
        frame: one row per step: state columns, a reward column, optionally a motor column.
        reward: name of the reward column.
        motor: name of the motor-mode column (values are labels such as ``"torso"``), or None.
        name: a label used in messages and results (a file stem, say).

    Raises:
        DemonstrationError: a missing column, a non-numeric or non-finite reward, a missing
            motor label, or fewer than two rows. State columns are checked when an
            abstraction reads them (:meth:`states`).
    """

    def __init__(
        self,
        frame: pd.DataFrame,
        reward: str = "reward",
        motor: str | None = None,
        name: str = "demonstration",
    ) -> None:
        import pandas as pd

        if not isinstance(frame, pd.DataFrame):
            raise DemonstrationError(f"{name}: expected a pandas DataFrame, got {type(frame)}")
        for role, col in (("reward", reward), ("motor", motor)):
            if col is not None and col not in frame.columns:
                raise DemonstrationError(
                    f"{name}: {role} column {col!r} is missing; columns are {list(frame.columns)}"
                )
        if len(frame) < 2:
            raise DemonstrationError(
                f"{name}: a demonstration needs at least 2 rows, got {len(frame)}"
            )
        self.frame = frame.reset_index(drop=True)
        self.reward = reward
        self.motor = motor
        self.name = name
        self.rewards = _numeric(self.frame, reward, name)
        if motor is not None:
            modes = self.frame[motor]
            missing = np.flatnonzero(modes.isna().to_numpy())
            if missing.size:
                raise DemonstrationError(
                    f"{name}: motor column {motor!r} is empty at row {int(missing[0])}"
                )
            self.motor_modes = modes.astype(str).to_numpy()
        else:
            self.motor_modes = None

    @property
    def num_steps(self) -> int:
        return len(self.frame)

    def __len__(self) -> int:
        return self.num_steps

    def states(self, columns: Sequence[str]) -> np.ndarray:
        """The ``(T, d)`` float array of ``columns``; errors name the column and row."""
        missing = [c for c in columns if c not in self.frame.columns]
        if missing:
            raise DemonstrationError(
                f"{self.name}: column(s) {missing} missing; columns are {list(self.frame.columns)}"
            )
        if not columns:
            return np.zeros((self.num_steps, 0))
        return np.stack([_numeric(self.frame, c, self.name) for c in columns], axis=1)

    @classmethod
    def read(
        cls, path: str | Path, reward: str = "reward", motor: str | None = None
    ) -> Demonstration:
        """Read a demonstration file in the format its suffix names: ``.parquet`` is Parquet
        (:meth:`from_parquet`), anything else comma-separated text (:meth:`from_csv`). Its
        name is the file stem.

        Raises:
            DemonstrationError: a missing, unreadable or malformed file (one line naming the
                file and what is wrong with it).
            MissingExtraError: a Parquet file without pyarrow installed.
        """
        path = Path(path)
        if path.suffix.lower() == ".parquet":
            return cls.from_parquet(path, reward=reward, motor=motor)
        return cls.from_csv(path, reward=reward, motor=motor)

    @classmethod
    def from_csv(
        cls, path: str | Path, reward: str = "reward", motor: str | None = None
    ) -> Demonstration:
        """Read a CSV file: UTF-8 text, comma-separated, a header row, one row per step.
        Lines starting with ``#`` before the header are comments and skipped.

        The file is checked before it is parsed, so that a wrong file is named for what it is:
        a Parquet file (without its ``.parquet`` suffix), a binary file, text that is not
        UTF-8. A file whose header has no reward column but holds a tab or ``;`` is refused as
        tab- (or ``;``-) separated rather than read with a guessed delimiter: such files often
        write decimals with a comma (``0,5``), which no delimiter guess reads as numbers, and
        one format keeps a file reading the same in every command and in the Python API.

        Raises:
            DemonstrationError: naming the file and the problem.
        """
        import pandas as pd

        path = _existing_file(path)
        skip = _check_text(path, reward)
        try:
            frame = pd.read_csv(path, skiprows=skip)
        except UnicodeDecodeError as exc:
            raise DemonstrationError(_not_utf8(path, exc)) from exc
        except (pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
            raise DemonstrationError(f"{path}: malformed CSV: {exc}".splitlines()[0]) from exc
        if not isinstance(frame.index, pd.RangeIndex):  # pandas made the first column the index
            raise DemonstrationError(
                f"{path}: the data rows have more fields than the header's {len(frame.columns)} "
                "names; fix the header or the rows"
            )
        return cls(frame, reward=reward, motor=motor, name=path.stem)

    @classmethod
    def from_parquet(
        cls, path: str | Path, reward: str = "reward", motor: str | None = None
    ) -> Demonstration:
        """Read a Parquet file (one row per step, the columns a CSV would have); needs pyarrow
        (``pip install "cst-bayes[parquet]"``).

        Raises:
            DemonstrationError: a missing file, or one that is not Parquet (naming the file).
            MissingExtraError: pyarrow is not installed.
        """
        import pandas as pd

        path = _existing_file(path)
        require_extra("pyarrow", "parquet", "reading Parquet demonstrations")
        with open(path, "rb") as fh:
            magic = fh.read(len(PARQUET_MAGIC))
        if magic != PARQUET_MAGIC:
            raise DemonstrationError(f"{path}: not a Parquet file (it does not start with "
                                     f"{PARQUET_MAGIC!r}); a CSV file must be named .csv")
        try:
            frame = pd.read_parquet(path)
        except Exception as exc:  # noqa: BLE001 - pyarrow raises several types for a bad file
            raise DemonstrationError(
                f"{path}: malformed Parquet file: {exc}".splitlines()[0]) from exc
        return cls(frame.reset_index(drop=True), reward=reward, motor=motor, name=path.stem)

    def to_dataframe(self) -> pd.DataFrame:
        return self.frame.copy()

    def __repr__(self) -> str:
        return (
            f"Demonstration({self.name!r}, steps={self.num_steps}, reward={self.reward!r}, "
            f"motor={self.motor!r})"
        )
