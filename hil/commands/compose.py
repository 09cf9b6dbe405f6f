"""Composition of plants and links for the CLI: the one place in ``hil`` that builds the SIL plant.

``hil dive``, ``hil campaign`` (through ``sil:``), ``hil sil`` (a plant served on the wire) and
``hil sim`` (open loop) all get their plant from :func:`build_plant`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from firmware_iface.link import Link
from firmware_iface.registry import open_link, split_url
from hil.scenario import Scenario
from sim.environment import CurrentConfig
from sim.faults import FaultSchedule
from sim.params import load_params
from sim.plant import DEFAULT_DT_S, Plant
from sim.sensors import SensorConfig


def build_plant(
    *,
    noise: float = 0.0,
    faults: tuple[str, ...] | list[str] = (),
    seed: int = 0,
    eta: list[float] | None = None,
    nu: list[float] | None = None,
    params_file: Path | None = None,
    current: CurrentConfig | None = None,
    dt: float = DEFAULT_DT_S,
) -> Plant:
    """A SIL plant (the embedded MULLAYA table unless ``params_file``), reset to ``eta``/``nu``.

    Raises:
        SimError: bad parameters, fault specifications or start state.
    """
    plant = Plant(load_params(params_file) if params_file is not None else None, sensors=SensorConfig.uniform(noise),
                  current=current, faults=FaultSchedule.parse(list(faults)), dt=dt, seed=seed)
    plant.reset(eta=eta, nu=nu)
    return plant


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
    params_file: Path | None = None,
) -> Link:
    """The link for ``url``; for ``sil:`` a plant set up from the scenario (start, noise, rate), with
    the parameter table ``params_file`` (a vehicle variant) instead of MULLAYA's if given.

    Raises:
        LinkConfigError: a bad URL, or faults asked for on a real link.
    """
    scheme, _ = split_url(url)
    if scheme != "sil":
        if faults or params_file is not None:
            from firmware_iface.errors import LinkConfigError

            raise LinkConfigError("faults and plant parameters apply to the SIL plant only (sil:)")
        return open_link(url)
    variance = noise if noise is not None else (scenario.noise_variance if scenario else 0.0)
    if eta0 is None and scenario is not None:
        eta0, nu0 = sample_start(scenario, seed)
    plant = build_plant(noise=variance, faults=faults, seed=seed, eta=eta0, nu=nu0, params_file=params_file)
    options: dict[str, Any] = {"plant": plant, "realtime": realtime, "speed": speed}
    if scenario is not None:
        options["rate_hz"] = max(scenario.control_rate_hz, 10.0)
    return open_link(url, **options)
