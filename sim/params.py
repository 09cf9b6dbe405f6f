"""The MULLAYA parameter table: values with units and sources, loaded from TOML and validated.

The default table is ``sim/data/mullaya.toml`` (audited from the paper's table, which is kept
verbatim in ``sim/data/mullaya_paper_table.toml``). Hydrodynamic coefficients use SNAME names
(``Xuu``, ``Muw``, ``Yrd`` for Y_rdot, ...).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from sim.errors import ParamError

SCHEMA_VERSION = 1

COEFFICIENT_NAMES: tuple[str, ...] = (
    "Xuu", "Xwq", "Xqq", "Xvr", "Xrr",
    "Yvv", "Yrr", "Yuv", "Ywp", "Yur", "Ypq", "Yuudr",
    "Zww", "Zqq", "Zuw", "Zuq", "Zvp", "Zrp", "Zuuds",
    "Kpp",
    "Mww", "Mqq", "Mrp", "Muq", "Muw", "Mvp", "Muuds",
    "Nvv", "Nrr", "Nuv", "Npq", "Nwp", "Nur", "Nuudr",
    "Xud", "Yvd", "Zwd", "Kpd", "Mqd", "Nrd", "Yrd", "Nvd", "Zqd", "Mwd",
)  # fmt: skip
LINEAR_DAMPING_NAMES: tuple[str, ...] = ("Xu", "Yv", "Zw", "Kp", "Mq", "Nr")

_SECTIONS: dict[str, tuple[str, ...]] = {
    "rigid_body": ("weight", "buoyancy", "gravity", "xg", "yg", "zg", "Ixx", "Iyy", "Izz", "length", "hull_radius"),
    "coefficients": COEFFICIENT_NAMES,
    "linear_damping": LINEAR_DAMPING_NAMES,
    "propeller": ("max_rpm", "Kt", "Kq", "time_constant", "reverse"),
    "fins": ("max_angle", "time_constant", "max_rate"),
    "surface": ("heave_damping",),
}
_POSITIVE = {
    "rigid_body": ("weight", "buoyancy", "gravity", "Ixx", "Iyy", "Izz", "length", "hull_radius"),
    "propeller": ("max_rpm", "Kt", "time_constant"),
    "fins": ("max_angle", "time_constant", "max_rate"),
}

DEFAULT_PARAMS_FILE = "mullaya.toml"


@dataclass(frozen=True)
class VehicleParams:
    """Every physical parameter of the plant, SI units (see the TOML file for each unit).

    Attributes:
        values: ``"section.name" -> value`` for every parameter.
        sources: ``"section.name" -> source text`` (paper, audit with reason, or chosen).
        origin: where the table came from (file path or ``"<default>"``).
    """

    values: Mapping[str, float]
    sources: Mapping[str, str] = field(default_factory=dict)
    origin: str = "<default>"

    def __getitem__(self, key: str) -> float:
        """Value of ``"section.name"``, e.g. ``params["coefficients.Xuu"]``."""
        try:
            return self.values[key]
        except KeyError:
            raise ParamError(f"unknown parameter {key!r}") from None

    @property
    def mass(self) -> float:
        """Rigid-body mass m = W / g, kg."""
        return self["rigid_body.weight"] / self["rigid_body.gravity"]

    def coefficient(self, name: str) -> float:
        """A hydrodynamic coefficient (or linear damping term) by its SNAME name."""
        if name in LINEAR_DAMPING_NAMES:
            return self[f"linear_damping.{name}"]
        return self[f"coefficients.{name}"]

    def with_overrides(self, overrides: Mapping[str, float]) -> "VehicleParams":
        """A copy with some ``"section.name"`` values replaced, validated again.

        Raises:
            ParamError: unknown key, non-finite value, or an inconsistent result.
        """
        values = dict(self.values)
        for key, value in overrides.items():
            if key not in values:
                raise ParamError(f"override of unknown parameter {key!r}")
            values[key] = _number(key, value, "override")
        sources = dict(self.sources) | {k: "override" for k in overrides}
        new = replace(self, values=MappingProxyType(values), sources=MappingProxyType(sources))
        _check_consistency(new)
        return new

    def mass_matrix(self) -> np.ndarray:
        """The 6x6 rigid-body plus added mass matrix M (Prestero's form, origin at CB)."""
        m = self.mass
        xg, yg, zg = (self[f"rigid_body.{k}"] for k in ("xg", "yg", "zg"))
        c = self.coefficient
        return np.array(
            [
                [m - c("Xud"), 0.0, 0.0, 0.0, m * zg, -m * yg],
                [0.0, m - c("Yvd"), 0.0, -m * zg, 0.0, m * xg - c("Yrd")],
                [0.0, 0.0, m - c("Zwd"), m * yg, -m * xg - c("Zqd"), 0.0],
                [0.0, -m * zg, m * yg, self["rigid_body.Ixx"] - c("Kpd"), 0.0, 0.0],
                [m * zg, 0.0, -m * xg - c("Mwd"), 0.0, self["rigid_body.Iyy"] - c("Mqd"), 0.0],
                [-m * yg, m * xg - c("Nvd"), 0.0, 0.0, 0.0, self["rigid_body.Izz"] - c("Nrd")],
            ]
        )


def _number(key: str, value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamError(f"{where}: {key} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParamError(f"{where}: {key} must be finite, got {value!r}")
    return value


def _check_consistency(params: VehicleParams) -> None:
    where = params.origin
    for section, names in _POSITIVE.items():
        for name in names:
            if params[f"{section}.{name}"] <= 0.0:
                raise ParamError(f"{where}: {section}.{name} must be positive, got {params[f'{section}.{name}']}")
    for name in LINEAR_DAMPING_NAMES:
        if params[f"linear_damping.{name}"] > 0.0:
            raise ParamError(f"{where}: linear_damping.{name} must be <= 0 (a damping term), got {params[f'linear_damping.{name}']}")
    if params["propeller.reverse"] != 0.0:
        raise ParamError(f"{where}: propeller.reverse must be 0: the MULLAYA ESC has no reverse")
    if params["fins.max_angle"] >= math.pi / 2:
        raise ParamError(f"{where}: fins.max_angle must be below pi/2 rad")
    eig = np.linalg.eigvalsh(0.5 * (params.mass_matrix() + params.mass_matrix().T))
    if eig.min() <= 0.0:
        raise ParamError(f"{where}: the mass matrix (rigid body + added mass) is not positive definite; check the added-mass signs")


def parse_params(document: Mapping[str, Any], origin: str = "<mapping>") -> VehicleParams:
    """Build validated parameters from a parsed TOML document.

    Raises:
        ParamError: wrong schema version, missing or unknown entries, bad values.
    """
    version = document.get("schema_version")
    if version != SCHEMA_VERSION:
        raise ParamError(f"{origin}: schema_version must be {SCHEMA_VERSION}, got {version!r}")
    unknown_sections = set(document) - set(_SECTIONS) - {"schema_version"}
    if unknown_sections:
        raise ParamError(f"{origin}: unknown section(s) {sorted(unknown_sections)}")
    values: dict[str, float] = {}
    sources: dict[str, str] = {}
    for section, names in _SECTIONS.items():
        table = document.get(section)
        if not isinstance(table, Mapping):
            raise ParamError(f"{origin}: missing section [{section}]")
        missing = [n for n in names if n not in table]
        if missing:
            raise ParamError(f"{origin}: [{section}] is missing {missing}")
        extra = sorted(set(table) - set(names))
        if extra:
            raise ParamError(f"{origin}: [{section}] has unknown entries {extra}")
        for name in names:
            entry = table[name]
            key = f"{section}.{name}"
            if not isinstance(entry, Mapping) or "value" not in entry:
                raise ParamError(f"{origin}: {key} must be a table with value, unit and source")
            if not entry.get("source"):
                raise ParamError(f"{origin}: {key} has no source")
            values[key] = _number(key, entry["value"], origin)
            sources[key] = str(entry["source"])
    params = VehicleParams(MappingProxyType(values), MappingProxyType(sources), origin)
    _check_consistency(params)
    return params


def load_params(path: str | Path | None = None) -> VehicleParams:
    """Load and validate a parameter file (the embedded MULLAYA table when ``path`` is None).

    Raises:
        ParamError: unreadable file, TOML syntax error, or invalid content.
    """
    if path is None:
        text = resources.files("sim.data").joinpath(DEFAULT_PARAMS_FILE).read_text(encoding="utf-8")
        origin = "<default mullaya.toml>"
    else:
        origin = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise ParamError(f"cannot read parameter file {origin}: {exc}") from exc
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParamError(f"{origin}: not valid TOML: {exc}") from exc
    return parse_params(document, origin)
