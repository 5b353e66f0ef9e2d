"""Skills: what every node of a skill tree becomes (Sections 2.3, 5.2 and 6.1).

A skill (an option) has

* its **abstraction**, the one its segments were explained by;
* its **goal**: the initiation set of its successor in the tree (its parent), or the task's goal
  for a root skill (the states its demonstrations ended in);
* an **initiation set**: a logistic-regression classifier on the abstraction's features (the
  merge basis), trained as in Section 5.2 with the states in the skill's segments as positives
  and every other demonstration state as negatives. The classes are weighted by their inverse
  frequency (``class_weight="balanced"``), since a skill's own states are usually a minority;
* a **value function**: the least-squares fit of the (truncated) return that the merge-basis
  sufficient statistics already hold (Section 3: ``A`` and ``b`` are the normal equations, so
  ``w = (A + lambda I)^-1 b``, the posterior mean of Eq. 12's weights), with no data re-read;
* a **policy** (Section 6.1): ridge regression from a 5th-order Fourier basis of the
  abstraction's state to the continuous actions, the regularisation ``lambda`` chosen by 10-fold
  cross-validation (scikit-learn's ``RidgeCV`` criterion over a log grid, with
  shuffled folds since consecutive steps are strongly correlated).

States passed to a skill are the abstraction's raw column values ``(n, d)`` in the order of
its ``columns``; the abstraction maps them to features.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from cst_bayes.errors import CSTError
from cst_bayes.runtime.precision import float64

if TYPE_CHECKING:  # scikit-learn is slow to import: only when a skill is fitted
    from sklearn.linear_model import LogisticRegression, Ridge

__all__ = ["Skill", "POLICY_ALPHAS", "policy_basis", "skill_features", "fit_initiation",
           "fit_policy", "value_weights"]

POLICY_ALPHAS = tuple(np.logspace(-12, 2, 15).tolist())
"""The ridge penalties the policy's cross-validation chooses from."""


def policy_basis(abstraction, order: int = 5):
    """The abstraction with its basis order set to ``order`` (unchanged if it has no order)."""
    if "order" in abstraction.option_names():
        return abstraction.with_options(order=int(order))
    return abstraction


@float64
def skill_features(abstraction, states: np.ndarray) -> np.ndarray:
    """``abstraction``'s basis features of raw states, the input of a skill's classifier and policy.

    Args:
        abstraction: the abstraction (its ``columns`` give the state's order).
        states: ``(n, d)`` raw column values, ``d = len(abstraction.columns)``.

    Returns:
        ``(n, m)`` features (float64; computed on rows padded to a power of two, so that the
        basis compiles for few distinct shapes).

    Raises:
        CSTError: ``states`` is not ``(n, d)``.
    """
    states = np.asarray(states, dtype=float)
    if states.ndim != 2 or states.shape[1] != len(abstraction.columns):
        raise CSTError(f"skill {abstraction.name!r}: states must have shape (n, "
                       f"{len(abstraction.columns)}) (columns {list(abstraction.columns)}), got "
                       f"{states.shape}")
    abstraction.check_states(states)
    n = states.shape[0]
    # Pad the rows to a power of two so that the jnp basis compiles for few distinct shapes.
    size = 1 << max(n - 1, 0).bit_length()
    padded = np.concatenate([states, np.repeat(states[-1:], size - n, axis=0)]) if n else states
    return np.asarray(abstraction.features(padded), dtype=float)[:n]


def fit_initiation(features_in: np.ndarray, features_out: np.ndarray, C: float = 10.0,
                   max_iter: int = 2000) -> LogisticRegression | None:
    """Logistic regression separating a skill's states (positives) from all others.

    Args:
        features_in: ``(n_in, m)`` features of the states in the skill's segments.
        features_out: ``(n_out, m)`` features of every other demonstration state.
        C: inverse L2 penalty.
        max_iter: solver iterations.

    Returns:
        The classifier, or None when there are no states outside the skill (a lone skill of
        a lone demonstration: nothing to separate, every state is accepted).
    """
    if len(features_in) == 0:
        raise CSTError("an initiation set needs at least one state inside the skill")
    if len(features_out) == 0:
        return None
    from sklearn.linear_model import LogisticRegression

    X = np.concatenate([features_in, features_out])
    y = np.r_[np.ones(len(features_in), int), np.zeros(len(features_out), int)]
    return LogisticRegression(C=C, class_weight="balanced", max_iter=max_iter).fit(X, y)


def fit_policy(features: np.ndarray, actions: np.ndarray, folds: int = 10, seed: int = 0,
               alphas: Sequence[float] = POLICY_ALPHAS) -> Ridge | None:
    """Ridge regression of the actions on the features, ``lambda`` by ``folds``-fold CV.

    The choice is scikit-learn's ``RidgeCV(alphas, cv=KFold(folds, shuffle=True))``: the
    penalty with the best mean R^2 over the shuffled folds (the first on ties), then a
    :class:`~sklearn.linear_model.Ridge` fitted on all the data with it (``alpha_`` is set, as
    on a ``RidgeCV``). Each fold's scores for every penalty come from one eigendecomposition of
    its centred Gram matrix, ``w(lambda) = V (diag(e) + lambda)^-1 V^T X^T y``, instead of one
    solve per penalty: the same arithmetic, far cheaper on the 216-feature hand bases
    (``tests/test_skill.py`` checks the choice against ``cross_val_score``).

    Every validation fold holds at least two samples (R^2 is undefined on one), so at most
    ``n // 2`` folds are used; with fewer than 4 samples no cross-validation is possible and the
    result is None.
    """
    from sklearn.linear_model import Ridge
    from sklearn.model_selection import KFold

    X = np.asarray(features, float)
    Y = np.asarray(actions, float).reshape(len(X), -1)
    splits = min(int(folds), len(X) // 2)
    if splits < 2:
        return None
    grid = np.asarray(alphas, float)
    scores = np.zeros(len(grid))
    for train, test in KFold(n_splits=splits, shuffle=True, random_state=seed).split(X):
        x_mean, y_mean = X[train].mean(axis=0), Y[train].mean(axis=0)
        Xc, Yc = X[train] - x_mean, Y[train] - y_mean
        evals, evecs = np.linalg.eigh(Xc.T @ Xc)
        proj = evecs.T @ (Xc.T @ Yc)
        y_test, x_test = Y[test], X[test] - x_mean
        ss_tot = ((y_test - y_test.mean(axis=0)) ** 2).sum(axis=0)
        for k, alpha in enumerate(grid):
            coef = evecs @ (proj / (np.maximum(evals, 0.0) + alpha)[:, None])
            ss_res = ((y_test - (x_test @ coef + y_mean)) ** 2).sum(axis=0)
            # r2_score's convention for a constant target: 1 if predicted exactly, else 0
            r2 = np.where(ss_tot > 0, 1.0 - ss_res / np.where(ss_tot > 0, ss_tot, 1.0),
                          np.where(ss_res > 0, 0.0, 1.0))
            scores[k] += r2.mean()
    best = float(grid[int(np.argmax(scores))])
    model = Ridge(alpha=best).fit(X, np.asarray(actions, float))
    model.alpha_ = best
    return model


@float64
def value_weights(model, merge_stats) -> np.ndarray | None:
    """Least-squares value weights from the merge statistics, if the model provides them."""
    fn = getattr(model, "value_weights", None)
    if fn is None or merge_stats is None:
        return None
    return np.asarray(fn(merge_stats), dtype=float)


@dataclasses.dataclass(frozen=True)
class Skill:
    """One skill of a tree: abstraction, goal, initiation set, value function and policy.

    Attributes:
        id: the tree node's id.
        abstraction: the abstraction over the merge basis (its features feed the initiation
            set and the value function).
        parent: the successor skill's id, or None for a root (its goal is the task's goal).
        goal: ``"task"`` for a root, else ``"initiation set of skill <parent>"``.
        goal_states: for a root, the abstraction states its segments ended in (the task goal),
            else None.
        initiation: the fitted :class:`~sklearn.linear_model.LogisticRegression`, or None
            when no demonstration state lies outside the skill (then every state is in).
        weights: value-function weights over the merge basis (None if the model has none).
        policy: the fitted :class:`~sklearn.linear_model.Ridge` (``alpha_`` the chosen
            penalty), or None (no action columns).
        policy_abstraction: the abstraction over the policy's basis (5th-order Fourier).
        actions: the action columns the policy predicts.
        num_inside: number of training states in the skill's segments.
        num_outside: number of other training states.
    """

    id: int
    abstraction: Any
    parent: int | None
    goal: str
    goal_states: np.ndarray | None
    initiation: LogisticRegression | None
    weights: np.ndarray | None
    policy: Ridge | None
    policy_abstraction: Any
    actions: tuple[str, ...]
    num_inside: int
    num_outside: int

    def __repr__(self) -> str:
        name = getattr(self.abstraction, "name", self.abstraction)
        return (f"Skill(id={self.id}, {name!r}, goal={self.goal!r}, "
                f"inside={self.num_inside}, outside={self.num_outside}, "
                f"policy={'ridge over ' + ','.join(self.actions) if self.policy else None})")

    @classmethod
    def fit(
        cls,
        id: int,
        abstraction,
        inside: np.ndarray,
        outside: np.ndarray,
        actions: np.ndarray | None = None,
        action_names: Sequence[str] = (),
        merge_stats=None,
        model=None,
        parent: int | None = None,
        goal_states: np.ndarray | None = None,
        policy_order: int = 5,
        folds: int = 10,
        seed: int = 0,
        C: float = 10.0,
    ) -> Skill:
        """Fit a skill from its states.

        Args:
            id: node id.
            abstraction: the merge-basis abstraction.
            inside: ``(n_in, d)`` raw abstraction states of the skill's segments.
            outside: ``(n_out, d)`` raw abstraction states of every other demonstration step.
            actions: ``(n_in, k)`` actions demonstrated at ``inside``, or None (no policy).
            action_names: the action columns' names.
            merge_stats: the skill's summed merge statistics (for the value function).
            model: the merge model (its ``value_weights``).
            parent: successor skill id or None.
            goal_states: the task-goal states for a root.
            policy_order: Fourier order of the policy basis (the paper: 5).
            folds: cross-validation folds for the ridge penalty (the paper: 10).
            seed: shuffles the folds.
            C: inverse penalty of the initiation classifier.
        """
        f_in = skill_features(abstraction, inside)
        f_out = skill_features(abstraction, outside)
        initiation = fit_initiation(f_in, f_out, C=C)
        basis = policy_basis(abstraction, policy_order)
        policy = None
        if actions is not None:
            actions = np.asarray(actions, dtype=float)
            if actions.shape[0] != len(inside):
                raise CSTError(f"skill {id}: {actions.shape[0]} actions for {len(inside)} states")
            policy = fit_policy(skill_features(basis, inside), actions, folds=folds, seed=seed)
        goal = "task" if parent is None else f"initiation set of skill {parent}"
        return cls(id=id, abstraction=abstraction, parent=parent, goal=goal,
                   goal_states=None if goal_states is None else np.asarray(goal_states, float),
                   initiation=initiation, weights=value_weights(model, merge_stats),
                   policy=policy, policy_abstraction=basis, actions=tuple(action_names),
                   num_inside=len(inside), num_outside=len(outside))

    # -- using a skill -----------------------------------------------------------------------
    def initiation_probability(self, states: np.ndarray) -> np.ndarray:
        """P(state is in the initiation set) for raw abstraction states ``(n, d)``."""
        phi = skill_features(self.abstraction, states)
        if self.initiation is None:
            return np.ones(len(phi))
        return self.initiation.predict_proba(phi)[:, 1]

    def can_initiate(self, states: np.ndarray) -> np.ndarray:
        """Boolean ``(n,)``: the classifier puts the state in the initiation set."""
        phi = skill_features(self.abstraction, states)
        if self.initiation is None:
            return np.ones(len(phi), dtype=bool)
        return self.initiation.predict(phi).astype(bool)

    def value(self, states: np.ndarray) -> np.ndarray:
        """The value-function fit (return to the skill's goal) at raw states ``(n, d)``."""
        if self.weights is None:
            raise CSTError(f"skill {self.id}: the merge model provides no value weights")
        phi = skill_features(self.abstraction, states)
        return phi @ self.weights[: phi.shape[1]]

    def act(self, states: np.ndarray) -> np.ndarray:
        """The policy's actions ``(n, k)`` at raw states ``(n, d)``."""
        if self.policy is None:
            raise CSTError(f"skill {self.id}: no policy (fit with action columns)")
        return np.asarray(self.policy.predict(skill_features(self.policy_abstraction, states)))

    @property
    def policy_lambda(self) -> float | None:
        """The ridge penalty cross-validation chose."""
        return None if self.policy is None else float(self.policy.alpha_)

    def summary(self) -> dict[str, Any]:
        """Plain-data description (for tables and JSON)."""
        return {"id": self.id, "abstraction": self.abstraction.name, "parent": self.parent,
                "goal": self.goal, "num_inside": self.num_inside,
                "num_outside": self.num_outside, "policy_lambda": self.policy_lambda,
                "actions": list(self.actions)}
