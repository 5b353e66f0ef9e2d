"""Recovery of known hyperparameters by cst_bayes.fit_hyperparameters, over seeds.

Data are drawn from the model itself (cst_bayes.domains.synthetic.from_prior: 800 steps, one
constant abstraction, gamma = 0) with sigma2_v = 4, beta_v = 8, delta = 0.02 and
expected_length = 40; all four are fitted ("auto") on each seed's series. Prints one Markdown
row per seed: the number of segments, each fitted value, its Laplace log-scale sd and the
z-score (log fitted - log true) / sd, then the coverage of the 2-sd and 3-sd intervals.

    python docs/results/priors/recovery.py [--seeds 10] [--steps 800]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cst_bayes import fit_hyperparameters
from cst_bayes.domains.synthetic import from_prior, from_prior_config

TRUE = {"sigma2_v": 4.0, "beta_v": 8.0, "delta": 0.02, "expected_length": 40.0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--steps", type=int, default=800)
    args = parser.parse_args()
    names = list(TRUE)
    print("| seed | segments | " + " | ".join(f"{n} (sd, z)" for n in names) + " | s |")
    print("|---:|---:|" + "---|" * len(names) + "---:|")
    zs = []
    for seed in range(args.seeds):
        frame, cps = from_prior(args.steps, seed, **TRUE)
        t = time.perf_counter()
        fit = fit_hyperparameters(frame, from_prior_config(**{n: "auto" for n in names}))
        dt = time.perf_counter() - t
        cells = []
        for n in names:
            z = (np.log(fit.values[n]) - np.log(TRUE[n])) / fit.log_sd[n]
            zs.append(z)
            cells.append(f"{fit.values[n]:.4g} ({fit.log_sd[n]:.2f}, {z:+.2f})")
        print(f"| {seed} | {len(cps) + 1} | " + " | ".join(cells) + f" | {dt:.1f} |",
              flush=True)
    zs = np.abs(np.asarray(zs))
    print(f"\n|z| <= 2: {np.sum(zs <= 2)} of {zs.size}; |z| <= 3: {np.sum(zs <= 3)} of "
          f"{zs.size}; largest {zs.max():.2f}")


if __name__ == "__main__":
    main()
