"""Paths: the paper's helix and its time law."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.guidance import GuidanceError, Helix, LinearRamp, StraightLine, TimedPath, paper_helix


def test_paper_helix_values() -> None:
    timed = paper_helix()
    np.testing.assert_allclose(timed.position(0.0), [60.0, 0.0, 2.0])
    t = 50.0
    w = 0.6 * t
    np.testing.assert_allclose(
        timed.position(t), [60 * math.cos(0.02618 * w), 60 * math.sin(0.02618 * w), 2 + 2 * w / 200]
    )
    assert np.linalg.norm(timed.velocity(t)) == pytest.approx(math.hypot(60 * 0.02618, 0.01) * 0.6)
    assert timed.parameter(t) == pytest.approx(30.0)


@pytest.mark.parametrize(
    "path", [Helix(), Helix(12.0, -0.3, 1.0, 0.2, (5.0, -3.0)), StraightLine((1, 2, 3), (0.5, -1, 2))]
)
def test_derivatives_match_finite_differences(path) -> None:
    h = 1e-5
    for w in (0.0, 3.7, 40.0):
        fd1 = (path.position(w + h) - path.position(w - h)) / (2 * h)
        fd2 = (path.tangent(w + h) - path.tangent(w - h)) / (2 * h)
        np.testing.assert_allclose(path.tangent(w), fd1, atol=1e-6)
        np.testing.assert_allclose(path.curvature_vector(w), fd2, atol=1e-6)


def test_timed_path_chain_rule() -> None:
    timed = TimedPath(Helix(), LinearRamp(0.6, w0=10.0))
    t, h = 12.0, 1e-5
    fd_v = (timed.position(t + h) - timed.position(t - h)) / (2 * h)
    fd_a = (timed.velocity(t + h) - timed.velocity(t - h)) / (2 * h)
    np.testing.assert_allclose(timed.velocity(t), fd_v, atol=1e-6)
    np.testing.assert_allclose(timed.acceleration(t), fd_a, atol=1e-6)


def test_degenerate_paths_raise() -> None:
    with pytest.raises(GuidanceError):
        Helix(radius_m=0.0)
    with pytest.raises(GuidanceError):
        StraightLine((0, 0, 0), (0, 0, 0))
