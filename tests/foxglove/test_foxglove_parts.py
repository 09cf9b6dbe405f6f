"""The Foxglove parts on their own: option values, the scene, the margins, the fix, the layout, the
live server's sink."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from hil.cli import main
from hil.errors import ConfigError
from hil.foxglove.address import GeoOrigin, parse_origin, parse_server_address
from hil.foxglove.dive_scene import DiveScene, fence_margin
from hil.foxglove.errors import FoxgloveConfigError, FoxgloveServerError
from hil.foxglove.geo import EARTH_RADIUS_M, ned_to_geodetic
from hil.foxglove.layout import dive_layout, layout_topics, shipped_layout
from hil.foxglove.scene import HULL_LENGTH_M, course_of, scene_update
from hil.logs.scene_schemas import ALL_TOPICS, SCENE_TOPICS
from hil.safety.config import load_envelope, tightened_by
from hil.scenario import load_scenario
from hil.scenario.loader import scenario_from_dict


# ----- option values ---------------------------------------------------------------------------
@pytest.mark.parametrize("text, host, port, loopback", [
    ("8765", "127.0.0.1", 8765, True), ("0", "127.0.0.1", 0, True), ("localhost:9000", "localhost", 9000, True),
    ("0.0.0.0:8765", "0.0.0.0", 8765, False), ("[::1]:8765", "::1", 8765, True), ("10.0.0.2:1", "10.0.0.2", 1, False),
])  # fmt: skip
def test_server_address_parses(text, host, port, loopback) -> None:
    a = parse_server_address(text)
    assert (a.host, a.port, a.loopback) == (host, port, loopback)


@pytest.mark.parametrize("text", ["", "abc", "host:", ":8765", "127.0.0.1:65536", "::1:80", "1.2.3.4:-1", "a b:80"])
def test_bad_server_addresses_are_config_errors(text) -> None:
    with pytest.raises(FoxgloveConfigError) as info:
        parse_server_address(text)
    assert isinstance(info.value, ConfigError)


@pytest.mark.parametrize("text", ["1,2,3", "north,east", "90,0", "0,181", "nan,0"])
def test_bad_origins_are_config_errors(text) -> None:
    with pytest.raises(FoxgloveConfigError):
        parse_origin(text)


@pytest.mark.parametrize("command", [["dive", "--scenario", "depth"], ["campaign", "depth", "--yes"]])
@pytest.mark.parametrize("option", [["--foxglove", "8765x"], ["--foxglove", "::1:80"], ["--origin", "-95,147"]])
def test_a_bad_value_is_one_error_line_before_anything_starts(tmp_path, command, option) -> None:
    dirs = ["--log-dir", str(tmp_path / "d")] if command[0] == "dive" else ["--run-dir", str(tmp_path / "r")]
    result = CliRunner().invoke(main, [*command, *dirs, *option])
    assert result.exit_code == 1
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: FoxgloveConfigError: "), result.output
    assert isinstance(result.exception, SystemExit), "an expected error, not a crash"
    assert not (tmp_path / "d").exists() and not (tmp_path / "r").exists()


def test_scenario_origin_keys() -> None:
    import tomllib
    from importlib import resources

    data = tomllib.loads((resources.files("hil") / "scenarios" / "depth.toml").read_text())
    assert scenario_from_dict(data).origin_deg is None
    data["scenario"].update(origin_lat_deg=-42.88, origin_lon_deg=147.33)
    assert scenario_from_dict(data).origin_deg == (-42.88, 147.33)
    del data["scenario"]["origin_lon_deg"]
    with pytest.raises(ConfigError, match="origin_lon_deg"):
        scenario_from_dict(data)


# ----- geometry ----------------------------------------------------------------------------------
def test_fence_margin_is_signed_distance() -> None:
    box = ((-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0))
    assert fence_margin(box, 0.0, 0.0) == pytest.approx(10.0)
    assert fence_margin(box, 8.0, 0.0) == pytest.approx(2.0)
    assert fence_margin(box, 13.0, 0.0) == pytest.approx(-3.0)
    assert fence_margin(box, 13.0, 14.0) == pytest.approx(-5.0)


def test_geodetic_offsets() -> None:
    origin = GeoOrigin(-42.88, 147.33)
    lat, lon = ned_to_geodetic(origin, 1000.0, 0.0)
    assert lat - origin.lat_deg == pytest.approx(math.degrees(1000.0 / EARTH_RADIUS_M))
    assert lon == pytest.approx(origin.lon_deg)
    lat, lon = ned_to_geodetic(origin, 0.0, 1000.0)
    east_deg = lon - origin.lon_deg
    # East is farther in degrees than north by 1 / cos(lat).
    assert east_deg == pytest.approx(math.degrees(1000.0 / EARTH_RADIUS_M) / math.cos(math.radians(-42.88)))


def _scene(name: str):
    sc = load_scenario(name)
    env = tightened_by(load_envelope(), sc.envelope)
    return sc, env, scene_update(course_of(sc), env, {"sec": 0, "nsec": 0})


def test_waypoint_scene_has_targets_with_both_radii() -> None:
    sc, env, scene = _scene("waypoint")
    ents = {e["id"]: e for e in scene["entities"]}
    spheres = ents["course/targets"]["spheres"]
    assert len(spheres) == 2 * len(sc.course.targets_m)
    sizes = sorted({s["size"]["x"] for s in spheres})
    assert sizes == [2 * sc.course.stop_radius_m, 2 * sc.course.switch_radius_m]
    centres = {tuple(s["pose"]["position"].values()) for s in spheres}
    assert centres == {tuple(p) for p in sc.course.targets_m}
    planes = sorted(c["pose"]["position"]["z"] for c in ents["envelope/depth_limits"]["cubes"])
    assert planes == [env.soft_max_depth_m, env.hard_max_depth_m]
    fence = ents["envelope/geofence"]["lines"][0]
    assert [(p["x"], p["y"]) for p in fence["points"]] == list(env.geofence_polygon_ne)
    hull = ents["vehicle/hull"]
    assert hull["frame_id"] == "vehicle" and hull["frame_locked"]
    assert hull["cylinders"][0]["size"]["z"] == HULL_LENGTH_M
    assert ents["course/path"]["lines"] == []


def test_path_scene_draws_the_helix() -> None:
    sc, _, scene = _scene("path")
    ents = {e["id"]: e for e in scene["entities"]}
    (strip,) = ents["course/path"]["lines"]
    assert strip["type"] == 0 and len(strip["points"]) > 100
    helix = sc.course.helix
    for p in strip["points"]:
        r = math.hypot(p["x"] - helix.center_m[0], p["y"] - helix.center_m[1])
        assert r == pytest.approx(helix.radius_m)
    assert ents["course/targets"]["spheres"] == []


class _Log:
    closed = False

    def __init__(self) -> None:
        self.messages: list[tuple[str, float, dict]] = []

    def publish(self, topic, t_s, payload) -> None:
        self.messages.append((topic.name, t_s, payload))


class _Tick:
    def __init__(self, t, x, y, z, psi=0.0) -> None:
        from hil.navstate import NavState

        self.t_s = t
        self.state = NavState(x, y, z, 0.0, 0.05, psi, 1.0, 0, 0, 0, 0, 0)


def test_dive_scene_switches_targets_and_measures_margins() -> None:
    sc = load_scenario("waypoint")
    env = tightened_by(load_envelope(), sc.envelope)
    log = _Log()
    scene = DiveScene(env, course_of(sc), GeoOrigin(-42.88, 147.33))
    scene.start(log)  # type: ignore[arg-type]
    assert [m[0] for m in log.messages] == ["/tf_static", "/scene"]
    first, second = sc.course.targets_m[:2]
    scene.on_tick(_Tick(1.0, 0.0, 0.0, 1.0))
    near = (first[0] + 0.5 * sc.course.switch_radius_m, first[1], first[2])
    scene.on_tick(_Tick(2.0, *near, psi=3.0))
    scene.on_tick(_Tick(3.0, *near, psi=-3.0))  # across the +-pi seam: a small turn, not 6 rad
    refs = [m[2] for m in log.messages if m[0] == "/course/reference"]
    assert refs[0]["target_index"] == 0 and refs[1]["target_index"] == 1
    assert (refs[1]["x"], refs[1]["y"], refs[1]["z"]) == tuple(second)
    margins = [m[2] for m in log.messages if m[0] == "/envelope/margins"]
    assert margins[0]["hard_depth_m"] == pytest.approx(env.hard_max_depth_m - 1.0)
    assert margins[0]["pitch_rad"] == pytest.approx(env.max_pitch_rad - 0.05)
    turned = 3.0 + (2 * math.pi - 6.0)
    assert margins[2]["heading_rad"] == pytest.approx(env.max_heading_change_rad - turned)
    tf = [m[2] for m in log.messages if m[0] == "/tf"]
    assert tf[1]["translation"] == {"x": near[0], "y": near[1], "z": near[2]}
    assert {m[0] for m in log.messages} == {t.name for t in SCENE_TOPICS}


# ----- layout ------------------------------------------------------------------------------------
def test_shipped_layout_is_the_generated_one_and_names_only_logged_fields() -> None:
    layout = shipped_layout()
    assert layout == dive_layout()
    schemas = {t.name: t.schema for t in ALL_TOPICS}
    text = json.dumps(layout)
    for path in set(re.findall(r'"value": ?"([^"]+)"', text)):
        topic, field = path.split(".", 1)
        assert field in schemas[topic]["properties"], path
    assert layout_topics(layout) <= set(schemas)
    panels = set(re.findall(r'"panelType": ?"(\w+)"', text))
    assert {"ThreeDee", "Plot", "Map", "Log"} <= panels


def test_review_layout_drops_panels_without_data(tmp_path) -> None:
    result = CliRunner().invoke(main, ["dive", "--scenario", "depth", "--duration", "4", "--log-dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    log = re.search(r"log: (\S+\.mcap)", result.output).group(1)
    from mcap.reader import make_reader

    with open(log, "rb") as f:
        (record,) = [m for m in make_reader(f).iter_metadata() if m.name == "mullaya.log"]
    assert (record.metadata["format_version"], record.metadata["layout_version"]) == ("1", "1.1")
    out = tmp_path / "layout.json"
    result = CliRunner().invoke(main, ["review", log, "--no-plots", "--foxglove-layout", str(out)])
    assert result.exit_code == 0, result.output
    layout = json.loads(out.read_text())
    assert "/location" not in layout_topics(layout)  # no origin: no Map panel
    assert "/course/reference" in layout_topics(layout)
    assert '"Map"' not in json.dumps(layout)


# ----- live server -------------------------------------------------------------------------------
def test_live_server_drops_and_counts_when_its_queue_is_full() -> None:
    pytest.importorskip("foxglove")
    import threading

    from hil.foxglove.address import ServerAddress
    from hil.foxglove.live import LiveServer

    with LiveServer(ServerAddress("127.0.0.1", 0), queue_size=2) as server:
        with pytest.raises(FoxgloveServerError):
            LiveServer(ServerAddress("127.0.0.1", server.port))  # the port is taken
        for topic in ALL_TOPICS:
            server.add_topic(topic)
        taken, release = threading.Event(), threading.Event()
        send = server._send

        def stuck_send(*args):  # a publisher that cannot keep up
            taken.set()
            release.wait(10.0)
            send(*args)

        server._send = stuck_send  # type: ignore[method-assign]
        server.publish("/pose", 0, b"{}")
        assert taken.wait(10.0)
        for k in range(100):
            server.publish("/pose", k, b"{}")  # returns at once although the publisher is stuck
        assert server.stats.dropped == 98  # two fit in the queue, the rest are dropped and counted
        release.set()
    assert server.stats.published == 3


class _Sink:
    def __init__(self) -> None:
        self.topics: list[str] = []
        self.messages: list[tuple[str, int, bytes]] = []

    def add_topic(self, topic) -> None:
        self.topics.append(topic.name)

    def publish(self, topic, log_time_ns, data) -> None:
        self.messages.append((topic, log_time_ns, data))


def test_a_campaign_dive_fans_out_to_the_sink_with_its_phase_course(tmp_path) -> None:
    import asyncio

    from firmware_iface.messages import ActuatorCommand
    from hil.commands.campaign import SilFlyer
    from hil.control.constant import ConstantController

    sc = load_scenario("waypoint")
    env = tightened_by(load_envelope(), sc.envelope)
    from hil.commands.foxglove_options import FoxgloveView

    flyer = SilFlyer("sil:", sc, env)
    sink = _Sink()
    FoxgloveView(origin=GeoOrigin(-42.88, 147.33), sink=sink).attach(flyer)
    log = tmp_path / "train.mcap"
    asyncio.run(flyer.fly(ConstantController(ActuatorCommand(1500.0, 0.0, 0.0)), duration_s=2.0, log_path=log,
                          seed=0, metadata={"scenario": "waypoint", "phase": "train"}))
    assert set(sink.topics) == {t.name for t in ALL_TOPICS}
    from mcap.reader import make_reader

    with log.open("rb") as f:
        logged = [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages(log_time_order=False)]
    assert sink.messages == logged  # the same bytes, topics and times as the log, in the order written
    (scene,) = [json.loads(d) for t, _, d in sink.messages if t == "/scene"]
    targets = next(e for e in scene["entities"] if e["id"] == "course/targets")
    centres = {tuple(s["pose"]["position"].values()) for s in targets["spheres"]}
    assert centres == {tuple(p) for p in sc.targets("train")}  # the training course, not the test one
    assert any(t == "/location" for t, _, _ in sink.messages)
