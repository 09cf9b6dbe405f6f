"""Numpy helpers for a linear policy ``u = u_max sin(clip(W z + b))``: a least-squares fit to
demonstrated actions, and which actions sit past the squash's peak (where they have no gradient)."""

from __future__ import annotations

import numpy as np


def fit_linear(z: np.ndarray, actions: np.ndarray, u_max: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares gains and bias of each action on its ``mask`` inputs.

    The pre-squash targets are ``arcsin(a / u_max)``; actions within 0.1 % of the limit count as at it.

    Args:
        z: (N, Dp) policy inputs.  actions: (N, F) in the units of ``u_max`` (F,).
        mask: (F, Dp) booleans, the inputs each action may use.

    Returns:
        weights (F, Dp), zero outside ``mask``; bias (F,), rad.
    """
    target = np.arcsin(np.clip(actions / np.asarray(u_max, float), -0.999, 0.999))
    weights, bias = np.zeros(mask.shape), np.zeros(mask.shape[0])
    for f in range(mask.shape[0]):
        design = np.column_stack([z[:, mask[f]], np.ones(len(z))])
        coef = np.linalg.lstsq(design, target[:, f], rcond=None)[0]
        weights[f, mask[f]], bias[f] = coef[:-1], coef[-1]
    return weights, bias


def saturated_actions(z: np.ndarray, weights: np.ndarray, bias: np.ndarray) -> list[int]:
    """Actions whose pre-squash output ``W z + b`` is at or past +pi/2 for every row of ``z`` (N, Dp),
    or at or past -pi/2 for every row; a bias held at its bound of exactly pi/2 counts."""
    u0 = z @ np.asarray(weights, float).T + np.asarray(bias, float)
    peak = np.pi / 2 - 1e-9
    return [f for f in range(u0.shape[1]) if np.all(u0[:, f] >= peak) or np.all(u0[:, f] <= -peak)]
