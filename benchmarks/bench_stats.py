"""Steps per second of update + log_evidence for a bank of particles: incremental vs direct.

Compares, in one run on the same data, the incremental statistics of ``bayes_linear``
(Sherman-Morrison inverse and determinant-lemma log-determinant: O(m^2) a step) under
``lax.scan`` with a direct recomputation (``slogdet`` + ``solve`` of ``A + lambda I`` every step:
O(m^3)), for 120 particles.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

from cst_bayes import load_model  # noqa: E402

PARTICLES = 120


def incremental(model, m):
    update = jax.vmap(model.update, in_axes=(0, 0, None))
    evidence = jax.vmap(model.log_evidence, in_axes=(0, None))

    @jax.jit
    def run(phi, reward):
        stats = jax.tree.map(lambda x: jnp.broadcast_to(x, (PARTICLES, *x.shape)), model.init(m))

        def step(s, xs):
            p, r, n = xs
            s = update(s, p, r)
            return s, evidence(s, n).sum()

        n = jnp.arange(1, phi.shape[0] + 1, dtype=jnp.float64)
        return jax.lax.scan(step, stats, (phi, reward, n))[1]

    return run


def direct(model, m):
    delta, g = model.delta, model.gamma
    eye = jnp.eye(m)

    def one(A, b, z, tr1, tr2, r2, phi, r, n):
        A = A + jnp.outer(phi, phi)
        z = g * z + phi
        b = b + r * z
        tr1 = 1 + g * g * tr1
        r2 = r2 + r * r * tr1 + 2 * g * r * tr2
        tr2 = g * tr2 + r * tr1
        M = A + delta * eye
        _, logdet = jnp.linalg.slogdet(M)
        y = r2 - b @ jnp.linalg.solve(M, b)
        ev = model._log_evidence(m, logdet, y, n)
        return (A, b, z, tr1, tr2, r2), ev

    batched = jax.vmap(one, in_axes=(0, 0, 0, 0, 0, 0, 0, None, None))

    @jax.jit
    def run(phi, reward):
        zeros = jnp.zeros(PARTICLES)
        carry = (jnp.zeros((PARTICLES, m, m)), jnp.zeros((PARTICLES, m)),
                 jnp.zeros((PARTICLES, m)), zeros, zeros, zeros)

        def step(c, xs):
            p, r, n = xs
            c, ev = batched(*c, p, r, n)
            return c, ev.sum()

        n = jnp.arange(1, phi.shape[0] + 1, dtype=jnp.float64)
        return jax.lax.scan(step, carry, (phi, reward, n))[1]

    return run


def timed(fn, *args, repeats=3):
    jax.block_until_ready(fn(*args))  # compile
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=5000)
    args = ap.parse_args()
    model = load_model("bayes_linear")(delta=1e-4, u=3.6e-3, v=1e-6, gamma=1.0)
    rng = np.random.default_rng(0)
    print(f"{PARTICLES} particles, {args.steps} steps, device {jax.devices()[0].platform}")
    print(f"{'m':>4} {'incremental steps/s':>20} {'direct steps/s':>15} {'ratio':>7} "
          f"{'max rel diff':>13}")
    for m in (2, 4, 16):
        phi = jnp.asarray(rng.normal(size=(args.steps, PARTICLES, m)))
        reward = jnp.asarray(-np.ones(args.steps))
        inc, dir_ = incremental(model, m), direct(model, m)
        t_inc, t_dir = timed(inc, phi, reward), timed(dir_, phi, reward)
        a, b = np.asarray(inc(phi, reward)), np.asarray(dir_(phi, reward))
        diff = float(np.max(np.abs(a - b) / np.abs(b)))
        print(f"{m:>4} {args.steps / t_inc:>20,.0f} {args.steps / t_dir:>15,.0f} "
              f"{t_dir / t_inc:>6.1f}x {diff:>13.1e}")


if __name__ == "__main__":
    main()
