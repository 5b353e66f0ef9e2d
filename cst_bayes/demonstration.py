"""Demonstrations: a table of states, a reward column and an optional motor-mode column."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from cst_bayes.errors import DemonstrationError

__all__ = ["Demonstration"]


def _numeric(frame: pd.DataFrame, column: str, name: str) -> np.ndarray:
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
    def from_csv(
        cls, path: str | Path, reward: str = "reward", motor: str | None = None
    ) -> Demonstration:
        """Read a CSV file (header row, one row per step)."""
        path = Path(path)
        if not path.is_file():
            raise DemonstrationError(f"demonstration file {str(path)!r} does not exist")
        try:
            frame = pd.read_csv(path)
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
            raise DemonstrationError(f"{path}: malformed CSV: {exc}".splitlines()[0]) from exc
        if not isinstance(frame.index, pd.RangeIndex):  # pandas made the first column the index
            raise DemonstrationError(
                f"{path}: the data rows have more fields than the header's {len(frame.columns)} "
                "names; fix the header or the rows"
            )
        return cls(frame, reward=reward, motor=motor, name=path.stem)

    def to_dataframe(self) -> pd.DataFrame:
        return self.frame.copy()

    def __repr__(self) -> str:
        return (
            f"Demonstration({self.name!r}, steps={self.num_steps}, reward={self.reward!r}, "
            f"motor={self.motor!r})"
        )
