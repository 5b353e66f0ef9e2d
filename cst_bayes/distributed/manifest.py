"""``manifest.json``: what a ``segment-many`` run was (config, versions, seed rule) and what it did.

The manifest makes an output directory self-describing and resumable. A run writes it when it
starts (``complete: false``) and when it ends; ``--resume`` reads it back and refuses to go on
when the config, the method, the seed or a package version differs, since the new outputs would
not be comparable with the old ones. The per-demonstration files are the ground truth for what is
done: each is written atomically, so one that exists is complete, even when the run that wrote it
was killed before it could update the manifest.
"""

from __future__ import annotations

import json
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

from cst_bayes.errors import ConfigError
from cst_bayes.output import atomic_write

__all__ = ["FORMAT", "MANIFEST", "PACKAGES", "check_compatible", "make_manifest",
           "package_versions", "prepare_out_dir", "read_manifest", "write_manifest"]

FORMAT = "cst-bayes segment-many 1"
MANIFEST = "manifest.json"
PACKAGES = ("cst_bayes", "jax", "jaxlib", "numpy", "pandas", "pyarrow", "dask", "distributed")
"""The packages whose versions a manifest records (and ``--resume`` checks)."""

_IDENTITY = ("format", "config", "method", "seed", "seed_rule", "versions")
"""The manifest fields that must match for ``--resume`` to go on."""


def package_versions() -> dict[str, str]:
    """The installed versions of :data:`PACKAGES` (and Python's)."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def make_manifest(config_dict: dict, method: str, seed: int, seed_rule: str,
                  done: list[dict], failed: list[dict], complete: bool) -> dict[str, Any]:
    """The manifest as a dict (see the module docstring)."""
    return {"format": FORMAT, "complete": bool(complete), "config": config_dict,
            "method": method, "seed": int(seed), "seed_rule": seed_rule,
            "versions": package_versions(), "done": done, "failed": failed}


def write_manifest(out_dir: Path, manifest: dict[str, Any]) -> Path:
    return atomic_write(Path(out_dir) / MANIFEST, json.dumps(manifest, indent=1) + "\n")


def read_manifest(out_dir: Path) -> dict[str, Any] | None:
    """The manifest in ``out_dir``, or None when there is none.

    Raises:
        ConfigError: the file is not a segment-many manifest.
    """
    path = Path(out_dir) / MANIFEST
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not a readable manifest ({exc}); "
                          "remove it or choose another --out") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ConfigError(f"{path}: not a {FORMAT!r} manifest; choose another --out")
    return data


def _differences(a: Any, b: Any, where: str) -> list[tuple[str, Any, Any]]:
    """The leaves where two JSON values differ, as ``(dotted.path, a, b)``."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b), key=str)
                for d in _differences(a.get(k), b.get(k), f"{where}.{k}")]
    return [] if a == b else [(where, a, b)]


def check_compatible(old: dict[str, Any], new: dict[str, Any], path: Path) -> None:
    """Refuse to resume a run whose identity (config, method, seed, versions) differs.

    Raises:
        ConfigError: naming the first field that differs, its old and new values, and the fix.
    """
    for key in _IDENTITY:
        diffs = _differences(old.get(key), new.get(key), key)
        if not diffs:
            continue
        detail = "; ".join(f"{where}: {a!r} there, {b!r} now" for where, a, b in diffs[:3])
        raise ConfigError(f"{path}: cannot resume, the existing manifest differs ({detail}); "
                          "rerun with the same config, method, seed and packages, or use an "
                          "empty --out")


def prepare_out_dir(out_dir: str | Path, manifest: dict[str, Any], resume: bool
                    ) -> dict[str, Any] | None:
    """Check ``out_dir`` before any work and create it; returns the old manifest on resume.

    Without ``resume`` the directory must be absent or empty. With it, an existing manifest must
    be compatible (:func:`check_compatible`), and a non-empty directory needs one; leftover
    temporary files of a killed run (``.NAME.*.tmp``, :func:`~cst_bayes.output.atomic_write`)
    are removed.

    Raises:
        ConfigError: the path is a file, the directory holds other files, or the manifests
            differ.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out {str(out_dir)!r} is a file; give a directory")
    entries = sorted(out_dir.iterdir()) if out_dir.is_dir() else []
    if not resume:
        if entries:
            raise ConfigError(f"--out {str(out_dir)!r} is not empty ({len(entries)} "
                              "entries); pass --resume to continue the run there, or choose an "
                              "empty directory")
        out_dir.mkdir(parents=True, exist_ok=True)
        return None
    old = read_manifest(out_dir)
    if old is None:
        if entries:
            raise ConfigError(f"--out {str(out_dir)!r} holds files but no {MANIFEST}; "
                              "it is not a segment-many output directory")
        out_dir.mkdir(parents=True, exist_ok=True)
        return None
    check_compatible(old, manifest, out_dir / MANIFEST)
    for tmp in out_dir.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)
    return old
