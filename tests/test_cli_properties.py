"""Property-based tests of ``cst-bayes segment`` and ``cst-bayes tree`` on generated inputs.

Every run of the command line, whatever its input, must end in one of two ways:

* status 0, and the output is valid JSON (strict RFC 8259: no ``NaN`` or ``Infinity``); for
  ``segment`` its segments tile the demonstration ``[0, T)``; with ``--quiet`` and ``--out``
  nothing is printed on stdout or stderr (``tree --help``: "print nothing on success"); warnings
  count as printed, since a console user sees them;
* status 2 with exactly one line on stderr (``cst-bayes...: error: ...``), no traceback, and no
  output file.

Either way the output directory holds no temporary file (``.*.tmp``) afterwards, and a file
that was there before a failed run is unchanged. An exception that escapes ``main`` is a
failure too: it is left to propagate so that Hypothesis reports each distinct raising line.

Inputs start from one small valid config and demonstration and get generated corruptions:
missing, extra, misspelled and retyped keys (strings for numbers, negative, zero, NaN, inf,
huge, subnormal), tables replaced by scalars or emptied, duplicated abstraction names, unknown
bases, bad ``ranges``, malformed TOML and non-UTF-8 bytes; CSVs with missing or duplicated
columns, non-numeric, non-finite or huge cells, ragged rows, stray bytes, empty or too short,
tab- or ``;``-separated, or starting like a Parquet file;
output paths in missing directories, with wrong suffixes, naming a directory or holding odd
characters.

Speed: the detectors compile once per distinct (T, feature shape, hyperparameters), since the
model and the detector settings are static ``jit`` arguments. Valid demonstrations therefore
have one of two lengths (:data:`LENGTHS`), every config has one of a few shapes, and the pools
of values that stay *valid* (and so compile) are small; each test has a fixed, derandomised
example budget.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, event, given, settings
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument

from cst_bayes.cli import main

pytestmark = pytest.mark.slow

LENGTHS = (12, 40)
"""The lengths of the valid demonstrations (each compiles the detectors once)."""

NAN, INF = float("nan"), float("inf")
HUGE_INT = 2**62
SUBNORMAL = 5e-324

TREE_CONFIG: dict[str, Any] = {
    "cst": {"expected_length": 150.0, "max_particles": 120, "resample_to": 60, "delta": 1e-4,
            "gamma": 1.0, "sigma2_v": 3600.0, "beta_v": 1e-6},
    "columns": {"reward": "signal"},
    "abstraction": [
        {"name": "on_x", "columns": ["x"], "basis": "polynomial", "order": 1},
        {"name": "on_z", "columns": ["z"], "basis": "fourier", "order": 1,
         "ranges": [[0.0, 1.0]]},
    ],
    "merge": {"order": 5, "delta": 1e-4, "sigma2_v": 250000.0, "beta_v": 1e-6},
}
"""A valid config: one polynomial and one Fourier abstraction, and a [merge] table for ``tree``.
Every optional value is its default, so that a corruption removing it (or the whole [cst] table)
reuses the compiled detectors."""

SEGMENT_CONFIG: dict[str, Any] = {k: v for k, v in TREE_CONFIG.items() if k != "merge"}
"""The same without [merge] (``segment`` would compute merge statistics with it)."""

COLUMNS = ("x", "z", "signal")


# -- writing inputs ---------------------------------------------------------------------------
def demo_rows(T: int, seed: int) -> list[list[str]]:
    """Header and ``T`` rows: ``x, z`` uniform in [0, 1], a signal that switches from a line in
    ``x`` to a line in ``z`` at ``T // 2``.

    Args:
        T: the number of rows.
        seed: the NumPy seed.

    Returns:
        The rows as lists of cell strings, header first.
    """
    rng = np.random.default_rng(seed)
    x, z = rng.uniform(0.0, 1.0, T), rng.uniform(0.0, 1.0, T)
    y = np.where(np.arange(T) < T // 2, 3.0 + 6.0 * x, -2.0 + 7.0 * z)
    y = y + 0.3 * rng.standard_normal(T)
    return [list(COLUMNS)] + [[repr(float(a)), repr(float(b)), repr(float(c))]
                              for a, b, c in zip(x, z, y, strict=True)]


def csv_bytes(rows: Sequence[Sequence[str]]) -> bytes:
    """Join rows with commas and newlines (no quoting: corruptions stay as written)."""
    return "".join(",".join(r) + "\n" for r in rows).encode()


def _key(k: str) -> str:
    bare = k and all(c.isalnum() or c in "_-" for c in k) and k.isascii()
    return k if bare else json.dumps(k)


def toml_value(v: Any) -> str:
    """One TOML value (inline tables for dicts; ``nan`` and ``inf`` as TOML spells them)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r}")


def toml_text(doc: dict[str, Any]) -> str:
    """Serialise any nesting of dicts, lists and scalars without validating it.

    Top-level scalars and arrays come first, then ``[table]`` sections, then arrays of tables
    (``[[name]]``), so that whatever a corruption put there is written as TOML.
    """
    def is_aot(v: Any) -> bool:
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)

    lines = [f"{_key(k)} = {toml_value(v)}" for k, v in doc.items()
             if not isinstance(v, dict) and not is_aot(v)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines += ["", f"[{_key(k)}]"] + [f"{_key(a)} = {toml_value(b)}" for a, b in v.items()]
    for k, v in doc.items():
        if is_aot(v):
            for table in v:
                lines += ["", f"[[{_key(k)}]]"]
                lines += [f"{_key(a)} = {toml_value(b)}" for a, b in table.items()]
    return "\n".join(lines) + "\n"


# -- running the command line and checking the property ---------------------------------------
@dataclass
class Outcome:
    """What one in-process run of the command line did."""

    argv: list[str]
    rc: int
    stdout: str
    stderr: str


def run_cli(argv: Sequence[Any]) -> Outcome:
    """Call ``cst_bayes.cli.main`` in-process, capturing stdout and stderr.

    Warnings are shown as a console user would see them (on stderr, every time), not turned
    into errors as the test configuration does elsewhere. Exceptions propagate.
    """
    argv = [str(a) for a in argv]
    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(argv)
    shown = "".join(warnings.formatwarning(w.message, w.category, w.filename, w.lineno)
                    for w in caught)
    return Outcome(argv, rc, out.getvalue(), shown + err.getvalue())


def _strict_json(text: str) -> Any:
    def reject(name: str) -> Any:
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=reject)


def _data_rows(path: Path) -> int:
    import pandas as pd

    return len(pd.read_csv(path))


SENTINEL = "keep.json"
"""A file placed in the output directory before each run; it must survive unchanged."""


def check_outcome(res: Outcome, out_dir: Path, out: Path | None, command: str,
                  demo: Path | None, quiet: bool, out_existed: bool = False) -> None:
    """Assert the property of the module docstring for one run.

    Args:
        res: the run.
        out_dir: the output directory (listed after the run).
        out: the ``--out`` path, or None when the JSON goes to stdout.
        command: ``"segment"`` or ``"tree"``.
        demo: for ``segment``, the demonstration (its row count is T).
        quiet: whether ``--quiet`` was given.
        out_existed: ``out`` held ``"old"`` before the run (a failed run must keep it).
    """
    ctx = (f"\nargv: {res.argv}\nrc: {res.rc}\nstderr: {res.stderr[:600]!r}"
           f"\nstdout: {res.stdout[:300]!r}")
    assert res.rc in (0, 2), f"unexpected exit status{ctx}"
    assert "Traceback" not in res.stderr, f"traceback on stderr{ctx}"
    names = sorted(p.name for p in out_dir.iterdir())
    temps = [n for n in names if n.startswith(".") and n.endswith(".tmp")]
    assert not temps, f"temporary file(s) {temps} left in the output directory{ctx}"
    assert (out_dir / SENTINEL).read_text() == "old", f"an unrelated file was changed{ctx}"
    if res.rc == 2:
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1, f"status 2 with {len(lines)} stderr lines, not one{ctx}"
        assert lines[0].startswith("cst-bayes") and ": error: " in lines[0], f"odd error{ctx}"
        assert res.stdout == "", f"status 2 printed on stdout{ctx}"
        kept = {SENTINEL}
        if out_existed and out is not None:
            assert out.read_text() == "old", f"a failed run changed the old {out.name}{ctx}"
            kept.add(out.name)
        elif out is not None and out.parent == out_dir:
            assert out.name not in names, f"a failed run left its output file {out.name}{ctx}"
        assert set(names) <= kept, f"a failed run left {names}{ctx}"
        return
    if quiet:
        assert res.stderr == "", f"--quiet success wrote on stderr{ctx}"
    if out is None:
        doc = _strict_json(res.stdout)
    else:
        assert out.is_file(), f"status 0 but {out} was not written{ctx}"
        if quiet:
            assert res.stdout == "", f"--quiet success printed on stdout{ctx}"
        try:
            doc = _strict_json(out.read_text())
        except ValueError as exc:
            raise AssertionError(f"status 0 but {out.name} is not valid JSON: {exc}{ctx}") from None
    if command == "segment":
        assert demo is not None
        T = _data_rows(demo)
        segs = [(s["start"], s["end"]) for s in doc["segments"]]
        bounds = [0] + [e for _, e in segs]
        assert segs and all(s == b and e > s for (s, e), b in zip(segs, bounds, strict=False)) \
            and segs[-1][1] == T, f"segments {segs} do not tile [0, {T}){ctx}"
    else:
        assert isinstance(doc.get("trees"), list), f"tree JSON has no 'trees' list{ctx}"


# -- config corruptions -------------------------------------------------------------------------
INVALID: list[Any] = ["", "1", -1, NAN, INF, -INF, [], [1], {}, {"a": 1}]
"""Values that no key accepts (wrong type, negative, non-finite): tried everywhere."""

# Values tried per key in the sweeps. A value that is still valid compiles the detectors anew
# (the hyperparameters are static jit arguments), so each pool holds few of them; none asks
# for a huge allocation (an order of 10^4 would need gigabytes). The noise prior is
# u = beta_v * sigma2_v: sigma2_v = 1e-305 (and [merge] 1e-303) make u subnormal, beta_v = 1e-310
# makes v subnormal, beta_v = 1e308 makes u overflow.
SEGMENT_POOLS: dict[tuple, list[Any]] = {
    ("cst", "expected_length"): [0, 0.5, 1e308, "20", True],
    ("cst", "max_particles"): [0, 1, 2, 1.5, 40.0, HUGE_INT, "40", True],
    ("cst", "resample_to"): [0, 120, 121, 2.0, "60"],
    ("cst", "delta"): [0, SUBNORMAL, -0.5, "0.01", True],
    ("cst", "gamma"): [1.01, "1", True],
    ("cst", "sigma2_v"): [0, SUBNORMAL, 1e-305, "3600"],
    ("cst", "beta_v"): [0, 1e-310, 1e308, "1e-6"],
    ("cst", "seed"): [1.5, 2**63 - 1, 2**63, -(2**63), "0", True],
    ("cst", "u"): [1.0],
    ("cst", "model"): ["nope", "bayes_linear", 3, ["bayes_linear"], {"name": "bayes_linear"}],
    ("cst", "resampler"): ["nope", "systematic", 3, ["systematic"]],
    ("columns", "reward"): ["nope", "x", 3, ["signal"]],
    ("columns", "motor"): ["nope", "x", 3, ["x"]],
    ("columns", "actions"): [["x"], ["nope"], "x", 3, 1.5, [1], [["x"]]],
    ("abstraction", 0, "name"): ["on_z", 3, ["a"]],
    ("abstraction", 0, "columns"): ["x", ["x", "x"], ["nope"], ["z"], ["x", 1]],
    ("abstraction", 0, "basis"): ["radial", "Polynomial", "fourier", "constant", 3,
                                  ["polynomial"], {"name": "polynomial"}],
    ("abstraction", 0, "order"): [0, 1.5, "1", True],
    ("abstraction", 0, "ranges"): [[[0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]], 3],
    ("abstraction", 0, "clip"): [True, "yes", 1],
    ("abstraction", 0, "motor"): ["m", 3, ["m"]],
    ("abstraction", 1, "name"): ["on_x"],
    ("abstraction", 1, "basis"): ["polynomial", "constant", ["fourier"]],
    ("abstraction", 1, "order"): [0, 1.5],
    ("abstraction", 1, "ranges"): [
        [[1.0, 0.0]], [[0.0, 0.0]], [[0.0, NAN]], [[0.0, INF]], [[0.0, 1.0], [0.0, 1.0]],
        [0.0, 1.0], [[0.0, 1.0, 2.0]], [["a", "b"]], [["0", "1"]], "0,1", 3, True,
        [[-1e308, 1e308]], [[0.0, SUBNORMAL]], [[0, 1]], [[-1.0, 2.0]], [{}], [[[0.0], [1.0]]],
    ],
    ("abstraction", 1, "clip"): [True, "yes"],
}
TREE_POOLS: dict[tuple, list[Any]] = {
    ("merge", "order"): [0, 1.5, "2"],
    ("merge", "delta"): [0, SUBNORMAL, "0.01"],
    ("merge", "sigma2_v"): [0, SUBNORMAL, 1e-303, "0.09"],
    ("merge", "beta_v"): [0, "10"],
    ("merge", "u"): [1.0],
    ("merge", "alignment_variance"): [0, 1.0, SUBNORMAL, 1e308, "1"],
    ("merge", "wait_tolerance"): [0.0, 1e308, "0.1"],
    ("merge", "excise_waits"): [False, "yes", 1],
    ("merge", "overlap"): ["boxes", "bounding_box", 3, ["bounding_box"]],
    ("merge", "policy_order"): [2, 1.5, "5"],
    ("merge", "policy_folds"): [1, 1000, "10"],
    ("abstraction", 1, "ranges"): [[[-1e308, 1e308]], [[-1.0, 2.0]]],  # the overlap test reads them
}
POLICY_KEYS = ("policy_order", "policy_folds")
"""Merge keys that only matter with action columns (``--actions``)."""

TYPOS = ["expected_lenght", "max_particle", "sigma_v", "beta", "deltaa", "Gamma", "seeds",
         "rewards", "motors", "action", "colums", "bases", "oder", "range", "clipp",
         "alignment", "wait", "policy_fold", ""]
WHOLE_TABLE_VALUES: list[Any] = [3, "ab", [1, 2], [], {}, [{}], [{"a": 1, "b": 2}], True]
TABLES = ("cst", "columns", "merge", "abstraction")
REQUIRED = {("cst", "sigma2_v"), ("cst", "beta_v"), ("columns", "reward"),
            ("abstraction", 0, "name"), ("abstraction", 0, "columns"),
            ("abstraction", 0, "basis"), ("abstraction", 1, "name"),
            ("abstraction", 1, "columns"), ("abstraction", 1, "basis"),
            ("abstraction", 1, "ranges"), ("merge", "sigma2_v"), ("merge", "beta_v")}
"""Keys whose removal is an error (removing an optional key gives a default, which compiles)."""

Op = tuple[str, tuple, Any]


def _paths(doc: dict[str, Any]) -> list[tuple]:
    """Every ``(table, key)`` and ``("abstraction", i, key)`` path in ``doc``."""
    out: list[tuple] = []
    for t, v in doc.items():
        if isinstance(v, dict):
            out += [(t, k) for k in v]
        elif isinstance(v, list):
            out += [(t, i, k) for i, a in enumerate(v) if isinstance(a, dict) for k in a]
    return out


def _container(doc: dict[str, Any], path: tuple) -> dict[str, Any] | None:
    node: Any = doc
    for part in path[:-1]:
        if isinstance(node, dict) and isinstance(part, str) and part in node:
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and part < len(node):
            node = node[part]
        else:
            return None
    return node if isinstance(node, dict) else None


def _typo(key: str, how: int) -> str:
    return [key[1:], key + key[-1], key.upper(), key[:1] + "_" + key[1:]][how % 4]


def apply_config_ops(base: dict[str, Any], ops: Sequence[Op]) -> dict[str, Any]:
    """A deep copy of ``base`` with ``ops`` applied in order; an op whose target an earlier op
    removed is skipped.

    Ops: ``("set", path, value)``, ``("delete", path, None)``, ``("rename", path, new_key)``,
    ``("add", (*table, key), value)`` (an empty table path adds a top-level key),
    ``("table", (name,), value)`` (replace a whole table), ``("dup_name", (), None)`` (the
    second abstraction takes the first one's name), ``("empty", ("abstraction", i), None)``.
    """
    doc = copy.deepcopy(base)
    for kind, path, value in ops:
        abstractions = doc.get("abstraction")
        if kind == "table":
            doc[path[0]] = copy.deepcopy(value)
        elif kind == "dup_name":
            if isinstance(abstractions, list) and len(abstractions) > 1 \
                    and all(isinstance(a, dict) for a in abstractions[:2]):
                abstractions[1]["name"] = abstractions[0].get("name", "on_x")
        elif kind == "empty":
            if isinstance(abstractions, list) and path[1] < len(abstractions):
                abstractions[path[1]] = {}
        elif kind == "add" and len(path) == 1:
            doc[path[0]] = copy.deepcopy(value)
        else:
            table = _container(doc, path)
            if table is None:
                continue
            key = path[-1]
            if kind in ("set", "add"):
                table[key] = copy.deepcopy(value)
            elif key in table:
                old = table.pop(key)
                if kind == "rename":
                    table[value] = old
    return doc


@st.composite
def invalid_config_op(draw: st.DrawFn, base: dict[str, Any]) -> Op:
    """A corruption of ``base`` that never yields a valid config with new hyperparameters: an
    invalid value, a required key removed or misspelled, an unknown key, a retyped or emptied
    table, duplicated abstraction names."""
    kind = draw(st.sampled_from(["set", "set", "delete", "rename", "add", "table", "dup_name",
                                 "empty"]))
    paths = _paths(base)
    if kind == "set":
        return kind, draw(st.sampled_from(paths)), draw(st.sampled_from(INVALID))
    if kind in ("delete", "rename"):
        path = draw(st.sampled_from([p for p in paths if p in REQUIRED]))
        return kind, path, _typo(str(path[-1]), draw(st.integers(0, 3)))
    if kind == "add":
        table = draw(st.sampled_from([p[:-1] for p in paths if len(p) > 1]))
        name = draw(st.sampled_from(TYPOS) | st.text("abcdefgh_", min_size=1, max_size=6))
        return kind, (*table, name), draw(st.sampled_from([1.0, "x", True, [1], {"a": 1}]))
    if kind == "table":
        return kind, (draw(st.sampled_from(TABLES)),), draw(st.sampled_from(WHOLE_TABLE_VALUES))
    if kind == "empty":
        return kind, ("abstraction", draw(st.integers(0, 1))), None
    return kind, (), None


def _sweep_cases(base: dict[str, Any], pools: dict[tuple, list[Any]],
                 tables: Sequence[str]) -> list[Any]:
    """One ``pytest.param`` per single corruption of ``base``: every pool value and every
    :data:`INVALID` value on its key, every key deleted and misspelled, unknown keys, each of
    ``tables`` replaced by each of :data:`WHOLE_TABLE_VALUES`."""
    def ident(v: Any) -> str:
        text = repr(v).encode("ascii", "backslashreplace").decode()
        return text if len(text) <= 24 else text[:21] + "..."

    cases = []
    for path, pool in pools.items():
        name = ".".join(str(p) for p in path)
        values = list(pool) + [v for v in INVALID if path[-1] in ("delta", "columns", "order",
                                                                 "name", "reward")]
        for value in values:
            cases.append(pytest.param([("set", path, value)], id=f"{name}={ident(value)}"))
    for path in _paths(base):
        if path[0] not in tables:
            continue
        name = ".".join(str(p) for p in path)
        cases.append(pytest.param([("delete", path, None)], id=f"delete {name}"))
        cases.append(pytest.param([("rename", path, _typo(str(path[-1]), 1))],
                                  id=f"misspell {name}"))
    for table in tables:
        target = ("abstraction", 0) if table == "abstraction" else (table,)
        cases.append(pytest.param([("add", (*target, "colour"), 1.0)], id=f"extra key {table}"))
        cases += [pytest.param([("table", (table,), v)], id=f"{table}={ident(v)}")
                  for v in WHOLE_TABLE_VALUES]
    if "abstraction" in tables:
        cases.append(pytest.param([("dup_name", (), None)], id="duplicate abstraction name"))
        cases += [pytest.param([("empty", ("abstraction", i), None)], id=f"empty abstraction {i}")
                  for i in (0, 1)]
        cases.append(pytest.param([("add", ("zone",), {"a": 1})], id="unknown top-level table"))
    return cases


# -- CSV corruptions ------------------------------------------------------------------------------
CELL_VALUES = ["abc", "", "nan", "NaN", "inf", "-inf", "1e400", "1e300", "-1e300", "1e150",
               "True", "0x10", "\x00", "1,2", '"', "1e-320", "99999999999999999999999",
               " 0.5 ", "1_000", "0.5.5", "\u00e9", "2.0", "-0.0"]
WHOLE_FILES = ["empty", "blank", "header_only", "one_row", "bom", "crlf", "semicolon", "tab",
               "spaces", "nonutf8_header", "index_column", "quoted", "parquet_bytes"]
BAD_BYTES = [b"\xff", b"\xc3", b"\xfe\xff", b"\x00", b"\r", b'"', b",", b"\n"]
CsvOp = tuple


@st.composite
def csv_op(draw: st.DrawFn) -> CsvOp:
    """One corruption of the demonstration, applied by :func:`corrupt_csv`."""
    kind = draw(st.sampled_from(["cell", "cell", "cell", "drop_col", "rename_col", "ragged",
                                 "whole", "bytes"]))
    if kind == "cell":
        return kind, draw(st.integers(0, 11)), draw(st.sampled_from(COLUMNS)), \
            draw(st.sampled_from(CELL_VALUES))
    if kind == "drop_col":
        return kind, draw(st.sampled_from(COLUMNS))
    if kind == "rename_col":
        return kind, draw(st.sampled_from(COLUMNS)), \
            draw(st.sampled_from(["x", "z", "signal", "", " x", "X", "x.1", "Unnamed: 0"]))
    if kind == "ragged":
        return kind, draw(st.integers(-1, 11)), draw(st.sampled_from([-2, -1, 1, 2]))
    if kind == "whole":
        return kind, draw(st.sampled_from(WHOLE_FILES))
    return kind, draw(st.floats(0.0, 1.0)), draw(st.sampled_from(BAD_BYTES))


def corrupt_csv(rows: list[list[str]], ops: Sequence[CsvOp]) -> bytes:
    """The demonstration with ``ops`` applied, as bytes.

    Ops: ``("cell", i, column, text)`` (data row ``i``), ``("drop_col", column)``,
    ``("rename_col", column, new)``, ``("ragged", i, k)`` (row ``i``, -1 the header, gets ``k``
    more fields or ``-k`` fewer), ``("whole", kind)`` (see :data:`WHOLE_FILES`) and
    ``("bytes", where, data)`` (insert at a fraction of the length); the last two act on the
    text after the others.
    """
    rows = [list(r) for r in rows]
    text_ops: list[CsvOp] = []
    for op in ops:
        kind = op[0]
        if kind == "cell":
            _, i, col, value = op
            if col in rows[0] and 1 + i < len(rows):
                j = rows[0].index(col)
                if j < len(rows[1 + i]):
                    rows[1 + i][j] = value
        elif kind == "drop_col":
            if op[1] in rows[0]:
                j = rows[0].index(op[1])
                rows = [r[:j] + r[j + 1:] for r in rows]
        elif kind == "rename_col":
            if op[1] in rows[0]:
                rows[0][rows[0].index(op[1])] = op[2]
        elif kind == "ragged":
            i, k = op[1], op[2]
            if 1 + i < len(rows):
                r = rows[1 + i]
                rows[1 + i] = r + ["1.0"] * k if k > 0 else r[:k]
        else:
            text_ops.append(op)
    data = csv_bytes(rows)
    for op in text_ops:
        if op[0] == "bytes":
            pos = int(op[1] * len(data))
            data = data[:pos] + op[2] + data[pos:]
        else:
            data = _whole_file(data, op[1])
    return data


def _whole_file(data: bytes, what: str) -> bytes:
    lines = data.split(b"\n")
    if what == "empty":
        return b""
    if what == "blank":
        return b"\n\n \n"
    if what == "header_only":
        return lines[0] + b"\n"
    if what == "one_row":
        return b"\n".join(lines[:2]) + b"\n"
    if what == "bom":
        return b"\xef\xbb\xbf" + data
    if what == "crlf":
        return data.replace(b"\n", b"\r\n")
    if what == "semicolon":
        return data.replace(b",", b";")
    if what == "tab":
        return data.replace(b",", b"\t")
    if what == "parquet_bytes":  # a Parquet file's magic bytes, without its suffix
        return b"PAR1" + data
    if what == "spaces":
        return data.replace(b",", b" , ")
    if what == "nonutf8_header":  # "x\xe9": Latin-1, not UTF-8
        return lines[0].replace(b"x", b"x\xe9", 1) + b"\n" + b"\n".join(lines[1:])
    if what == "index_column":  # every data row one field longer than the header
        return b"\n".join([lines[0]] + [b"7," + ln for ln in lines[1:] if ln]) + b"\n"
    assert what == "quoted"
    return b"\n".join(b",".join(b'"' + c + b'"' for c in ln.split(b",")) if ln else ln
                      for ln in lines)


CSV_SWEEP = (
    [pytest.param([("cell", 3, c, v)], id=f"{c}[3]={v!r}") for c in COLUMNS for v in CELL_VALUES]
    + [pytest.param([("whole", w)], id=w) for w in WHOLE_FILES]
    + [pytest.param([("drop_col", c)], id=f"drop {c}") for c in COLUMNS]
    + [pytest.param([("rename_col", "z", n)], id=f"rename z to {n!r}")
       for n in ("x", "signal", "", "Z")]
    + [pytest.param([("ragged", i, k)], id=f"row {i} {k:+d} fields")
       for i in (-1, 0, 5, 11) for k in (-1, 1)]
    + [pytest.param([("bytes", f, b)], id=f"bytes {b!r} at {f}")
       for f in (0.0, 0.5) for b in BAD_BYTES]
)


# -- TOML byte corruptions ------------------------------------------------------------------------
@st.composite
def toml_bytes_op(draw: st.DrawFn) -> tuple:
    """One byte-level corruption of the serialised config."""
    kind = draw(st.sampled_from(["truncate", "insert", "insert", "dup_line", "drop_line",
                                 "replace"]))
    where = draw(st.floats(0.0, 1.0))
    if kind == "insert":
        return kind, where, draw(st.sampled_from(
            [b"\xff", b"\xfe", b"\xc3\x28", b"\x00", b"\xef\xbb\xbf", b"[", b"]", b"=", b'"',
             b"'", b"\n[cst]\n", b"\n[[abstraction]]\n", b"#", b"\\", b"\t", b"\r"]))
    if kind == "replace":
        return kind, where, draw(st.sampled_from([(b"=", b":"), (b"[", b"("), (b'"', b"'"),
                                                  (b".", b","), (b"\n", b" ")]))
    return kind, where, None


def corrupt_toml(data: bytes, ops: Sequence[tuple]) -> bytes:
    """Apply byte-level ``ops`` (truncate, insert, duplicate or drop a line, replace the next
    occurrence of a byte string) at fractions of the length."""
    for kind, where, arg in ops:
        lines = data.split(b"\n")
        i = min(int(where * len(lines)), len(lines) - 1)
        pos = int(where * len(data))
        if kind == "truncate":
            data = data[:pos]
        elif kind == "insert":
            data = data[:pos] + arg + data[pos:]
        elif kind == "dup_line":
            data = b"\n".join(lines[:i + 1] + [lines[i]] + lines[i + 1:])
        elif kind == "drop_line":
            data = b"\n".join(lines[:i] + lines[i + 1:])
        else:
            old, new = arg
            at = data.find(old, pos)
            if at >= 0:
                data = data[:at] + new + data[at + len(old):]
    return data


# -- one run ------------------------------------------------------------------------------------
@dataclass
class Case:
    """Inputs of one run, written to a fresh directory by :func:`run_case`.

    Attributes:
        command: ``"segment"`` or ``"tree"``.
        config: the config file's bytes.
        demos: each demonstration's bytes (files ``demo0.csv``, ``demo1.csv``, ...).
        method: ``--method``.
        quiet: pass ``--quiet``.
        out_name: the ``--out`` file name, or None for none (``segment`` prints the JSON).
        out_dir: the directory of ``--out``: ``"out"`` (exists) or ``"missing"``.
        seed: ``--seed``, or None.
        actions: ``--actions``, or None.
        same_stem: put the demonstrations in separate folders under one file name.
        out_exists: write ``"old"`` to the ``--out`` file before the run.
    """

    command: str
    config: bytes
    demos: list[bytes]
    method: str = "online"
    quiet: bool = True
    out_name: str | None = "result.json"
    out_dir: str = "out"
    seed: int | None = None
    actions: str | None = None
    same_stem: bool = False
    out_exists: bool = False


def run_case(case: Case) -> Outcome:
    """Write the inputs, run the command line once and check the property."""
    with tempfile.TemporaryDirectory(prefix="cst_prop_") as tmp:
        root = Path(tmp)
        src, out_dir = root / "in", root / "out"
        src.mkdir()
        out_dir.mkdir()
        (out_dir / SENTINEL).write_text("old")
        cfg = src / "cfg.toml"
        cfg.write_bytes(case.config)
        demos = []
        for i, data in enumerate(case.demos):
            folder = src / f"d{i}" if case.same_stem else src
            folder.mkdir(exist_ok=True)
            path = folder / ("demo.csv" if case.same_stem else f"demo{i}.csv")
            path.write_bytes(data)
            demos.append(path)
        out = None
        argv: list[Any] = [case.command, *demos, "--config", cfg, "--method", case.method]
        if case.out_name is not None:
            out = root / case.out_dir / case.out_name
            argv += ["--out", out]
            if case.out_exists:
                out.write_text("old")
        if case.quiet:
            argv.append("--quiet")
        if case.seed is not None:
            argv += ["--seed", case.seed]
        if case.actions is not None:
            argv += ["--actions", case.actions]
        res = run_cli(argv)
        with contextlib.suppress(InvalidArgument):  # outside @given there are no events
            event(f"{case.command}: status {res.rc}")
        check_outcome(res, out_dir, out, case.command,
                      demos[0] if case.command == "segment" else None, case.quiet,
                      out_existed=case.out_exists and out is not None)
        return res


def valid_demo(T: int, seed: int = 0) -> bytes:
    """A valid demonstration of length ``T``."""
    return csv_bytes(demo_rows(T, seed))


def config_bytes(base: dict[str, Any], ops: Sequence[Op] = ()) -> bytes:
    """``base`` with ``ops`` applied, as TOML."""
    return toml_text(apply_config_ops(base, ops)).encode()


PROPERTY = settings(deadline=None, derandomize=True, database=None,
                    phases=[Phase.explicit, Phase.generate, Phase.shrink],
                    suppress_health_check=[HealthCheck.too_slow])
"""Fixed examples (derandomised, no example database), shrunk on failure, no explain phase."""
METHODS = st.sampled_from(["online", "online", "exact"])
"""``--method``; :func:`_method` keeps ``exact`` to T = 40 (one compilation fewer)."""


def _method(method: str, T: int) -> str:
    return method if T == 40 else "online"


# -- segment ------------------------------------------------------------------------------------
def test_the_base_inputs_are_valid():
    """The starting points of every corruption run (and compile the detectors once)."""
    for T, method in [(12, "online"), (40, "online"), (40, "exact")]:
        run_case(Case("segment", config_bytes(SEGMENT_CONFIG), [valid_demo(T)], method))
    res = run_case(Case("tree", config_bytes(TREE_CONFIG), [valid_demo(40), valid_demo(40, 1)]))
    assert res.rc == 0


@pytest.mark.parametrize("ops", _sweep_cases(SEGMENT_CONFIG, SEGMENT_POOLS,
                                             ("cst", "columns", "abstraction")))
def test_segment_config_sweep(ops):
    """Every single corruption of the config, one at a time."""
    run_case(Case("segment", config_bytes(SEGMENT_CONFIG, ops), [valid_demo(40)]))


@settings(PROPERTY, max_examples=150)
@given(ops=st.lists(invalid_config_op(SEGMENT_CONFIG), min_size=1, max_size=3),
       T=st.sampled_from(LENGTHS), method=METHODS)
def test_segment_config_combinations(ops, T, method):
    """Several corruptions at once: still one line, status 2."""
    run_case(Case("segment", config_bytes(SEGMENT_CONFIG, ops), [valid_demo(T)],
                  _method(method, T)))


@settings(PROPERTY, max_examples=60)
@given(ops=st.lists(toml_bytes_op(), min_size=1, max_size=3))
def test_segment_malformed_toml_bytes(ops):
    """Truncated TOML, stray and non-UTF-8 bytes, duplicated and dropped lines."""
    run_case(Case("segment", corrupt_toml(config_bytes(SEGMENT_CONFIG), ops), [valid_demo(40)]))


@pytest.mark.parametrize("ops", CSV_SWEEP)
def test_segment_csv_sweep(ops):
    """Every single corruption of the demonstration, one at a time."""
    demo = corrupt_csv(demo_rows(40, 0), ops)
    run_case(Case("segment", config_bytes(SEGMENT_CONFIG), [demo]))


@settings(PROPERTY, max_examples=80)
@given(ops=st.lists(csv_op(), min_size=1, max_size=4), T=st.sampled_from(LENGTHS),
       method=METHODS)
def test_segment_csv_combinations(ops, T, method):
    """Several corruptions of the demonstration at once, at both lengths."""
    demo = corrupt_csv(demo_rows(T, 0), ops)
    run_case(Case("segment", config_bytes(SEGMENT_CONFIG), [demo], _method(method, T)))


# -- tree ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("ops", _sweep_cases(TREE_CONFIG, TREE_POOLS, ("merge",)))
def test_tree_merge_sweep(ops):
    """Every single corruption of the [merge] table (with action columns where it matters)."""
    uses_actions = any(op[0] == "set" and op[1][-1] in POLICY_KEYS for op in ops)
    run_case(Case("tree", config_bytes(TREE_CONFIG, ops), [valid_demo(40), valid_demo(40, 1)],
                  actions="x" if uses_actions else None))


@settings(PROPERTY, max_examples=20)
@given(config_ops=st.lists(invalid_config_op(TREE_CONFIG), max_size=2),
       csv_ops=st.lists(csv_op(), max_size=2),
       actions=st.sampled_from([None, None, ",", "nope", "x,nope"]),
       same_stem=st.sampled_from([False, False, False, True]), method=METHODS)
def test_tree_combinations(config_ops, csv_ops, actions, same_stem, method):
    """A corrupted config and first demonstration, bad --actions, repeated file stems."""
    demos = [corrupt_csv(demo_rows(40, 0), csv_ops), valid_demo(40, 1)]
    run_case(Case("tree", config_bytes(TREE_CONFIG, config_ops), demos, method, actions=actions,
                  same_stem=same_stem))


def test_tree_with_action_columns():
    """Ridge policies are fitted (``--actions``): still nothing on stderr with --quiet."""
    run_case(Case("tree", config_bytes(TREE_CONFIG), [valid_demo(40), valid_demo(40, 1)],
                  actions="x,signal"))


# -- output paths and flags ---------------------------------------------------------------------
OUT_NAMES = ["result.json", "result.JSON", "result.txt", "result", ".json", "result.json.tmp",
             "with space.json", "new\nline.json", "nul\x00.json", "\u00e9t\u00e9.json",
             "a" * 300 + ".json", "../out/result.json"]


@pytest.mark.parametrize("where", ["out", "missing"])
@pytest.mark.parametrize("name", OUT_NAMES, ids=[ascii(n)[:20] for n in OUT_NAMES])
@pytest.mark.parametrize("command", ["segment", "tree"])
def test_output_paths(command, name, where):
    """``--out`` with a wrong suffix, odd characters, too long, or in a missing directory."""
    base = SEGMENT_CONFIG if command == "segment" else TREE_CONFIG
    demos = [valid_demo(40)] if command == "segment" else [valid_demo(40), valid_demo(40, 1)]
    run_case(Case(command, config_bytes(base), demos, out_name=name, out_dir=where))


@pytest.mark.parametrize("seed", [0, 7, 2**63 - 1, -1, 2**63, 2**64])
@pytest.mark.parametrize("command", ["segment", "tree"])
def test_seed_flag(command, seed):
    """``--seed`` in and out of range (the online detector's PRNG key is 64 bits)."""
    base = SEGMENT_CONFIG if command == "segment" else TREE_CONFIG
    demos = [valid_demo(40)] if command == "segment" else [valid_demo(40), valid_demo(40, 1)]
    run_case(Case(command, config_bytes(base), demos, seed=seed))


@settings(PROPERTY, max_examples=24)
@given(command=st.sampled_from(["segment", "tree"]), broken=st.booleans(),
       quiet=st.booleans(), to_stdout=st.booleans(), out_exists=st.booleans())
def test_failed_runs_keep_old_outputs_and_print_one_line(command, broken, quiet, to_stdout,
                                                         out_exists):
    """With and without --quiet, to a file (new or replacing an old one) or, for segment, to
    stdout; good input or bad: a failed run keeps the old output, a good one replaces it."""
    base = SEGMENT_CONFIG if command == "segment" else TREE_CONFIG
    ops = [("set", ("columns", "reward"), "nope")] if broken else []
    demos = [valid_demo(40)] if command == "segment" else [valid_demo(40), valid_demo(40, 1)]
    out_name = None if to_stdout and command == "segment" else "result.json"
    run_case(Case(command, config_bytes(base, ops), demos, quiet=quiet, out_name=out_name,
                  out_exists=out_exists))


@pytest.mark.parametrize("command", ["segment", "tree"])
def test_out_naming_a_directory(command, tmp_path):
    """``--out`` names an existing directory: status 2, one line, the directory untouched."""
    base = SEGMENT_CONFIG if command == "segment" else TREE_CONFIG
    (tmp_path / "out" / "dir.json").mkdir(parents=True)
    (tmp_path / "cfg.toml").write_bytes(config_bytes(base))
    demos = []
    for i in range(1 if command == "segment" else 2):
        demos.append(tmp_path / f"demo{i}.csv")
        demos[-1].write_bytes(valid_demo(40, i))
    res = run_cli([command, *demos, "--config", tmp_path / "cfg.toml",
                   "--out", tmp_path / "out" / "dir.json", "--quiet"])
    assert res.rc == 2 and len(res.stderr.strip().splitlines()) == 1, res
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["dir.json"]
    assert not any((tmp_path / "out" / "dir.json").iterdir()), res
