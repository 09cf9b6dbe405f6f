"""Composition of links for the CLI: the one place in ``hil`` that builds the SIL plant itself."""

from __future__ import annotations

from typing import Any

import numpy as np

from firmware_iface.link import Link
from firmware_iface.registry import open_link, split_url
from hil.scenario import Scenario
from sim.faults import FaultSchedule
from sim.plant import Plant
from sim.sensors import SensorConfig


def sample_start(scenario: Scenario, seed: int) -> tuple[list[float], list[float]]:
    """The scenario's start state with its start-position variance and heading spread drawn from ``seed`` (eta, nu).

    Depth is kept at or below the surface.
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x57A27]))
    eta = list(scenario.start.eta)
    sigma = float(np.sqrt(scenario.start.position_variance_m2))
    for i in range(3):
        eta[i] += sigma * float(rng.standard_normal())
    eta[2] = max(eta[2], 0.0)
    if scenario.start.heading_sd_rad > 0.0:  # drawn after the position, so positions repeat with or without it
        eta[5] += scenario.start.heading_sd_rad * float(rng.standard_normal())
    return eta, list(scenario.start.nu)


def make_link(
    url: str,
    *,
    scenario: Scenario | None = None,
    seed: int = 0,
    noise: float | None = None,
    faults: tuple[str, ...] = (),
    realtime: bool = False,
    speed: float = 1.0,
    eta0: list[float] | None = None,
    nu0: list[float] | None = None,
) -> Link:
    """The link for ``url``; for ``sil:`` a plant set up from the scenario (start, noise, rate).

    Raises:
        LinkConfigError: a bad URL, or faults asked for on a real link.
    """
    scheme, _ = split_url(url)
    if scheme != "sil":
        if faults:
            from firmware_iface.errors import LinkConfigError

            raise LinkConfigError("faults can only be injected into the SIL plant (sil:)")
        return open_link(url)
    variance = noise if noise is not None else (scenario.noise_variance if scenario else 0.0)
    plant = Plant(sensors=SensorConfig.uniform(variance), faults=FaultSchedule.parse(list(faults)), seed=seed)
    if eta0 is None and scenario is not None:
        eta0, nu0 = sample_start(scenario, seed)
    plant.reset(eta=eta0, nu=nu0)
    options: dict[str, Any] = {"plant": plant, "realtime": realtime, "speed": speed}
    if scenario is not None:
        options["rate_hz"] = max(scenario.control_rate_hz, 10.0)
    return open_link(url, **options)
