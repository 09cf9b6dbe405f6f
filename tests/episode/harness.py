"""Run real episodes against the in-process SIL plant and keep its ground truth."""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from firmware_iface.messages import ActuatorCommand
from hil.control.constant import ConstantController
from hil.episode.session import run_dive
from hil.episode.states import EpisodeResult
from hil.logs import EpisodeLog, read_episode
from hil.navigation.ekf import NavNoise
from hil.safety.config import EnvelopeConfig, load_envelope
from sim.faults import FaultSchedule
from sim.plant import Plant
from sim.sensors import SensorConfig
from sim.sil_link import SilLink


@dataclass
class Dive:
    """An episode's result, its log, and the plant's true state after every step."""

    result: EpisodeResult
    log: EpisodeLog
    link: SilLink
    truth: np.ndarray = field(default_factory=lambda: np.zeros((0, 13)))  # t, eta, nu

    def first_time(self, column: int, predicate) -> float:  # type: ignore[no-untyped-def]
        """First true-state time at which ``predicate(truth[:, column])`` holds."""
        hits = np.nonzero(predicate(self.truth[:, column]))[0]
        return float(self.truth[hits[0], 0]) if hits.size else math.inf

    def event_names(self) -> list[str]:
        """Names of the logged events in order."""
        return [e.name for e in self.log.events]


def envelope(**changes: float) -> EnvelopeConfig:
    """The default envelope with some limits changed."""
    return load_envelope().with_limits(**changes)


def dive(
    tmp_path: Path,
    controller=None,  # type: ignore[no-untyped-def]
    *,
    command: ActuatorCommand = ActuatorCommand(2500, 0.0, 0.0),
    env: EnvelopeConfig | None = None,
    faults: tuple[str, ...] = (),
    rate_hz: float = 10.0,
    duration_s: float = 60.0,
    eta0: tuple[float, ...] = (0, 0, 2, 0, 0, 0),
    nu0: tuple[float, ...] = (1.0, 0, 0, 0, 0, 0),
    noise: float = 0.0,
    link_cls: type[SilLink] = SilLink,
) -> Dive:
    """Fly one logged episode in virtual time."""
    plant = Plant(sensors=SensorConfig.uniform(noise), faults=FaultSchedule.parse(list(faults)), seed=1)
    plant.reset(eta=list(eta0), nu=list(nu0))
    rows: list[np.ndarray] = []
    advance = plant.advance

    def recording_advance(duration: float) -> None:
        advance(duration)
        s = plant.state
        rows.append(np.r_[s.time_s, s.eta, s.nu])

    plant.advance = recording_advance  # type: ignore[method-assign]
    link = link_cls(plant=plant, rate_hz=max(rate_hz, 10.0))
    path = tmp_path / "dive.mcap"
    result = asyncio.run(run_dive(
        link, controller or ConstantController(command), env or load_envelope(), rate_hz=rate_hz,
        duration_s=duration_s, log_path=path, metadata={"test": True},
        nav_noise=NavNoise.uniform(max(noise, 1e-4)),  # the filter is told the sensors' real noise
    ))  # fmt: skip
    truth = np.array(rows).reshape(-1, 13)
    truth[:, 0] -= result.clock_start_s  # plant time -> episode time
    return Dive(result, read_episode(path), link, truth)
