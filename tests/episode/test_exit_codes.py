"""``hil dive``'s exit status tells a script how the dive ended (README, "Exit codes")."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from hil.cli import main
from hil.errors import ExitCode


@pytest.mark.parametrize(("extra", "code", "words"), [
    ((), ExitCode.OK, "timed_out"),
    (("--fault", "nan:depth@2"), ExitCode.ABORTED, "aborted"),
])
def test_a_dive_exits_with_its_outcome(tmp_path: Path, extra: tuple[str, ...], code: int, words: str) -> None:
    result = CliRunner().invoke(main, ["dive", "--controller", "constant", "--command", "1500,0,0", "--duration", "5",
                                       "--log-dir", str(tmp_path), *extra])
    assert result.exit_code == code, result.output
    assert result.output.splitlines()[0].startswith(words) or words in result.output, result.output
    assert len(list(tmp_path.glob("*.mcap"))) == 1, "the log is written either way"


def test_a_bad_fault_is_one_line_and_flies_nothing(tmp_path: Path) -> None:
    result = CliRunner().invoke(main, ["dive", "--controller", "constant", "--command", "1500,0,0", "--duration", "5",
                                       "--log-dir", str(tmp_path), "--fault", "boil:depth"])
    assert result.exit_code == ExitCode.ERROR and isinstance(result.exception, SystemExit), result.exception
    assert result.output.startswith("Error: FaultSpecError: ") and len(result.output.strip().splitlines()) == 1
    assert not list(tmp_path.glob("*.mcap"))
