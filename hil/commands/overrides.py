"""``KEY=VALUE`` overrides of a scenario file (``hil sweep --set/--grid``): the variant as TOML text.

A key is ``plant`` (a plant parameter table, a vehicle variant) or a dotted path into the scenario
file (``training.duration_s``, ``policy.inducing_points``, ``controller.loops.speed.kp``). Values
are TOML values (``4``, ``0.5``, ``true``, ``"pid"``); a bare word is taken as a string.
"""

from __future__ import annotations

import copy
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hil.errors import ConfigError
from hil.scenario import scenario_from_dict

PLANT = "plant"


class OverrideError(ConfigError):
    """A ``KEY=VALUE`` that does not parse, or names no key of the scenario."""


@dataclass(frozen=True)
class Override:
    """One ``KEY=VALUE``: the dotted key and the parsed value."""

    key: str
    value: Any

    @property
    def label(self) -> str:
        """A file-name-safe ``key=value`` (a plant file by its name)."""
        value = Path(str(self.value)).stem if self.key == PLANT else self.value
        return re.sub(r"[^A-Za-z0-9_.=+-]", "_", f"{self.key.split('.')[-1]}={value}")


def parse_value(text: str) -> Any:
    """A TOML value, or the text itself when it is none."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_override(text: str) -> Override:
    """``KEY=VALUE`` -> :class:`Override`.

    Raises:
        OverrideError: no ``=``, or an empty key.
    """
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise OverrideError(f"expected KEY=VALUE, got {text!r}")
    return Override(key.strip(), parse_value(value.strip()))


def parse_grid(text: str) -> list[Override]:
    """``KEY=V1,V2,...`` -> one :class:`Override` per value.

    Raises:
        OverrideError: no ``=`` or no values.
    """
    key, sep, values = text.partition("=")
    if not sep or not key.strip() or not values.strip():
        raise OverrideError(f"expected KEY=V1,V2,..., got {text!r}")
    return [Override(key.strip(), parse_value(v.strip())) for v in values.split(",")]


def apply(data: dict[str, Any], overrides: list[Override], source: str) -> dict[str, Any]:
    """A copy of the scenario's TOML ``data`` (``hil.scenario.scenario_data``) with ``overrides``
    (``plant`` aside), validated as a scenario.

    Raises:
        OverrideError: a key that leads nowhere (through a value, not a table).
        ScenarioError: the variant is not a valid scenario (an unknown key, a bad value).
    """
    data = copy.deepcopy(data)
    for o in overrides:
        if o.key == PLANT:
            continue
        *path, last = o.key.split(".")
        table = data
        for part in path:
            table = table.setdefault(part, {})
            if not isinstance(table, dict):
                raise OverrideError(f"{o.key}: {part} is a value, not a section")
        table[last] = o.value
    scenario_from_dict(data, f"{source} with {', '.join(f'{o.key}={o.value}' for o in overrides)}")
    return data


def plant_of(overrides: list[Override]) -> str | None:
    """The plant parameter file an override names (the last), or None."""
    plants = [str(o.value) for o in overrides if o.key == PLANT]
    return plants[-1] if plants else None
