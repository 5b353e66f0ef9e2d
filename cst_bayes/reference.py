"""The segmentation model written directly in numpyro primitives: an independent reference.

Nothing here calls the closed-form evidence (Eq. 12) or the recursions: the segment parameters
are sampled explicitly, so agreement with :mod:`cst_bayes.inference.posterior` checks both.

Generative model (the same as the detectors', for a bounded number of segments):

* changepoints: at most ``K_max - 1`` of them; the prior of a segmentation with ``K`` segments is
  ``p^(K-1) (1-p)^(T-K)`` (iid Bernoulli(p) changepoints at steps ``1..T-1``, which is exactly the
  geometric lengths ``g`` with a surviving last segment), renormalised over ``K <= K_max``.
  They are the discrete sites ``boundary_1 .. boundary_{K_max-1}`` in ``{0, 1, ..., T-1}``:
  ``0`` means "unused", any other value starts a new segment there. Segment ``j`` (the one that
  starts at ``boundary_j``, or at step 0 for ``j = 0``) owns parameter slot ``j``; two used
  boundaries may not coincide, and the ``K_max!/(K_max-K)!`` orderings of one segmentation share
  its prior mass (a ``numpyro.factor``);
* labels: ``label_j ~ Categorical(1/|Q|)`` per slot;
* per slot: ``sigma2_j ~ InvGamma(v/2, u/2)``, ``w_j ~ N(0, sigma2_j / lambda I)`` (sampled
  non-centred);
* observations: the return truncated at its segment's end, ``R_t ~ N(phi[t, label] . w,
  sigma2)``. Within a segment ``R = U r`` with ``U`` unit upper-triangular, so the density of
  the rewards equals that of the returns (Jacobian 1): this is a proper model of the rewards.

:func:`sample_posterior` runs numpyro's ``DiscreteHMCGibbs`` (exact Gibbs updates of the
discrete sites from their conditionals, NUTS on the continuous ones) and returns
``arviz.InferenceData`` with the derived sites ``num_segments``, ``first_changepoint``,
``last_changepoint`` (0 when there is none), ``labels`` (the abstraction of every step) and the
identified per-segment ``segment_sigma2`` and ``segment_label`` (in time order; the slots
themselves are exchangeable, so their own marginals mix segments). :func:`simulate_prior` draws
demonstrations from the unbounded prior, for simulation-based calibration.
:func:`sample_segment_parameters` samples one segment's ``(w, sigma2)`` posterior with NUTS (to
check the Normal-Inverse-Gamma closed form).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from cst_bayes.errors import ConfigError, require_extra

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)
    az = require_extra("arviz", "reference", "cst_bayes.reference")
numpyro = require_extra("numpyro", "reference", "cst_bayes.reference")

import numpyro.distributions as dist  # noqa: E402 - after the extra's check
from numpyro.infer import MCMC, NUTS, DiscreteHMCGibbs  # noqa: E402
from numpyro.infer.reparam import LocScaleReparam  # noqa: E402

from cst_bayes.inference.data import SegmentationData  # noqa: E402
from cst_bayes.runtime.precision import float64  # noqa: E402

__all__ = ["segmentation_model", "sample_posterior", "simulate_prior", "segment_model",
           "sample_segment_parameters", "draws"]


def _returns_to_go(reward: jnp.ndarray, gamma: float) -> jnp.ndarray:
    """``G_t = sum_{k >= t} gamma^(k-t) r_k`` with ``G_T = 0`` appended: ``(T + 1,)``."""
    def step(acc, r):
        acc = r + gamma * acc
        return acc, acc

    _, out = jax.lax.scan(step, jnp.zeros((), reward.dtype), reward[::-1])
    return jnp.concatenate([out[::-1], jnp.zeros(1, reward.dtype)])


def _layout(boundaries: jnp.ndarray, T: int):
    """Per step: the slot of its segment and its segment's end, from the boundary sites."""
    t = jnp.arange(T)
    used = boundaries > 0
    # the slot of step t: the used boundary with the largest start <= t (slot 0 starts at 0)
    starts = jnp.concatenate([jnp.zeros(1, boundaries.dtype), boundaries])
    owns = jnp.concatenate([jnp.ones(1, bool), used])
    covers = owns[None, :] & (starts[None, :] <= t[:, None])
    slot = jnp.argmax(jnp.where(covers, starts[None, :], -1), axis=1)
    # the end of the segment of step t: the smallest used boundary > t, else T
    later = jnp.where(used[None, :] & (boundaries[None, :] > t[:, None]), boundaries[None, :], T)
    end = jnp.min(later, axis=1)
    return slot, end


def _log_segmentation_prior(boundaries: jnp.ndarray, T: int, p: float, K_max: int):
    used = boundaries > 0
    j = jnp.sum(used)
    same = (boundaries[:, None] == boundaries[None, :]) & used[:, None] & used[None, :]
    clash = jnp.sum(same) > j
    log_ratio = math.log(p) - math.log1p(-p)
    # normaliser of the restricted prior: sum_{j < K_max} C(T-1, j) p^j (1-p)^(T-1-j)
    ks = np.arange(K_max)
    log_terms = [math.lgamma(T) - math.lgamma(k + 1) - math.lgamma(T - k) + k * math.log(p)
                 + (T - 1 - k) * math.log1p(-p) for k in ks]
    log_norm = float(np.logaddexp.reduce(log_terms))
    # orderings of one segmentation: n! / (n - j)! with n = K_max - 1 boundary sites
    n = K_max - 1
    log_orders = jax.scipy.special.gammaln(n + 1.0) - jax.scipy.special.gammaln(n - j + 1.0)
    value = (j * log_ratio + (T - 1) * math.log1p(-p) - log_norm - log_orders
             + (K_max - 1) * math.log(T))  # cancels the uniform Categorical of each site
    return jnp.where(clash, -jnp.inf, value)


def segmentation_model(
    phi: jnp.ndarray, reward: jnp.ndarray, p: float, delta: float, u: float, v: float,
    gamma: float, max_segments: int = 3,
) -> None:
    """The numpyro model (see the module docstring).

    Args:
        phi: ``(T, Q, m)`` features.
        reward: ``(T,)`` rewards (the signal, with ``gamma = 0``).
        p: ``1/k``.
        delta: the weight prior precision ``lambda``.
        u, v: the inverse-gamma noise prior ``InvGamma(v/2, u/2)``.
        gamma: the discount factor.
        max_segments: ``K_max``.
    """
    T, Q, m = phi.shape
    boundaries = jnp.stack([
        numpyro.sample(f"boundary_{j}", dist.Categorical(logits=jnp.zeros(T)))
        for j in range(1, max_segments)
    ]) if max_segments > 1 else jnp.zeros(0, jnp.int32)
    labels = jnp.stack([numpyro.sample(f"label_{j}", dist.Categorical(logits=jnp.zeros(Q)))
                        for j in range(max_segments)])
    numpyro.factor("segmentation_prior",
                   _log_segmentation_prior(boundaries, T, p, max_segments))
    with numpyro.plate("slot", max_segments):
        sigma2 = numpyro.sample("sigma2", dist.InverseGamma(0.5 * v, 0.5 * u))
        with numpyro.handlers.reparam(config={"w": LocScaleReparam(0.0)}):
            w = numpyro.sample("w", dist.Normal(0.0, jnp.sqrt(sigma2 / delta)[:, None])
                               .expand((max_segments, m)).to_event(1))
    slot, end = _layout(boundaries, T)
    G = _returns_to_go(reward, gamma)
    t = jnp.arange(T)
    targets = G[:T] - gamma ** (end - t) * G[end]  # returns truncated at the segment's end
    step_label = labels[slot]
    mean = jnp.sum(phi[t, step_label] * w[slot], axis=-1)
    numpyro.deterministic("num_segments", 1 + jnp.sum(boundaries > 0))
    first = jnp.min(jnp.where(boundaries > 0, boundaries, T)) if max_segments > 1 else T
    last = jnp.max(jnp.where(boundaries > 0, boundaries, 0)) if max_segments > 1 else 0
    numpyro.deterministic("first_changepoint", first)
    numpyro.deterministic("last_changepoint", last)
    # the slots in time order (the boundary sites are exchangeable, the segments are not):
    # unused slots last, reported as 0
    slot_start = jnp.concatenate([jnp.zeros(1, boundaries.dtype),
                                  jnp.where(boundaries > 0, boundaries, T + 1)])
    order = jnp.argsort(slot_start)
    in_use = slot_start[order] <= T
    numpyro.deterministic("segment_sigma2", jnp.where(in_use, sigma2[order], 0.0))
    numpyro.deterministic("segment_label", jnp.where(in_use, labels[order], -1))
    numpyro.deterministic("labels", step_label)
    numpyro.sample("returns", dist.Normal(mean, jnp.sqrt(sigma2[slot])).to_event(1),
                   obs=targets)


def _hyper(model) -> dict[str, float]:
    for key in ("delta", "u", "v", "gamma"):
        if not hasattr(model, key):
            raise ConfigError(f"the numpyro reference needs a BayesLinear-like model with "
                              f"delta, u, v, gamma; {model!r} has no {key!r}")
    return {k: float(getattr(model, k)) for k in ("delta", "u", "v", "gamma")}


@float64
def sample_posterior(
    data: SegmentationData, model, p: float, max_segments: int = 3, num_warmup: int = 500,
    num_samples: int = 1000, num_chains: int = 2, seed: int = 0,
) -> az.InferenceData:
    """Sample the numpyro model with ``DiscreteHMCGibbs`` (Gibbs on boundaries and labels, NUTS
    on ``sigma2`` and ``w``).

    Args:
        data: the demonstration's arrays; no motor rule (every abstraction allowed everywhere,
            nothing forced) and no alignment bias.
        model: a :class:`~models.bayes_linear.BayesLinear` (only its hyperparameters are used).
        p: ``1/k``.
        max_segments: ``K_max`` (small problems only: each Gibbs update scans ``T`` values).
        num_warmup, num_samples, num_chains: MCMC settings (chains run vectorised).
        seed: PRNG seed.

    Returns:
        ``arviz.InferenceData`` (posterior: boundaries, labels, sigma2, w, num_segments,
        first_changepoint, labels per step).
    """
    if np.asarray(data.forced).any() or not np.asarray(data.allowed).all():
        raise ConfigError("the numpyro reference has no motor rule: pass data with every "
                          "abstraction allowed and no forced changepoint")
    if np.any(np.asarray(data.log_bias) != 0):
        raise ConfigError("the numpyro reference has no alignment bias: log_bias must be 0")
    if not (isinstance(max_segments, int) and max_segments >= 1):
        raise ConfigError(f"max_segments must be a positive int, got {max_segments!r}")
    kernel = DiscreteHMCGibbs(NUTS(segmentation_model, target_accept_prob=0.9))
    mcmc = MCMC(kernel, num_warmup=num_warmup, num_samples=num_samples, num_chains=num_chains,
                chain_method=jax.vmap, progress_bar=False)
    mcmc.run(jax.random.key(seed), jnp.asarray(data.phi), jnp.asarray(data.reward), float(p),
             max_segments=max_segments, **_hyper(model))
    return az.from_numpyro(mcmc)


def draws(idata: az.InferenceData) -> dict[str, np.ndarray]:
    """Posterior draws flattened over chains: ``num_segments``, ``first_changepoint``,
    ``labels (S, T)`` and ``changepoints (S, T)`` bool (segment starts, from the labels'
    slots and the boundaries)."""
    post = idata.posterior
    flat = {k: np.asarray(post[k]).reshape((-1,) + post[k].shape[2:])
            for k in post.data_vars}
    S = flat["labels"].shape[0]
    T = flat["labels"].shape[1]
    cps = np.zeros((S, T), bool)
    cps[:, 0] = True
    for key in [k for k in flat if k.startswith("boundary_")]:
        b = flat[key].astype(int)
        rows = np.flatnonzero(b > 0)
        cps[rows, b[rows]] = True
    return {"num_segments": flat["num_segments"], "first_changepoint": flat["first_changepoint"],
            "labels": flat["labels"], "changepoints": cps}


@float64
def simulate_prior(
    key: jax.Array, phi: np.ndarray, model, p: float
) -> tuple[np.ndarray, list[tuple[int, int, int]], dict[str, Any]]:
    """Draw a segmentation, its parameters and rewards from the (unbounded) prior.

    Changepoints are iid Bernoulli(p) at steps ``1..T-1`` (geometric segment lengths), labels
    uniform, ``sigma2 ~ InvGamma(v/2, u/2)``, ``w ~ N(0, sigma2/lambda I)``, truncated returns
    ``R ~ N(Phi w, sigma2 I)`` per segment, and the rewards ``r_t = R_t - gamma R_{t+1}``
    inside a segment (``r = R`` at its last step).

    Args:
        key: a JAX PRNG key.
        phi: ``(T, Q, m)`` features.
        model: a BayesLinear-like model (``delta``, ``u``, ``v``, ``gamma``).
        p: ``1/k``.

    Returns:
        ``(reward (T,), segments [(start, end, q)], params {"sigma2", "w"} per segment)``.
    """
    hp = _hyper(model)
    phi = np.asarray(phi)
    T, Q, m = phi.shape
    k_cp, k_lab, k_s2, k_w, k_r = jax.random.split(key, 5)
    cps = np.asarray(dist.Bernoulli(probs=p).sample(k_cp, (T - 1,))).astype(bool)
    starts = [0] + [t + 1 for t in np.flatnonzero(cps)]
    ends = starts[1:] + [T]
    K = len(starts)
    labels = np.asarray(dist.Categorical(logits=jnp.zeros(Q)).sample(k_lab, (K,)))
    sigma2 = np.asarray(dist.InverseGamma(0.5 * hp["v"], 0.5 * hp["u"]).sample(k_s2, (K,)))
    z = np.asarray(dist.Normal(0.0, 1.0).sample(k_w, (K, m)))
    w = z * np.sqrt(sigma2 / hp["delta"])[:, None]
    eps = np.asarray(dist.Normal(0.0, 1.0).sample(k_r, (T,)))
    reward = np.empty(T)
    for k, (s, e) in enumerate(zip(starts, ends, strict=True)):
        R = phi[s:e, labels[k]] @ w[k] + np.sqrt(sigma2[k]) * eps[s:e]
        reward[s:e] = R - hp["gamma"] * np.append(R[1:], 0.0)
    segments = [(s, e, int(q)) for s, e, q in zip(starts, ends, labels, strict=True)]
    return reward, segments, {"sigma2": sigma2, "w": w}


def segment_model(phi: jnp.ndarray, targets: jnp.ndarray, delta: float, u: float,
                  v: float) -> None:
    """One segment: ``sigma2 ~ InvGamma(v/2, u/2)``, ``w ~ N(0, sigma2/lambda I)``,
    ``targets ~ N(phi w, sigma2 I)``."""
    sigma2 = numpyro.sample("sigma2", dist.InverseGamma(0.5 * v, 0.5 * u))
    w = numpyro.sample("w", dist.Normal(0.0, jnp.sqrt(sigma2 / delta))
                       .expand((phi.shape[1],)).to_event(1))
    numpyro.sample("targets", dist.Normal(phi @ w, jnp.sqrt(sigma2)).to_event(1), obs=targets)


@float64
def sample_segment_parameters(
    phi: np.ndarray, targets: np.ndarray, model, num_warmup: int = 500,
    num_samples: int = 2000, num_chains: int = 2, seed: int = 0,
) -> az.InferenceData:
    """NUTS on one segment's ``(w, sigma2)`` given its features and (truncated-return) targets."""
    hp = _hyper(model)
    mcmc = MCMC(NUTS(segment_model), num_warmup=num_warmup, num_samples=num_samples,
                num_chains=num_chains, chain_method="vectorized", progress_bar=False)
    mcmc.run(jax.random.key(seed), jnp.asarray(phi), jnp.asarray(targets), hp["delta"],
             hp["u"], hp["v"])
    return az.from_numpyro(mcmc)
