"""A headless pybullet client that injects its client id into every call."""

from __future__ import annotations

import functools
from typing import Any

from cst_bayes.errors import require_extra

pybullet = p = require_extra("pybullet", "sim", "the uBot simulator (pybullet)")

__all__ = ["Client"]


class Client:
    """One pybullet physics server in DIRECT mode (no GUI), safe to use several at once.

    ``client.stepSimulation()`` calls ``pybullet.stepSimulation(physicsClientId=client.id)``;
    the bound functions are cached on first use. Constants (``client.GEOM_BOX``) pass through.
    """

    def __init__(self) -> None:
        self.id = p.connect(p.DIRECT)
        if self.id < 0:
            raise RuntimeError("could not start a pybullet DIRECT client")

    def __getattr__(self, name: str) -> Any:
        attr = getattr(p, name)
        if callable(attr):
            attr = functools.partial(attr, physicsClientId=self.id)
            setattr(self, name, attr)
        return attr

    def close(self) -> None:
        """Disconnect (idempotent)."""
        if self.__dict__.get("id", -1) >= 0:
            try:
                p.disconnect(physicsClientId=self.id)
            except p.error:
                pass
            self.id = -1

    def __del__(self) -> None:
        self.close()
