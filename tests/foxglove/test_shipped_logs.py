"""Every shipped scenario's log, as ``hil dive`` writes it, against Foxglove's own JSON Schemas and
Foxglove's own TypeScript MCAP reader (npm ``@foxglove/schemas``, ``@mcap/core``)."""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import jsonschema
import pytest
from click.testing import CliRunner
from mcap.reader import make_reader

from hil.cli import main
from hil.scenario import list_scenarios

from .npm_tools import node_modules, run_node

TOOLS = Path(__file__).with_name("foxglove_tools.js")
FOXGLOVE_TOPICS = {"/pose", "/events", "/scene", "/tf", "/tf_static", "/location"}


def _dive(log_dir: Path, *args: str) -> Path:
    result = CliRunner().invoke(main, ["dive", *args, "--duration", "12", "--log-dir", str(log_dir),
                                       "--origin", "-42.88,147.33"])
    assert result.exit_code == 0, result.output
    return Path(re.search(r"log: (\S+\.mcap)", result.output).group(1))


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    """One short virtual-time dive of each shipped scenario, and one without a scenario."""
    root = tmp_path_factory.mktemp("shipped")
    out = {name: _dive(root / name, "--scenario", name) for name in list_scenarios()}
    out["constant"] = _dive(root / "constant", "--controller", "constant", "--command", "1500,0,5")
    return out


@pytest.fixture(scope="module")
def foxglove_schemas() -> dict[str, dict]:
    return run_node(TOOLS, "schemas")


def _messages(path: Path) -> list[tuple[str, str, dict]]:
    with path.open("rb") as f:
        return [(s.name, c.topic, json.loads(m.data)) for s, c, m in make_reader(f).iter_messages()]


def test_every_foxglove_message_validates_against_foxglove_schemas(logs, foxglove_schemas) -> None:
    for name, path in logs.items():
        seen: set[str] = set()
        for schema_name, topic, payload in _messages(path):
            if schema_name.startswith("foxglove."):
                validator = jsonschema.validators.validator_for(foxglove_schemas[schema_name])
                validator(foxglove_schemas[schema_name]).validate(payload)
                seen.add(topic)
        assert seen == FOXGLOVE_TOPICS, name


def test_foxglove_schema_validation_can_fail(foxglove_schemas) -> None:
    # A scene entity without its model list: Foxglove's schema requires every primitive list.
    from hil.foxglove.scene import entity

    bad = entity("x", {"sec": 0, "nsec": 0})
    del bad["models"]
    schema = foxglove_schemas["foxglove.SceneUpdate"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validators.validator_for(schema)(schema).validate({"deletions": [], "entities": [bad]})


def test_every_log_opens_in_foxglove_mcap_reader_without_problems(logs) -> None:
    for name, path in logs.items():
        report = run_node(TOOLS, "read", str(path))
        assert report["problems"] == [], name
        assert report["chunks"] > 0 and report["metadata"] >= 2
        counts: dict[str, int] = {}
        for _, topic, _ in _messages(path):
            counts[topic] = counts.get(topic, 0) + 1
        assert report["messages"] == sum(counts.values())
        assert {t: c["count"] for t, c in report["channels"].items() if c["count"]} == counts


def test_foxglove_reader_reports_a_broken_file(tmp_path, logs) -> None:
    # The same log cut short has no summary: the indexed reader must refuse it, not read it quietly.
    data = logs["waypoint"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    proc = subprocess.run(["node", str(TOOLS), "read", str(cut)], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, NODE_PATH=str(node_modules())))
    assert proc.returncode != 0
