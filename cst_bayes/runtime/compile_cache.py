"""JAX's persistent compilation cache, on by default: compile once per machine, not per process.

A fresh ``cst-bayes`` process spends most of its time compiling (the online detector's scan,
the segment statistics and dozens of small ops), while the work itself is short
(benchmarks/README.md has the figures). JAX can keep compiled
executables on disk (``jax_compilation_cache_dir``); this module turns that on the first time
the library computes anything (:func:`ensure`, called by
:func:`cst_bayes.runtime.precision.float64`), never at import.

Where the cache lives, in order:

1. :func:`configure` (the CLI's ``--cache-dir DIR`` / ``--no-cache``), if called;
2. ``jax_compilation_cache_dir`` as the caller already set it (``jax.config.update`` or the
   ``JAX_COMPILATION_CACHE_DIR`` variable): the library leaves it alone;
3. the environment variable ``CST_BAYES_CACHE_DIR``: a directory, or ``off`` (also ``0``,
   ``none``, ``false`` or empty) to disable the cache;
4. the per-user cache directory of the platformdirs convention,
   ``platformdirs.user_cache_dir("cst_bayes") / "jax"`` (``~/.cache/cst_bayes/jax`` on Linux).

Every compilation is cached (``jax_persistent_cache_min_compile_time_secs = 0``): the small
eager ops of a short run add up to as much as the big kernels. The cache is keyed by JAX on the
program, the JAX version, the backend and its flags, so a stale entry is never used; deleting
the directory is always safe. Caveat: JAX decides on its first compilation whether a cache is
used, so a process that compiled something with JAX before its first call into this library
gets no persistent cache unless it set ``jax_compilation_cache_dir`` itself.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

__all__ = ["ENV", "OFF_VALUES", "default_dir", "resolve", "configure", "ensure", "active_dir"]

ENV = "CST_BAYES_CACHE_DIR"
"""The environment variable that moves (a path) or disables (``off``) the cache."""

OFF_VALUES = frozenset({"", "0", "off", "none", "false", "no"})
"""Values of :data:`ENV` (lower-cased, stripped) that disable the cache."""

_state: dict[str, object] = {"done": False, "choice": None, "dir": None}


def default_dir() -> Path:
    """The per-user cache directory (platformdirs convention) plus ``jax``."""
    import platformdirs

    return Path(platformdirs.user_cache_dir("cst_bayes", appauthor=False)) / "jax"


def resolve(choice: str | os.PathLike | bool | None = None) -> Path | None:
    """The directory the cache would use, or None when disabled (rules 1, 3, 4 above).

    Args:
        choice: an explicit directory, ``False`` to disable, or None to read :data:`ENV` and
            fall back to :func:`default_dir`.
    """
    if choice is False:
        return None
    if choice is not None and choice is not True:
        return Path(choice).expanduser()
    env = os.environ.get(ENV)
    if env is not None:
        return None if env.strip().lower() in OFF_VALUES else Path(env).expanduser()
    return default_dir()


def configure(choice: str | os.PathLike | bool | None = None) -> Path | None:
    """Choose the cache (a directory, ``False`` = off, None = environment/default) and apply it.

    Overrides a directory the caller set on ``jax.config``; call it before the first
    compilation (the CLI does, from ``--cache-dir`` / ``--no-cache``). Returns the directory
    in use, or None.
    """
    _state.update(done=False, choice=choice)
    return ensure(explicit=True)


def ensure(explicit: bool = False) -> Path | None:
    """Turn the persistent cache on once per process (cheap after the first call).

    Returns the directory in use, or None (disabled, or left to the caller's own setting).
    """
    if _state["done"]:
        return _state["dir"]  # type: ignore[return-value]
    _state["done"] = True
    import jax

    if not explicit and jax.config.jax_compilation_cache_dir:
        _state["dir"] = None  # the caller's own choice: leave it (rule 2)
        return None
    path = resolve(_state["choice"])  # type: ignore[arg-type]
    if path is None:
        if explicit:
            jax.config.update("jax_enable_compilation_cache", False)
        _state["dir"] = None
        return None
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        warnings.warn(f"compilation cache disabled: cannot create {path} ({exc}); set "
                      f"{ENV} to a writable directory or to 'off'", RuntimeWarning, stacklevel=2)
        _state["dir"] = None
        return None
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _state["dir"] = path
    return path


def active_dir() -> Path | None:
    """The directory this module put in use, or None (not yet called, disabled, or the
    caller's own)."""
    return _state["dir"]  # type: ignore[return-value]
