"""Pinball maps: pynball-rl's TOML format, read, validated and turned into arrays.

The format (pynball-rl 1.0.2, ``configs/*.toml``)::

    seed = 12345          # pynball-rl seeds Python's ``random`` with it (start choice, noise)
    step_duration = 20    # inner steps per step
    drag = 0.995          # velocity factor applied after every step
    stddev_x = 0.0        # std. dev. of the Gaussian noise added to a thrust's x impulse
    stddev_y = 0.0
    allow_noop = true     # 5 actions (true) or 4
    [ball]
    starts = [[0.055, 0.95]]   # one or more start positions (velocity zero)
    radius = 0.015
    [target]
    location = [0.5, 0.06]
    radius = 0.04
    [[obstacles]]              # one table per polygon; the last vertex joins the first
    points = [[0.0, 0.0], [0.0, 0.01], [1.0, 0.01], [1.0, 0.0]]

The board is the unit square. pynball-rl ignores keys it does not know; here an unknown key is
an error naming it (a typo such as ``stddevx`` would otherwise silently mean "no noise").

**Bad maps** raise :class:`PinballMapError` naming the table, the index and the fix:

* an *open polygon*: fewer than 3 vertices, a repeated vertex (a zero-length edge: polygons close
  implicitly, so a ring that repeats its first vertex at the end is also rejected, where
  pynball-rl fails an assertion mid-episode), or all vertices on one line (no interior, so no
  closed region);
* a start whose ball (circle of ``[ball] radius``) is off the board, overlaps an obstacle's
  edges or lies inside an obstacle (a start on the target is allowed: pynball-rl's
  ``corridor_2d`` map has one; its first step ends the episode);
* a target whose circle is not inside the board.

Self-intersecting polygons are accepted: the collision rule only uses edges, and the shipped
maps' drawing of some obstacles crosses itself.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cst_bayes.errors import ConfigError

__all__ = ["PinballMapError", "PinballMap", "MapArrays", "load_map", "parse_map", "map_path",
           "SHIPPED_MAPS"]

SHIPPED_MAPS = ("hard", "hard_two_starts")
"""Maps shipped in ``cst_bayes/domains/pinball/data`` (``map_path(name)``)."""

_TOP = ("seed", "step_duration", "drag", "stddev_x", "stddev_y", "allow_noop", "ball", "target",
        "obstacles")
_BALL = ("starts", "radius")
_TARGET = ("location", "radius")
_OBSTACLE = ("points",)


class PinballMapError(ConfigError):
    """A Pinball map is malformed: unknown key, open polygon, start in an obstacle, target off
    the board."""


class MapArrays(NamedTuple):
    """A map as padded arrays for the simulator (``O`` obstacles, ``E`` = most edges of one).

    Edge ``j`` of obstacle ``o`` runs from vertex ``j`` to vertex ``j - 1`` (vertex ``-1`` is
    the last), pynball-rl's order; every derived quantity is computed once here in float64 with
    the same operations the oracle uses, so the simulator's comparisons see the same numbers.

    Attributes:
        p0: ``(O, E, 2)`` edge start (vertex ``j``).
        d: ``(O, E, 2)`` edge direction, vertex ``j - 1`` minus vertex ``j``.
        a: ``(O, E)`` squared edge length ``dx**2 + dy**2``.
        normal: ``(O, E, 2)`` unit normal ``(dy, -dx) / |d|``.
        parallel: ``(O, E, E)`` ``parallel[o, j, k]``: edge ``k``'s direction is exactly
            parallel to edge ``j``'s (the cross product is exactly zero).
        mask: ``(O, E)`` real edges (False: padding).
        bounds: ``(O, 4)`` ``min_x, min_y, max_x, max_y``, starting from 1, 1, 0, 0 as the
            oracle does.
        target: ``(2,)`` the target's centre.
        target_radius: the target's radius.
        radius: the ball's radius.
        drag: velocity factor after each step.
        stddev: ``(2,)`` thrust noise standard deviations.
        edge_obstacle: ``(F,)`` obstacle of each of the ``F`` real edges, flattened in
            (obstacle, edge) order; ``edge_p0``, ``edge_d``, ``edge_a``, ``edge_normal``: those
            edges' ``p0``, ``d``, ``a``, ``normal``.
        cell_edges: ``(G*G, K)`` the edges (flat indices, in order) that a ball starting a step
            in grid cell ``g`` can touch during that step (:func:`candidate_edges`), padded.
        cell_mask: ``(G*G, K)`` real entries of ``cell_edges``.
        cell_same: ``(G*G, K, K)`` ``[g, k, l]``: entry ``l`` comes before entry ``k`` and is an
            edge of the same obstacle.
        cell_parallel: ``(G*G, K, K)`` ``cell_same`` and the two edges exactly parallel.
    """

    p0: np.ndarray
    d: np.ndarray
    a: np.ndarray
    normal: np.ndarray
    parallel: np.ndarray
    mask: np.ndarray
    bounds: np.ndarray
    target: np.ndarray
    target_radius: np.ndarray
    radius: np.ndarray
    drag: np.ndarray
    stddev: np.ndarray
    edge_obstacle: np.ndarray
    edge_p0: np.ndarray
    edge_d: np.ndarray
    edge_a: np.ndarray
    edge_normal: np.ndarray
    cell_edges: np.ndarray
    cell_mask: np.ndarray
    cell_same: np.ndarray
    cell_parallel: np.ndarray

    @property
    def grid(self) -> int:
        """``G``: the candidate grid has ``G x G`` cells over the unit square."""
        return int(round(self.cell_edges.shape[0] ** 0.5))


@dataclasses.dataclass(frozen=True)
class PinballMap:
    """A validated Pinball map.

    Attributes:
        obstacles: each polygon's vertices, ``(n_i, 2)``.
        starts: ``(S, 2)`` start positions.
        radius: the ball's radius.
        target: the target's centre.
        target_radius: the target's radius.
        step_duration: inner steps per step.
        drag: velocity factor after each step.
        stddev: thrust noise standard deviations (x, y).
        allow_noop: whether the no-op action is available.
        seed: the map's ``seed`` (pynball-rl seeds ``random`` with it).
        source: where the map came from (a path or ``"<text>"``), for messages.
    """

    obstacles: tuple[np.ndarray, ...]
    starts: np.ndarray
    radius: float
    target: tuple[float, float]
    target_radius: float
    step_duration: int = 20
    drag: float = 0.995
    stddev: tuple[float, float] = (0.0, 0.0)
    allow_noop: bool = True
    seed: int = 42
    source: str = "<map>"

    @property
    def num_actions(self) -> int:
        """5 with the no-op, else 4 (actions 0..3: +x, +y, -x, -y; 4: no-op)."""
        return 5 if self.allow_noop else 4

    def arrays(self, grid: int = 25) -> MapArrays:
        """The padded arrays of :class:`MapArrays` (NumPy float64), with a ``grid x grid``
        candidate-edge index."""
        n_obs = len(self.obstacles)
        E = max(len(p) for p in self.obstacles)
        p0 = np.zeros((n_obs, E, 2))
        d = np.zeros((n_obs, E, 2))
        a = np.zeros((n_obs, E))
        normal = np.zeros((n_obs, E, 2))
        parallel = np.zeros((n_obs, E, E), bool)
        mask = np.zeros((n_obs, E), bool)
        bounds = np.zeros((n_obs, 4))
        for o, pts in enumerate(self.obstacles):
            pts = [(float(x), float(y)) for x, y in pts]
            n = len(pts)
            dirs = []
            for j in range(n):
                (x0, y0), (x1, y1) = pts[j], pts[j - 1]
                dx, dy = x1 - x0, y1 - y0
                dirs.append((dx, dy))
                p0[o, j] = x0, y0
                d[o, j] = dx, dy
                a[o, j] = dx**2 + dy**2
                nx, ny = dy, -dx
                norm = math.sqrt(nx * nx + ny * ny)
                normal[o, j] = nx / norm, ny / norm
                mask[o, j] = True
            for j in range(n):
                for k in range(n):
                    parallel[o, j, k] = dirs[k][0] * dirs[j][1] == dirs[k][1] * dirs[j][0]
            bounds[o] = (min([1.0] + [x for x, _ in pts]), min([1.0] + [y for _, y in pts]),
                         max([0.0] + [x for x, _ in pts]), max([0.0] + [y for _, y in pts]))
        eo, ej = np.nonzero(mask)
        cells, cmask, same, par = candidate_edges(self, eo, ej, parallel, grid)
        return MapArrays(p0, d, a, normal, parallel, mask, bounds, np.array(self.target, float),
                         np.float64(self.target_radius), np.float64(self.radius),
                         np.float64(self.drag), np.array(self.stddev, float),
                         eo.astype(np.int32), p0[eo, ej], d[eo, ej], a[eo, ej], normal[eo, ej],
                         cells, cmask, same, par)

    def with_starts(self, starts: Sequence[Sequence[float]]) -> PinballMap:
        """The same map with other start positions (validated)."""
        starts = _points("[ball] starts", starts, min_len=1)
        new = dataclasses.replace(self, starts=starts)
        _check_starts(new)
        return new

    def to_toml(self) -> str:
        """The map in pynball-rl's TOML format (:func:`parse_map` reads it back)."""
        import tomli_w

        doc = {"seed": self.seed, "step_duration": self.step_duration, "drag": self.drag,
               "stddev_x": self.stddev[0], "stddev_y": self.stddev[1],
               "allow_noop": self.allow_noop,
               "ball": {"starts": self.starts.tolist(), "radius": self.radius},
               "target": {"location": list(self.target), "radius": self.target_radius},
               "obstacles": [{"points": p.tolist()} for p in self.obstacles]}
        return tomli_w.dumps(doc)


def _segments_meet_boxes(p: np.ndarray, q: np.ndarray, lo: np.ndarray,
                         hi: np.ndarray) -> np.ndarray:
    """``(C, F)``: segment ``p[f] q[f]`` meets box ``[lo[c], hi[c]]`` (Liang-Barsky clipping,
    vectorised)."""
    d = (q - p)[None]  # (1, F, 2)
    p = p[None]
    lo, hi = lo[:, None], hi[:, None]  # (C, 1, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (lo - p) / d
        tb = (hi - p) / d
    flat = d == 0.0
    inside = (p >= lo) & (p <= hi)
    t_in = np.where(flat, -np.inf, np.minimum(ta, tb))
    t_out = np.where(flat, np.inf, np.maximum(ta, tb))
    t0 = np.maximum(0.0, t_in.max(axis=2))
    t1 = np.minimum(1.0, t_out.min(axis=2))
    return (t0 <= t1) & np.all(~flat | inside, axis=2)


def candidate_edges(m: PinballMap, eo: np.ndarray, ej: np.ndarray, parallel: np.ndarray,
                    grid: int):
    """For each cell of a ``grid x grid`` partition of the unit square, the edges a ball that
    starts a step in the cell can touch during the step.

    A step moves the ball at most ``(step_duration + 1)`` inner moves (one bonus move) of
    ``|v| radius / step_duration`` with ``|v| <= sqrt 2`` (both components are clipped to
    [-1, 1] before moving, and bounces keep the speed), and a collision needs the edge within
    ``radius`` of the ball (pynball-rl's tolerances add at most 1e-9 relative); so every edge
    within ``radius + sqrt(2) radius (sd + 1) / sd + 1e-6`` of the cell is a candidate (tested
    conservatively: the edge meets the cell grown by that margin on every side). The
    simulator tests only these, in the original order, so its decisions are the brute-force
    ones (tests/domains/test_pinball_sim.py checks both against pynball-rl).

    Returns:
        ``cell_edges, cell_mask, cell_same, cell_parallel`` of :class:`MapArrays`.
    """
    r = m.radius
    margin = r + math.sqrt(2.0) * r * (m.step_duration + 1) / m.step_duration + 1e-6
    h = 1.0 / grid
    g = np.arange(grid) * h
    gx, gy = np.meshgrid(g, g)  # row-major: cell index gy * grid + gx
    lo = np.stack([gx.ravel(), gy.ravel()], axis=1) - margin
    hi = lo + h + 2 * margin
    p = np.array([m.obstacles[o][j] for o, j in zip(eo, ej, strict=True)])
    q = np.array([m.obstacles[o][j - 1] for o, j in zip(eo, ej, strict=True)])
    meets = _segments_meet_boxes(p, q, lo, hi)
    lists = [np.nonzero(row)[0].tolist() for row in meets]
    K = max(1, max(len(c) for c in lists))
    C = len(lists)
    cells = np.zeros((C, K), np.int32)
    cmask = np.zeros((C, K), bool)
    same = np.zeros((C, K, K), bool)
    par = np.zeros((C, K, K), bool)
    for g, near in enumerate(lists):
        cells[g, :len(near)] = near
        cmask[g, :len(near)] = True
        for k, f in enumerate(near):
            for l_, f2 in enumerate(near[:k]):
                if eo[f2] == eo[f]:
                    same[g, k, l_] = True
                    par[g, k, l_] = parallel[eo[f], ej[f], ej[f2]]
    return cells, cmask, same, par


def map_path(name: str) -> Path:
    """Path of a shipped map (:data:`SHIPPED_MAPS`)."""
    if name not in SHIPPED_MAPS:
        raise PinballMapError(f"no shipped Pinball map named {name!r}; shipped: "
                              f"{list(SHIPPED_MAPS)} (or give a path to a TOML map)")
    return Path(str(resources.files("cst_bayes.domains.pinball") / "data" / f"{name}.toml"))


def load_map(path: str | Path) -> PinballMap:
    """Read and validate a map file, or a shipped map by name (``"hard"``, ...).

    >>> m = load_map("hard_two_starts")
    >>> len(m.obstacles), m.starts.shape, m.num_actions
    (18, (2, 2), 5)
    """
    if isinstance(path, str) and path in SHIPPED_MAPS:
        path = map_path(path)
    path = Path(path)
    if not path.is_file():
        raise PinballMapError(f"Pinball map {str(path)!r} does not exist (shipped maps: "
                              f"{list(SHIPPED_MAPS)})")
    try:
        doc = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise PinballMapError(f"{path}: not valid TOML: {exc}") from None
    return parse_map(doc, source=str(path))


def _keys(table: str, value: Any, allowed: Sequence[str], required: Sequence[str]) -> dict:
    if not isinstance(value, Mapping):
        raise PinballMapError(f"{table} must be a table, got {type(value).__name__}")
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        raise PinballMapError(f"{table}: unknown key(s) {unknown}; valid keys: {list(allowed)}")
    missing = [k for k in required if k not in value]
    if missing:
        raise PinballMapError(f"{table}: missing key(s) {missing}")
    return dict(value)


def _number(field: str, value: Any, lo: float | None = None, hi: float | None = None,
            strict: bool = True) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok and lo is not None:
        ok = value > lo if strict else value >= lo
    if ok and hi is not None:
        ok = value < hi if strict else value <= hi
    if not ok:
        left, right = ("(", ")") if strict else ("[", "]")
        rng = "" if lo is None else f" in {left}{lo}, {hi}{right}"
        raise PinballMapError(f"{field} must be a finite number{rng}, got {value!r}")
    return float(value)


def _points(field: str, value: Any, min_len: int) -> np.ndarray:
    if not isinstance(value, list) or len(value) < min_len:
        raise PinballMapError(f"{field} must be a list of at least {min_len} [x, y] pairs, "
                              f"got {value!r}")
    out = []
    for i, p in enumerate(value):
        if not isinstance(p, list | tuple) or len(p) != 2:
            raise PinballMapError(f"{field}[{i}] must be an [x, y] pair, got {p!r}")
        out.append([_number(f"{field}[{i}][{c}]", v) for c, v in enumerate(p)])
    return np.array(out, float)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab, ap = b - a, p - a
    t = float(np.clip(ap @ ab / (ab @ ab), 0.0, 1.0))
    return float(np.hypot(*(ap - t * ab)))


def _inside(p: np.ndarray, pts: np.ndarray) -> bool:
    """Even-odd rule: is point ``p`` inside polygon ``pts``."""
    inside = False
    for (x1, y1), (x2, y2) in zip(pts, np.roll(pts, 1, axis=0), strict=True):
        if (y1 > p[1]) != (y2 > p[1]) and p[0] < (x2 - x1) * (p[1] - y1) / (y2 - y1) + x1:
            inside = not inside
    return inside


def _check_polygon(i: int, pts: np.ndarray) -> None:
    field = f"[[obstacles]] #{i} points"
    if len(pts) < 3:
        raise PinballMapError(f"{field}: an open polygon ({len(pts)} vertices); a polygon needs "
                              "at least 3 vertices (the last joins the first)")
    for j in range(len(pts)):
        if np.array_equal(pts[j], pts[j - 1]):
            hint = (" (polygons close implicitly: do not repeat the first vertex at the end)"
                    if j == 0 else "")
            raise PinballMapError(f"{field}: vertices {(j - 1) % len(pts)} and {j} are equal "
                                  f"{pts[j].tolist()}, a zero-length edge{hint}")
    rel = pts - pts[0]
    if np.linalg.matrix_rank(rel, tol=1e-12) < 2:
        raise PinballMapError(f"{field}: all vertices lie on one line, an open polygon with no "
                              "interior")


def _check_starts(m: PinballMap) -> None:
    r = m.radius
    for s, p in enumerate(m.starts):
        field = f"[ball] starts[{s}] {p.tolist()}"
        if not (r < p[0] < 1 - r and r < p[1] < 1 - r):
            raise PinballMapError(f"{field}: the ball (radius {r}) is not inside the board "
                                  "(0, 1) x (0, 1)")
        for i, pts in enumerate(m.obstacles):
            if _inside(p, pts):
                raise PinballMapError(f"{field} is inside obstacle #{i}; move the start")
            for j in range(len(pts)):
                if _segment_distance(p, pts[j], pts[j - 1]) <= r:
                    raise PinballMapError(f"{field}: the ball (radius {r}) overlaps edge {j} of "
                                          f"obstacle #{i}; move the start")


def parse_map(doc: Mapping[str, Any], source: str = "<map>") -> PinballMap:
    """Validate a parsed TOML map (a dict) and build a :class:`PinballMap`.

    Raises:
        PinballMapError: naming the key, polygon or start and the fix.
    """
    top = _keys(source, doc, _TOP, ("ball", "target", "obstacles"))
    ball = _keys(f"{source} [ball]", top["ball"], _BALL, _BALL)
    target = _keys(f"{source} [target]", top["target"], _TARGET, _TARGET)
    sd = top.get("step_duration", 20)
    if isinstance(sd, bool) or not isinstance(sd, int) or sd < 1:
        raise PinballMapError(f"step_duration must be an integer >= 1, got {sd!r}")
    drag = _number("drag", top.get("drag", 0.995), 0.0, 1.0, strict=False)
    sx = _number("stddev_x", top.get("stddev_x", 0.0), 0.0, None, strict=False)
    sy = _number("stddev_y", top.get("stddev_y", 0.0), 0.0, None, strict=False)
    noop = top.get("allow_noop", True)
    if not isinstance(noop, bool):
        raise PinballMapError(f"allow_noop must be true or false, got {noop!r}")
    seed = top.get("seed", 42)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise PinballMapError(f"seed must be an integer, got {seed!r}")
    radius = _number("[ball] radius", ball["radius"], 0.0, 0.5)
    starts = _points("[ball] starts", ball["starts"], 1)
    loc = _points("[target] location", [target["location"]], 1)[0]
    t_r = _number("[target] radius", target["radius"], 0.0, 0.5)
    if not (t_r <= loc[0] <= 1 - t_r and t_r <= loc[1] <= 1 - t_r):
        raise PinballMapError(f"[target] location {loc.tolist()} with radius {t_r}: the target "
                              "is off the board; its circle must lie inside [0, 1] x [0, 1]")
    obstacles = top["obstacles"]
    if not isinstance(obstacles, list) or not obstacles:
        raise PinballMapError("[[obstacles]] must be one or more tables with a 'points' list")
    polys = []
    for i, ob in enumerate(obstacles):
        ob = _keys(f"[[obstacles]] #{i}", ob, _OBSTACLE, _OBSTACLE)
        pts = _points(f"[[obstacles]] #{i} points", ob["points"], 1)
        _check_polygon(i, pts)
        polys.append(pts)
    m = PinballMap(obstacles=tuple(polys), starts=starts, radius=radius,
                   target=(float(loc[0]), float(loc[1])), target_radius=t_r, step_duration=sd,
                   drag=drag, stddev=(sx, sy), allow_noop=noop, seed=seed, source=source)
    _check_starts(m)
    return m
