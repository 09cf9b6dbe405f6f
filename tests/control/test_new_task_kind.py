"""docs/architecture.md, "How to add a task kind", followed once: a heading-hold kind in one module
(here, this test) plus a scenario file, then loaded, flown by the CLI and set up for learning."""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from firmware_iface.angles import wrap_angle
from firmware_iface.messages import ActuatorCommand
from hil.cli import main
from hil.control.base import Controller, StepClock
from hil.episode.states import EpisodeResult
from hil.learning.spec import learning_spec
from hil.navstate import NavState
from hil.safety.config import load_envelope, tightened_by
from hil.scenario import ScenarioError, TaskKind, load_scenario, register
from hil.scenario.kinds import kind_names, unregister
from hil.scenario.kinds.base import autopilot


# ----- the new module: course, guidance, controller, kind -----------------------------------------
@dataclass(frozen=True)
class HeadingCourse:
    heading_rad: float
    speed_m_s: float
    depth_m: float
    duration_s: float


@dataclass(frozen=True)
class HeadingReference:
    e_psi: float
    e_u: float
    e_z: float

    def errors(self) -> dict[str, float]:
        return {"e_psi": self.e_psi, "e_u": self.e_u, "e_z": self.e_z}


class HeadingGuidance:
    done = False

    def __init__(self, course: HeadingCourse) -> None:
        self.course = course

    def reset(self) -> None:
        pass

    def update(self, t: float, state: NavState) -> HeadingReference:
        c = self.course
        return HeadingReference(wrap_angle(c.heading_rad - state.psi), c.speed_m_s - state.u, c.depth_m - state.z)


class HeadingPid:
    done = False

    def __init__(self, guidance: HeadingGuidance, sc: Any) -> None:
        self.guidance, self.autopilot, self.clock = guidance, autopilot(sc, "speed"), StepClock(sc.dt_s)

    def reset(self) -> None:
        self.autopilot.reset()
        self.clock.reset()

    def internals(self) -> dict[str, float]:
        return dict(self.autopilot.last)

    def __call__(self, t: float, state: NavState) -> ActuatorCommand:
        ref = self.guidance.update(t, state)
        theta_d = max(-0.3, min(0.3, -0.2 * ref.e_z))  # nose down to go deeper
        c = self.guidance.course
        return self.autopilot.command(t, self.clock.step(t), state, c.speed_m_s, c.heading_rad, theta_d)


class HeadingHoldTask(TaskKind):
    name = "heading-hold"
    guidance_states = ("e_psi", "e_u", "e_z")
    required_loops = ("speed", "heading", "pitch")
    metric = "heading_rmse_deg"
    metric_names = ("heading_rmse_deg",)
    uses_targets = False

    def read_course(self, top: Any) -> HeadingCourse:
        sec = top.sub("heading")
        course = HeadingCourse(math.radians(sec.num("heading_deg")), sec.num("speed_m_s", positive=True),
                               sec.num("depth_m", lo=0.0), sec.num("duration_s", positive=True))
        sec.close()
        return course

    def check(self, sc: Any) -> None:
        if sc.course.depth_m > sc.envelope.max_depth_m:
            raise ScenarioError(f"{sc.source}: [heading].depth_m below the envelope")

    def test_duration_s(self, sc: Any) -> float:
        return sc.course.duration_s

    def make_guidance(self, sc: Any, phase: str = "test") -> HeadingGuidance:
        return HeadingGuidance(sc.course)

    def make_controller(self, sc: Any, kind: str, phase: str = "test") -> Controller:
        return HeadingPid(self.make_guidance(sc, phase), sc)

    def metrics(self, sc: Any, result: EpisodeResult) -> dict[str, Any]:
        traj = np.asarray(result.trajectory, float)
        late = traj[traj[:, 0] > 10.0]
        err = wrap_angle(sc.course.heading_rad - late[:, 6])
        return {"heading_rmse_deg": float(np.degrees(np.sqrt(np.mean(err**2))))}

    def success(self, metrics: dict[str, Any], result: EpisodeResult, baseline: dict[str, Any] | None) -> bool:
        return result.abort is None and metrics["heading_rmse_deg"] < 10.0


# ----- the scenario file: the waypoint file with a [heading] course instead of [guidance] --------
def heading_file(tmp_path: Path) -> Path:
    text = resources.files("hil.scenarios").joinpath("waypoint.toml").read_text()
    text = text.replace('kind = "waypoint"', 'kind = "heading-hold"')
    text = re.sub(r"(?ms)^\[guidance\].*?(?=^\[training\])",
                  "[heading]\nheading_deg = 45.0\nspeed_m_s = 1.2\ndepth_m = 3.0\nduration_s = 40.0\n\n", text)
    text = re.sub(r"(?m)^targets_m = \[\[40.0, 40.0, 10.0\]\]\n", "", text)
    text = re.sub(r"(?m)^state = .*$", 'state = ["e_psi", "e_u"]', text)
    text = re.sub(r"(?m)^cost_target = .*$", "cost_target = [0.0, 0.0]", text)
    text = re.sub(r"(?m)^cost_weights = .*$", "cost_weights = [1.0, 4.0]", text)
    text = re.sub(r"(?m)^cost_widths = .*$", "", text)
    text = re.sub(r"(?m)^channels = .*$", "", text)
    text = re.sub(r"(?m)^policy_inputs = .*$", 'policy_inputs = ["e_psi", "e_u", "r"]', text)
    path = tmp_path / "heading.toml"
    path.write_text(text)
    return path


@pytest.fixture
def heading_kind() -> Iterator[HeadingHoldTask]:
    task = register(HeadingHoldTask())
    yield task
    unregister(task.name)


def test_a_fourth_kind_is_one_module_and_a_scenario_file(heading_kind: HeadingHoldTask, tmp_path: Path) -> None:
    path = heading_file(tmp_path)
    sc = load_scenario(path)
    assert sc.task is heading_kind and sc.kind == "heading-hold" and "heading-hold" in kind_names()
    assert sc.targets("test") == () and sc.duration_s("test") == 40.0 and sc.duration_s("train") == 12.0
    # The learning side takes it as it is: the state is the kind's errors plus the extra state.
    spec = learning_spec(sc, tightened_by(load_envelope(), sc.envelope))
    assert spec.state_names[:2] == ("e_psi", "e_u") and spec.breach_limits() == []
    # The CLI flies its baseline and prints its metric.
    result = CliRunner().invoke(main, ["dive", "--scenario", str(path), "--controller", "pid", "--seed", "1",
                                       "--log-dir", str(tmp_path / "logs")])
    assert result.exit_code == 0, result.output
    rmse = float(re.search(r"heading_rmse_deg: ([0-9.]+)", result.output).group(1))  # type: ignore[union-attr]
    assert rmse < 10.0, result.output


def test_an_unregistered_kind_is_a_clear_scenario_error(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"\[scenario\]\.kind: must be one of depth, path, waypoint"):
        load_scenario(heading_file(tmp_path))
