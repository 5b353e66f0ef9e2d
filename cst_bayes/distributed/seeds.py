"""The per-demonstration seed: a function of the run's seed and the demonstration's name only.

A distributed run must not depend on how demonstrations are split into batches, on the number of
workers or on the order in which they finish. Each demonstration's online detector therefore gets
its own integer seed, hashed from the run's ``--seed`` and the demonstration's name (its file
stem), and ``cst-bayes segment STEM.csv --seed SEED`` with that integer reproduces its chain
exactly (the manifest lists every demonstration's seed).
"""

from __future__ import annotations

import hashlib

from cst_bayes.config import MAX_SEED

__all__ = ["SEED_RULE", "demo_seed"]

SEED_RULE = ("seed(demo) = int.from_bytes(blake2b(f'{seed}:{name}'.encode(), digest_size=8)"
             ".digest(), 'big') & (2**63 - 1), name = the file stem")
"""The rule of :func:`demo_seed`, as recorded in ``manifest.json``."""


def demo_seed(seed: int, name: str) -> int:
    """The online detector's seed of demonstration ``name`` in a run seeded with ``seed``.

    A BLAKE2b hash (8 bytes) of ``"{seed}:{name}"``, masked to the valid seed range
    ``[0, 2**63 - 1]``: stable across processes, machines and Python versions (unlike
    ``hash()``), and different for different names.

    >>> demo_seed(0, "demo-1") == demo_seed(0, "demo-1")
    True
    >>> demo_seed(0, "demo-1") != demo_seed(0, "demo-2") != demo_seed(1, "demo-1")
    True
    """
    digest = hashlib.blake2b(f"{int(seed)}:{name}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big") & MAX_SEED
