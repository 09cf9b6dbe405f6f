"""``hil sim``: the open-loop run a person pokes the plant with."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from click.testing import CliRunner

from hil.cli import main


def _run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, ["sim", *args])
    # An expected error ends in SystemExit (click's one line), a crash in the exception itself.
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    return result.exit_code, result.output


def test_writes_one_row_per_tenth_of_a_second(tmp_path: Path) -> None:
    out = tmp_path / "run.csv"
    code, text = _run("--rpm", "3000", "--rudder", "10", "--elevator", "0", "--duration", "20",
                      "--depth", "5", "--speed", "1", "--seed", "2", "--csv", str(out))
    assert code == 0, text
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 201
    for column in "t,x,y,z,phi,theta,psi,u,v,w,p,q,r".split(","):
        assert column in rows[0]
    first, last = rows[0], rows[-1]
    assert float(first["z"]) == 5.0 and float(first["u"]) == 1.0 and float(first["psi"]) == 0.0
    assert float(last["t"]) == 20.0
    assert float(last["psi"]) < -1.0, "positive rudder turns the nose to port"
    assert math.isclose(float(rows[1]["t"]) - float(rows[0]["t"]), 0.1)


def test_bad_input_is_one_clear_line_and_no_file(tmp_path: Path) -> None:
    out = tmp_path / "run.csv"
    for args, words in [
        (("--rpm", "-100"), "reverse"),
        (("--rpm", "nan"), "finite"),
        (("--rpm", "100", "--rudder", "40"), "rudder_rad"),
        (("--rpm", "100", "--fault", "boil:depth"), "fault"),
        (("--rpm", "100", "--dt", "0"), "dt"),
    ]:
        code, text = _run(*args, "--duration", "5", "--csv", str(out))
        assert code != 0
        assert words in text and text.strip().splitlines()[-1].startswith("Error: "), text
        assert not out.exists()


def test_broken_parameter_file(tmp_path: Path) -> None:
    bad = tmp_path / "p.toml"
    bad.write_text("schema_version = 1\n[rigid_body]\n")
    code, text = _run("--rpm", "100", "--duration", "1", "--params", str(bad), "--csv", str(tmp_path / "o.csv"))
    assert code != 0 and "ParamError" in text and "missing" in text
