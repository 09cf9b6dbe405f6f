"""Dataset: episodes, arbitrary triples (logged data), derived-feature states, shape errors."""

from __future__ import annotations

import numpy as np
import pytest

from hil.pilco.dataset import Dataset
from hil.pilco.errors import DatasetError


def test_episode_and_triples_combine() -> None:
    ds = Dataset(3, 2)
    s = np.arange(12.0).reshape(4, 3)
    a = np.ones((3, 2))
    ds.add_episode(s, a)
    ds.add_transitions(np.zeros((2, 3)), np.zeros((2, 2)), np.ones((2, 3)))
    assert len(ds) == 5 and ds.n_episodes == 1
    x, y = ds.model_data()
    assert x.shape == (5, 5) and y.shape == (5, 3)
    np.testing.assert_array_equal(y[:3], np.full((3, 3), 3.0))  # differences, not next states
    np.testing.assert_array_equal(y[3:], np.ones((2, 3)))


def test_angle_augmentation_and_input_selection() -> None:
    ds = Dataset(2, 1)
    ds.add_transitions(np.array([[1.0, np.pi / 2]]), np.array([[0.5]]), np.array([[1.5, np.pi]]))
    x, y = ds.model_data(angle_indices=(1,), dynamics_inputs=(0, 2, 3))
    np.testing.assert_allclose(x, [[1.0, 1.0, 0.0, 0.5]], atol=1e-15)
    np.testing.assert_allclose(y, [[0.5, np.pi / 2]])


@pytest.mark.parametrize(
    "states,actions,msg",
    [
        (np.zeros((4, 2)), np.zeros((3, 2)), "states"),
        (np.zeros((4, 3)), np.zeros((4, 2)), "actions"),
        (np.zeros((1, 3)), np.zeros((0, 2)), "at least 2"),
        (np.full((3, 3), np.nan), np.zeros((2, 2)), "NaN"),
    ],
)
def test_bad_episodes_are_rejected(states: np.ndarray, actions: np.ndarray, msg: str) -> None:
    with pytest.raises(DatasetError, match=msg):
        Dataset(3, 2).add_episode(states, actions)


def test_mismatched_triples_are_rejected() -> None:
    with pytest.raises(DatasetError, match="x_next"):
        Dataset(2, 1).add_transitions(np.zeros((3, 2)), np.zeros((3, 1)), np.zeros((2, 2)))
