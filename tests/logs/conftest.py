"""Fixtures of the log tests."""

from __future__ import annotations

import pathlib
from collections.abc import Callable
from typing import Any

import pytest

from .synth import write_episode


@pytest.fixture
def make_log(tmp_path: pathlib.Path) -> Callable[..., pathlib.Path]:
    """Factory: ``make_log(name="dive.mcap", n_ticks=100, results=True, **writer_kw)``."""

    def make(name: str = "dive.mcap", n_ticks: int = 100, **kw: Any) -> pathlib.Path:
        return write_episode(tmp_path / name, n_ticks, **kw)

    return make
