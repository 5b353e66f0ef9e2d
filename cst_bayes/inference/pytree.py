"""Pytree helpers shared by the detectors: masked selection and broadcasting of statistics."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

__all__ = ["select", "broadcast"]


def select(mask: jnp.ndarray, new: Any, old: Any) -> Any:
    """Leaf by leaf ``where(mask, new, old)``; ``mask`` has the leading axes of the leaves."""

    def pick(a, b):
        return jnp.where(mask.reshape(mask.shape + (1,) * (a.ndim - mask.ndim)), a, b)

    return jax.tree.map(pick, new, old)


def broadcast(tree: Any, shape: tuple[int, ...]) -> Any:
    """Every leaf broadcast to ``shape + leaf.shape`` (one copy per slot)."""
    return jax.tree.map(lambda x: jnp.broadcast_to(x, shape + x.shape), tree)
