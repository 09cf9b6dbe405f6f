"""The parameter table: provenance of every value, the audit, and broken files."""

from __future__ import annotations

import math
import re
import tomllib
from importlib import resources
from pathlib import Path

import pytest

from sim.errors import ParamError
from sim.params import COEFFICIENT_NAMES, load_params


def _default_text() -> str:
    return resources.files("sim.data").joinpath("mullaya.toml").read_text()


def test_every_parameter_has_a_unit_and_a_source() -> None:
    doc = tomllib.loads(_default_text())
    for section, table in doc.items():
        if section == "schema_version":
            continue
        for name, entry in table.items():
            assert entry["unit"], f"{section}.{name} has no unit"
            assert re.match(r"[a-z]+", entry["source"])[0] in ("paper", "audit", "chosen"), f"{section}.{name}"


def test_audited_values_differ_from_the_raw_table_and_say_why() -> None:
    params = load_params()
    raw = tomllib.loads(resources.files("sim.data").joinpath("mullaya_paper_table.toml").read_text())["coefficients"]
    audited = {"Nrd": "Nrdot", "Kpd": "Kpdot", "Zqd": "Zqdot", "Yrd": "Yrdot", "Xrr": "Xrr", "Nvv": "Nvv", "Nwp": "Nwp"}
    for ours, theirs in audited.items():
        key = f"coefficients.{ours}"
        assert params[key] != raw[theirs], ours
        assert params.sources[key].startswith("audit:"), ours
    # The audit's identities now hold.
    c = params.coefficient
    assert c("Zqd") == c("Mwd") and c("Yrd") == c("Nvd") and c("Nrd") == c("Mqd")
    assert c("Nvv") == -c("Mww") and c("Xrr") == -c("Yrd") and c("Nwp") == c("Zqd")
    assert c("Kpd") < 0


def test_roll_natural_frequency_matches_the_documented_value() -> None:
    p = load_params()
    omega = math.sqrt(p["rigid_body.weight"] * p["rigid_body.zg"] / (p["rigid_body.Ixx"] - p.coefficient("Kpd")))
    assert omega == pytest.approx(7.1, abs=0.05)


def test_all_coefficients_present() -> None:
    p = load_params()
    assert all(isinstance(p.coefficient(n), float) for n in COEFFICIENT_NAMES)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("Xuu = { value = -2.8,", "Xuu = { value = nan,"), "finite"),
        (lambda t: t.replace('Xuu = { value = -2.8,', 'Xuu = { value = "fast",'), "number"),
        (lambda t: t.replace("schema_version = 1", "schema_version = 7"), "schema_version"),
        (lambda t: t.replace("[surface]", "[surfaces]"), "section"),
        (lambda t: t + "\nbogus = { value = 1.0, unit = \"1\", source = \"chosen\" }\n", "unknown entries"),
        (lambda t: "\n".join(l for l in t.splitlines() if not l.startswith("Muw ")), "missing"),
        (lambda t: t.replace("Ixx = { value = 0.083,", "Ixx = { value = -0.083,"), "positive"),
        (lambda t: t.replace("Yvd = { value = -29.64,", "Yvd = { value = 29.64,"), "positive definite"),
        (lambda t: t.replace('source = "paper (Mqdot)"', 'source = ""'), "no source"),
        (lambda t: t.replace("Kp = { value = -0.27,", "Kp = { value = 0.27,"), "damping"),
        (lambda t: t[: len(t) // 2] + " = = =", "TOML"),
    ],
)
def test_broken_parameter_file_gives_a_clear_error(tmp_path: Path, edit, message: str) -> None:
    path = tmp_path / "broken.toml"
    path.write_text(edit(_default_text()))
    with pytest.raises(ParamError, match=message) as info:
        load_params(path)
    assert str(path) in str(info.value), "the error names the file"


def test_missing_file_is_a_param_error(tmp_path: Path) -> None:
    with pytest.raises(ParamError, match="cannot read"):
        load_params(tmp_path / "nope.toml")


def test_overrides_are_validated() -> None:
    p = load_params()
    assert p.with_overrides({"rigid_body.zg": 0.03})["rigid_body.zg"] == 0.03
    with pytest.raises(ParamError, match="unknown"):
        p.with_overrides({"rigid_body.zz": 1.0})
    with pytest.raises(ParamError, match="finite"):
        p.with_overrides({"rigid_body.zg": float("inf")})
