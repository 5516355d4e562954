"""How well the identification's posterior sampler (``identify.posterior``) sizes a posterior at its budget: on
Gaussians of the shape the identified mount's chains found, each configuration's error in the variances and in a
16 % share, against the known truth. Accuracy, not speed: the loss here is a formula, so it runs in seconds.

    python scripts/bench_posterior.py [--targets 10] [--proposals 1024]

The shape: the mode-free fit's posterior samples (16 chains of DE-MCz from the optimum, 2026-12-21) in units of its
Laplace covariance have standard deviations 0.015-2.5 (the eigenvalues below), so the Laplace picture the
sampler starts from is 70 times too wide in one direction and 2.5 times too narrow in another. Each target is
that spectrum in a random orientation; the "search" start emulates what the profile leaves: five points along
the mode's conditional line over +-3 standard deviations, each with its eight finite-difference neighbours, those
in the optimum's typical set by ``identify.typical_states``, as the identification chooses them.
"""
import argparse
import math

import numpy as np
from scipy.stats import norm

from adrc_mj.mount.identify import posterior, typical_states

SPECTRUM = np.array([0.015, 0.09, 0.13, 0.2, 0.33, 0.43, 0.6, 2.5])
SHARE = 0.16
CONFIGS = {"16 chains from the optimum": dict(chains=16, burn_in=8, search=False),
           "4 chains from the optimum": dict(chains=4, burn_in=32, search=False),
           "16 chains, archive from the search": dict(chains=16, burn_in=8, search=True),
           "4 chains, archive from the search (default)": dict(chains=4, burn_in=32, search=True)}


class Gaussian:
    """A stand-in for ``identify.Problem`` whose loss is a known Gaussian's."""

    def __init__(self, cov):
        self.inv = np.linalg.inv(cov)
        d = len(cov)
        self.free, self.lower, self.upper = [f"x{k}" for k in range(d)], np.full(d, -50.0), np.full(d, 50.0)
        self.visited = {}

    def loss(self, x):
        return 0.5 * float(x @ self.inv @ x)

    def evaluate(self, X):
        return [{"x": [float(v) for v in x], "loss": self.loss(x), "costs": {}} for x in np.atleast_2d(X)]


def target(seed: int):
    rng = np.random.default_rng(100 + seed)
    d = len(SPECTRUM)
    Q, _ = np.linalg.qr(rng.standard_normal((d, d)))
    S = Q @ np.diag(SPECTRUM ** 2) @ Q.T
    a = rng.standard_normal(d)
    a /= np.linalg.norm(a)
    return S, a, norm.ppf(1.0 - SHARE) * math.sqrt(a @ S @ a)  # P(a x > c) = SHARE


def search_states(problem: Gaussian, S) -> list:
    e = np.zeros(len(S))
    e[4] = 1.0  # the mode's coordinate; the profile holds it and the others follow its conditional mean
    line = [S @ e * t / math.sqrt(e @ S @ e) for t in np.linspace(-3.0, 3.0, 5)]
    points = [p + h for p in line for h in [np.zeros(len(S))] + list(0.02 * np.eye(len(S)))]
    problem.visited = {tuple(row["x"]): row for row in problem.evaluate(points)}
    return typical_states(problem, np.zeros(len(S)), np.eye(len(S)))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=10)
    parser.add_argument("--proposals", type=int, default=1024)
    args = parser.parse_args()
    d = len(SPECTRUM)
    print(f"{args.targets} Gaussians of the chains' shape, {args.proposals} proposals each; rms over them")
    print(f"{'sampler':46s} {'|log var ratio|':>18s} {'share error':>11s} {'max R-hat':>10s} {'acceptance':>10s}")
    for name, cfg in CONFIGS.items():
        rows = []
        for seed in range(args.targets):
            S, a, c = target(seed)
            problem = Gaussian(S)
            post = posterior(problem, np.zeros(d), np.eye(d), proposals=args.proposals, chains=cfg["chains"],
                             burn_in=cfg["burn_in"], seed=seed, progress=False,
                             archive=search_states(problem, S) if cfg["search"] else ())
            X = np.array([r["x"] for r in post["chain"]])
            rows.append((np.median(np.abs(np.log(X.var(axis=0) / np.diag(S)))), np.mean(X @ a > c) - SHARE,
                         max(post["r_hat"].values()), post["acceptance"]))
        r = np.array(rows)
        print(f"{name:46s} {np.sqrt(np.mean(r[:, 0] ** 2)):18.2f} {np.sqrt(np.mean(r[:, 1] ** 2)):11.3f} "
              f"{r[:, 2].mean():10.2f} {r[:, 3].mean():10.2f}")


if __name__ == "__main__":
    main()
