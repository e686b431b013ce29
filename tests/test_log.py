"""Tests of the MCAP log (coop_manip.record.log): format, Foxglove compatibility, robustness."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

import coop_manip
from coop_manip.record import cdr, channels
from coop_manip.record import log as logmod
from coop_manip.record import reader as reader_module
from coop_manip.record import writer as writer_module
from coop_manip.record.log import (
    LOG_FIELDS,
    STATE_TOPICS,
    TOPIC_OBJECT,
    TOPIC_REFERENCE,
    TOPIC_ROBOTS,
    TOPIC_SCENE,
    TOPIC_TF,
    LogError,
    LogSample,
    LogWriter,
    MemoryLog,
    SceneGeometry,
    Sink,
    log_summary,
    read_log,
)

DOCS = Path(__file__).resolve().parents[1] / "docs" / "log-format.md"
DATA = Path(__file__).resolve().parent / "data"

MODEL_XML = """<mujoco model="log_test">
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <body name="object" pos="0 0 0.03">
      <joint name="x" type="slide" axis="1 0 0"/>
      <geom type="box" size="0.5 0.3 0.02" mass="2"/>
    </body>
  </worldbody>
</mujoco>
"""

SCENARIO = {"controller.kind": "cb-ants", "object.mass": "2.0", "robots.n": "3"}

# The fields, in order, of Foxglove's ROS 2 definitions (foxglove/schemas,
# ros_foxglove_msgs/ros2/*.msg) and of the ROS 2 types they use: CDR is positional, so the
# order is the wire format.
FOXGLOVE_FIELDS = {
    "foxglove_msgs/SceneUpdate": ["deletions", "entities"],
    "foxglove_msgs/SceneEntityDeletion": ["timestamp", "type", "id"],
    "foxglove_msgs/SceneEntity": [
        "timestamp",
        "frame_id",
        "id",
        "lifetime",
        "frame_locked",
        "metadata",
        "arrows",
        "cubes",
        "spheres",
        "cylinders",
        "lines",
        "triangles",
        "texts",
        "models",
    ],
    "builtin_interfaces/Time": ["sec", "nanosec"],
    "builtin_interfaces/Duration": ["sec", "nanosec"],
    "foxglove_msgs/ArrowPrimitive": [
        "pose",
        "shaft_length",
        "shaft_diameter",
        "head_length",
        "head_diameter",
        "color",
    ],
    "geometry_msgs/Pose": ["position", "orientation"],
    "geometry_msgs/Point": ["x", "y", "z"],
    "geometry_msgs/Vector3": ["x", "y", "z"],
    "geometry_msgs/Quaternion": ["x", "y", "z", "w"],
    "foxglove_msgs/Color": ["r", "g", "b", "a"],
    "foxglove_msgs/KeyValuePair": ["key", "value"],
    "foxglove_msgs/CubePrimitive": ["pose", "size", "color"],
    "foxglove_msgs/SpherePrimitive": ["pose", "size", "color"],
    "foxglove_msgs/CylinderPrimitive": ["pose", "size", "bottom_scale", "top_scale", "color"],
    "foxglove_msgs/LinePrimitive": [
        "type",
        "pose",
        "thickness",
        "scale_invariant",
        "points",
        "color",
        "colors",
        "indices",
    ],
    "foxglove_msgs/TriangleListPrimitive": ["pose", "points", "color", "colors", "indices"],
    "foxglove_msgs/TextPrimitive": [
        "pose",
        "billboard",
        "font_size",
        "scale_invariant",
        "color",
        "text",
    ],
    "foxglove_msgs/ModelPrimitive": [
        "pose",
        "scale",
        "color",
        "override_color",
        "url",
        "media_type",
        "data",
    ],
    "foxglove_msgs/FrameTransforms": ["transforms"],
    "foxglove_msgs/FrameTransform": [
        "timestamp",
        "parent_frame_id",
        "child_frame_id",
        "translation",
        "rotation",
    ],
}


# --------------------------------------------------------------------------------------------
# helpers


def make_geometry(n: int) -> SceneGeometry:
    angles = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return SceneGeometry(
        outline=np.array([[-0.5, -0.3], [0.5, -0.3], [0.5, 0.3], [-0.5, 0.3]]),
        thickness=0.04,
        height=0.03,
        contact_points=np.column_stack([0.5 * np.cos(angles), 0.3 * np.sin(angles)]),
        robot_radius=0.1,
        robot_ids=tuple(range(1, n + 1)),
    )


def make_samples(n: int, count: int = 100, seed: int = 0, dt: float = 0.02) -> list[LogSample]:
    rng = np.random.default_rng(seed)
    samples = []
    for k in range(count):
        torque = np.zeros(n)
        torque[0] = rng.normal()
        named = dict(
            object_position=rng.normal(size=2),
            object_yaw=float(rng.normal()),
            object_velocity=rng.normal(size=2),
            object_omega=float(rng.normal()),
            reference_position=rng.normal(size=2),
            reference_velocity=rng.normal(size=2),
            force_command=rng.normal(size=(n, 2)) * 5,
            force_measured=rng.normal(size=(n, 2)) * 5,
            contact_velocity=rng.normal(size=(n, 2)),
            torque_command=torque,
            robot_position=rng.normal(size=(n, 2)),
            robot_yaw=rng.normal(size=n),
        )
        newer = {  # a value the table has beyond these: random too
            f.sample: rng.normal(size=f.shape(n)) for f in channels.VALUES if f.sample not in named
        }
        roles = ["leader"] + ["follower"] * (n - 1)
        samples.append(LogSample(t=k * dt, roles=roles, **named, **newer))
    return samples


def write_log(path: Path, samples: list[LogSample], n: int, **kwargs) -> Path:
    with LogWriter(
        path, scenario=SCENARIO, model_xml=MODEL_XML, geometry=make_geometry(n), **kwargs
    ) as writer:
        for sample in samples:
            writer.write(sample)
        writer.add_metadata("summary", {"success": "true", "ticks": str(len(samples))})
    return path


def stack(samples: list[LogSample], name: str) -> np.ndarray:
    return np.array([getattr(s, name) for s in samples], dtype=float)


def decoded_messages(path: Path) -> list[tuple[str, object, dict]]:
    """(topic, mcap message, decoded message as dicts) of every message, decoded by the
    independent mcap-ros2-support decoder from the schemas in the file; the same as
    `coop_manip.record.log.messages` gives."""
    out = []
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            out.append((channel.topic, message, reader_module._as_dict(decoded)))
    assert [(t, m.log_time, d) for t, m, d in out] == logmod.messages(path)
    return out


# Foxglove message-path elements: `.name` with at most one `[index]` (no 2-D arrays).
_PATH_ELEMENT = re.compile(r"\.([A-Za-z0-9_-]+)(?:\[(\d+)\])?")


def resolve_message_path(message: dict, path: str) -> object:
    """Evaluate a Foxglove message path (the part after the topic) on a decoded message."""
    pos, elements = 0, []
    while pos < len(path):
        m = _PATH_ELEMENT.match(path, pos)
        if m is None:
            raise ValueError(f"not a Foxglove message path: {path!r} at {path[pos:]!r}")
        elements.append(m.groups())
        pos = m.end()
    value = message
    for name, index in elements:
        value = value[name]
        if index is not None:
            value = value[int(index)]
    return value


# --------------------------------------------------------------------------------------------
# format


@pytest.mark.parametrize("n", [3, 50])
def test_round_trip_with_official_reader(tmp_path: Path, n: int) -> None:
    samples = make_samples(n)
    path = write_log(tmp_path / "run.mcap", samples, n)

    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        expected = {
            TOPIC_OBJECT: "coop_manip/msg/ObjectState",
            TOPIC_ROBOTS: "coop_manip/msg/RobotsState",
            TOPIC_REFERENCE: "coop_manip/msg/LeaderReference",
            TOPIC_SCENE: "foxglove_msgs/msg/SceneUpdate",
            TOPIC_TF: "foxglove_msgs/msg/FrameTransforms",
        }
        mcap_channels = {ch.topic: ch for ch in summary.channels.values()}
        assert set(mcap_channels) == set(expected)
        for topic, name in expected.items():
            ch = mcap_channels[topic]
            assert ch.message_encoding == "cdr"
            assert summary.schemas[ch.schema_id].name == name
            assert summary.schemas[ch.schema_id].encoding == "ros2msg"
            assert summary.statistics.channel_message_counts[ch.id] == len(samples)
        assert summary.statistics.message_count == 5 * len(samples)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = list(reader.iter_attachments())

    # every message, decoded by an independent CDR decoder, holds the sample's values
    seen = dict.fromkeys(expected, 0)
    for topic, message, decoded in decoded_messages(path):
        s = samples[seen[topic]]
        seen[topic] += 1
        assert message.log_time == message.publish_time == round(s.t * 1e9)
        if topic == TOPIC_OBJECT:
            assert list(decoded) == [f.name for f in channels.BY_TOPIC[topic].fields]
            assert {k: decoded[k] for k in ("t", "position", "yaw", "velocity", "omega")} == {
                "t": s.t,
                "position": dict(zip("xy", s.object_position.tolist(), strict=True)),
                "yaw": s.object_yaw,
                "velocity": dict(zip("xy", s.object_velocity.tolist(), strict=True)),
                "omega": s.object_omega,
            }
        elif topic == TOPIC_ROBOTS:
            assert decoded["t"] == s.t and decoded["id"] == list(range(1, n + 1))
            assert decoded["role"] == list(s.roles)
            assert decoded["force_measured"]["y"] == s.force_measured[:, 1].tolist()
            assert decoded["yaw"] == s.robot_yaw.tolist()
        elif topic == TOPIC_REFERENCE:
            assert decoded["velocity"] == dict(
                zip("xy", s.reference_velocity.tolist(), strict=True)
            )
    assert seen == dict.fromkeys(expected, len(samples))

    assert metadata["scenario"] == SCENARIO
    assert metadata["coop_manip"] == {
        "format_version": "2",
        "coop_manip": coop_manip.__version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
    }
    assert [(a.name, a.media_type) for a in attachments] == [("model.xml", "application/xml")]
    mujoco.MjModel.from_xml_string(attachments[0].data.decode())

    log = read_log(path)
    assert log.complete
    assert log.scenario == SCENARIO
    assert log.versions["format_version"] == "2"
    assert log.metadata["summary"] == {"success": "true", "ticks": str(len(samples))}
    mujoco.MjModel.from_xml_string(log.model_xml)
    assert log.message_counts == dict.fromkeys(expected, len(samples))
    assert log.extra == {}

    t = stack(samples, "t")
    for key, name in [
        ("position", "object_position"),
        ("yaw", "object_yaw"),
        ("velocity", "object_velocity"),
        ("omega", "object_omega"),
    ]:
        np.testing.assert_array_equal(log.object[key], stack(samples, name))
    np.testing.assert_array_equal(log.object["t"], t)
    np.testing.assert_array_equal(log.reference["t"], t)
    np.testing.assert_array_equal(log.reference["position"], stack(samples, "reference_position"))
    np.testing.assert_array_equal(log.reference["velocity"], stack(samples, "reference_velocity"))
    r = log.robots
    np.testing.assert_array_equal(r["t"], t)
    np.testing.assert_array_equal(r["id"], np.arange(1, n + 1))
    assert r["role"].shape == (len(samples), n)
    assert (r["role"][:, 0] == "leader").all() and (r["role"][:, 1:] == "follower").all()
    for key, name in [
        ("force_command", "force_command"),
        ("force_measured", "force_measured"),
        ("contact_velocity", "contact_velocity"),
        ("torque_command", "torque_command"),
        ("position", "robot_position"),
        ("yaw", "robot_yaw"),
    ]:
        expected_values = stack(samples, name)
        assert r[key].shape == expected_values.shape, key
        np.testing.assert_array_equal(r[key], expected_values, err_msg=key)


@pytest.mark.parametrize("n", [0, 1])
def test_tiny_teams_round_trip(tmp_path: Path, n: int) -> None:
    """No robot (only the object's channels carry numbers) and a single one read back."""
    samples = make_samples(max(n, 1), 5)
    if n == 0:
        for s in samples:
            s.roles = []
            for name in ("force_command", "force_measured", "contact_velocity", "robot_position"):
                setattr(s, name, np.zeros((0, 2)))
            s.torque_command, s.robot_yaw = np.zeros(0), np.zeros(0)
    geometry = make_geometry(max(n, 1))
    if n == 0:
        geometry = SceneGeometry(
            outline=geometry.outline,
            thickness=geometry.thickness,
            height=geometry.height,
            contact_points=np.zeros((0, 2)),
            robot_radius=geometry.robot_radius,
            robot_ids=(),
        )
    path = tmp_path / "run.mcap"
    with LogWriter(path, scenario={}, model_xml=MODEL_XML, geometry=geometry) as writer:
        for sample in samples:
            writer.write(sample)
    log = read_log(path)
    assert log.robots["role"].shape == (5, n) and log.robots["force_measured"].shape == (5, n, 2)
    np.testing.assert_array_equal(log.robots["t"], stack(samples, "t"))
    np.testing.assert_array_equal(log.robots["yaw"], stack(samples, "robot_yaw").reshape(5, n))
    np.testing.assert_array_equal(log.object["position"], stack(samples, "object_position"))


def test_format_1_logs_still_read(tmp_path: Path) -> None:
    """A log written by format 1 (JSON channels; tests/data, a 0.4 s hand-over run) reads
    back to the arrays it gave when it was written."""
    log = read_log(DATA / "format-v1.mcap")
    assert log.versions["format_version"] == "1" and log.complete
    expected = np.load(DATA / "format-v1.npz")
    groups = ("object", "robots", "reference")
    got = {f"{g}.{k}": v for g in groups for k, v in getattr(log, g).items()}
    assert set(expected.files) <= set(got)
    for name, value in got.items():
        if name in expected.files:
            np.testing.assert_array_equal(value, expected[name], err_msg=name)
        else:  # a field added to the table since format 1: NaN, one a tick
            assert np.isnan(value).all() and len(value) == len(got["object.t"]), name


def test_roles_change_within_a_run(tmp_path: Path) -> None:
    """A hand-over (the roles change) ends the block; every tick keeps its own roles."""
    n = 3
    samples = make_samples(n, 30)
    for s in samples[10:20]:
        s.roles = ["detached", "leader", "follower"]
    path = write_log(tmp_path / "run.mcap", samples, n)
    roles = read_log(path).robots["role"]
    assert roles.tolist() == [list(s.roles) for s in samples]
    decoded = [d for topic, _, d in decoded_messages(path) if topic == TOPIC_ROBOTS]
    assert [d["role"] for d in decoded] == [list(s.roles) for s in samples]


def test_schemas_are_the_published_definitions() -> None:
    """Every schema parses with the ROS 2 message parser, and Foxglove's types have the
    fields of Foxglove's ROS 2 definitions in their order (which is their wire format)."""
    from mcap_ros2._dynamic import generate_dynamic

    registered = logmod.schemas()
    assert {name for name, _ in registered.values()} == {
        "coop_manip/msg/ObjectState",
        "coop_manip/msg/RobotsState",
        "coop_manip/msg/LeaderReference",
        "foxglove_msgs/msg/SceneUpdate",
        "foxglove_msgs/msg/FrameTransforms",
    }
    for topic, (name, text) in registered.items():
        types = generate_dynamic(name, text)
        assert name in types, topic
    for name, expected in FOXGLOVE_FIELDS.items():
        assert [field for _, field in cdr.fields(name)] == expected, name
    scene_text = registered[TOPIC_SCENE][1]
    for name in FOXGLOVE_FIELDS:
        if name != "foxglove_msgs/SceneUpdate" and "Transform" not in name:
            assert f"MSG: {name}\n" in scene_text, name
    assert "uint8 LINE_LOOP=1" in scene_text


def test_scene_and_tf_content(tmp_path: Path) -> None:
    n = 4
    samples = make_samples(n, 10)
    geometry = make_geometry(n)
    path = write_log(tmp_path / "run.mcap", samples, n, force_arrow_scale=0.1)
    log = read_log(path, topics=[TOPIC_SCENE, TOPIC_TF])
    assert set(log.extra) == {TOPIC_SCENE, TOPIC_TF}
    assert len(log.object["t"]) == 0  # only the asked topics are decoded
    for sample, scene, tf in zip(samples, log.extra[TOPIC_SCENE], log.extra[TOPIC_TF], strict=True):
        ns = round(sample.t * 1e9)
        stamp = {"sec": ns // 10**9, "nanosec": ns % 10**9}
        frames = {"world"} | {x["child_frame_id"] for x in tf["transforms"]}
        assert [x["child_frame_id"] for x in tf["transforms"]] == ["object"] + [
            f"robot_{i}" for i in range(1, n + 1)
        ]
        assert all(
            x["parent_frame_id"] == "world" and x["timestamp"] == stamp for x in tf["transforms"]
        )
        obj_tf = tf["transforms"][0]
        assert obj_tf["translation"]["x"] == pytest.approx(sample.object_position[0], abs=1e-12)
        assert obj_tf["rotation"]["z"] == pytest.approx(math.sin(sample.object_yaw / 2), abs=1e-12)

        entities = scene["entities"]
        assert [e["id"] for e in entities] == ["object"] + [f"robot_{i}" for i in range(1, n + 1)]
        assert all(e["frame_id"] in frames and e["timestamp"] == stamp for e in entities)
        slab = entities[0]
        (faces,) = slab["triangles"]
        points = np.array([[p["x"], p["y"], p["z"]] for p in faces["points"]])
        triangles = np.array(faces["indices"]).reshape(-1, 3)
        assert triangles.max() < len(points) and slab["lines"]
        # a closed surface facing outward: its signed volume is the slab's (1 m x 0.6 m x 4 cm)
        a, b, c = points[triangles[:, 0]], points[triangles[:, 1]], points[triangles[:, 2]]
        volume = np.einsum("ij,ij->", a, np.cross(b, c)) / 6
        assert volume == pytest.approx(1.0 * 0.6 * geometry.thickness, rel=1e-12)
        assert slab["lines"][0]["type"] == 1  # LINE_LOOP
        c, s = math.cos(sample.object_yaw), math.sin(sample.object_yaw)
        colors = set()
        for i, e in enumerate(entities[1:]):
            (cyl,) = e["cylinders"]
            (arrow,) = e["arrows"]
            assert cyl["pose"]["position"]["x"] == sample.robot_position[i, 0]
            assert cyl["size"]["x"] == pytest.approx(2 * geometry.robot_radius)
            rx, ry = geometry.contact_points[i]
            tail = arrow["pose"]["position"]
            assert tail["x"] == pytest.approx(
                sample.object_position[0] + c * rx - s * ry, abs=1e-12
            )
            assert tail["y"] == pytest.approx(
                sample.object_position[1] + s * rx + c * ry, abs=1e-12
            )
            length = arrow["shaft_length"] + arrow["head_length"]
            force = np.hypot(*sample.force_measured[i])
            assert length == pytest.approx(0.1 * force, rel=1e-12)
            q = arrow["pose"]["orientation"]
            heading = 2 * math.atan2(q["z"], q["w"])
            fx, fy = sample.force_measured[i]
            along = math.cos(heading) * fx + math.sin(heading) * fy
            across = math.cos(heading) * fy - math.sin(heading) * fx
            assert along == pytest.approx(force, rel=1e-9) and abs(across) < 1e-9 * force
            colors.add((i == 0, tuple(cyl["color"].values())))
        assert len({color for _, color in colors}) == 2  # leader has its own colour


def test_documented_message_paths_resolve(tmp_path: Path) -> None:
    n = 3
    samples = make_samples(n, 2)
    path = write_log(tmp_path / "run.mcap", samples, n)
    first: dict[str, dict] = {}
    for topic, _, decoded in decoded_messages(path):
        first.setdefault(topic, decoded)
    s = samples[0]
    assert (
        resolve_message_path(first[TOPIC_ROBOTS], ".force_measured.x[0]") == s.force_measured[0, 0]
    )
    assert (
        resolve_message_path(first[TOPIC_ROBOTS], ".force_measured.y[2]") == s.force_measured[2, 1]
    )
    assert resolve_message_path(first[TOPIC_OBJECT], ".position.x") == s.object_position[0]
    with pytest.raises(ValueError):  # Foxglove paths take one index per field
        resolve_message_path(first[TOPIC_ROBOTS], ".force_measured[0][0]")
    doc_paths = re.findall(
        r"(/(?:object|robots|leader)/[a-z]+)((?:\.[A-Za-z_]+(?:\[\d+\])?)+)", DOCS.read_text()
    )
    assert len(doc_paths) >= 5
    for topic, message_path in doc_paths:
        value = resolve_message_path(first[topic], message_path)
        assert isinstance(value, (int, float, str)), (topic, message_path)


def test_foxglove_false_writes_state_channels_only(tmp_path: Path) -> None:
    path = write_log(tmp_path / "run.mcap", make_samples(3, 5), 3, foxglove=False)
    summary = log_summary(path)
    assert list(summary["topics"]) == list(STATE_TOPICS)


def test_non_finite_values_round_trip(tmp_path: Path) -> None:
    """CDR holds NaN and infinities: the state channels keep them exactly; the display
    channels draw them as 0 (Foxglove cannot place a NaN)."""
    samples = make_samples(3, 3)
    samples[1].force_measured[2, 0] = np.nan
    samples[1].object_omega = math.inf
    samples[1].robot_position[0, 1] = -math.inf
    path = write_log(tmp_path / "run.mcap", samples, 3)
    log = read_log(path, topics=[*STATE_TOPICS, TOPIC_SCENE])
    assert np.isnan(log.robots["force_measured"][1, 2, 0])
    assert log.object["omega"][1] == math.inf and log.robots["position"][1, 0, 1] == -math.inf
    assert np.isfinite(log.robots["force_measured"][[0, 2]]).all()
    robot_1 = log.extra[TOPIC_SCENE][1]["entities"][1]
    assert robot_1["cylinders"][0]["pose"]["position"]["y"] == 0.0
    assert all(math.isfinite(v) for v in robot_1["arrows"][0]["pose"]["position"].values())


def test_write_rejects_bad_samples_without_writing(tmp_path: Path) -> None:
    samples = make_samples(3, 3)
    with LogWriter(
        tmp_path / "run.mcap", scenario={}, model_xml=MODEL_XML, geometry=make_geometry(3)
    ) as writer:
        writer.write(samples[1])
        bad = make_samples(3, 1)[0]
        bad.t = 1.0
        bad.force_command = np.zeros((2, 2))
        with pytest.raises(ValueError, match="force_command"):
            writer.write(bad)
        with pytest.raises(ValueError, match="backwards"):
            writer.write(samples[0])
        with pytest.raises(TypeError):
            writer.add_metadata("bad", {"n": 3})  # type: ignore[dict-item]
    with pytest.raises(ValueError, match="closed"):
        writer.write(samples[2])
    writer.close()  # idempotent
    assert read_log(tmp_path / "run.mcap").message_counts[TOPIC_ROBOTS] == 1


# --------------------------------------------------------------------------------------------
# robustness


@pytest.mark.parametrize("error", [RuntimeError("boom"), KeyboardInterrupt()])
def test_writer_closes_on_exception(tmp_path: Path, error: BaseException) -> None:
    path = tmp_path / "run.mcap"
    samples = make_samples(3, 20)
    geometry = make_geometry(3)
    with (
        pytest.raises(type(error)),
        LogWriter(path, scenario=SCENARIO, model_xml=MODEL_XML, geometry=geometry) as w,
    ):
        for sample in samples[:7]:
            w.write(sample)
        raise error
    assert w.closed
    with open(path, "rb") as f:
        summary = make_reader(f, validate_crcs=True).get_summary()
    assert summary is not None
    assert summary.statistics.message_count == 7 * 5
    log = read_log(path)
    assert log.complete and len(log.robots["t"]) == 7


def test_cut_file_reads_complete_chunks(tmp_path: Path) -> None:
    samples = make_samples(3, 100)
    path = write_log(tmp_path / "run.mcap", samples, 3, chunk_size=4096)
    data = path.read_bytes()
    chunks = log_summary(path)["chunk_count"]
    assert chunks > 10
    times = stack(samples, "t")
    offsets = [int(len(data) * f) for f in (0.3, 0.5, 0.77, 0.9)] + [len(data) - 1, len(data) - 40]
    for offset in offsets:
        cut = tmp_path / f"cut_{offset}.mcap"
        cut.write_bytes(data[:offset])
        log = read_log(cut)
        assert not log.complete
        assert log.scenario == SCENARIO and log.model_xml == MODEL_XML
        for group in (log.object, log.robots, log.reference):
            k = len(group["t"])
            np.testing.assert_array_equal(group["t"], times[:k])
        k = len(log.robots["t"])
        assert 0 < k <= 100
        if offset >= len(data) - 40:
            assert k == 100  # a cut in the summary section loses no data
        elif offset <= len(data) // 2:
            assert k < 100
        assert abs(len(log.object["t"]) - k) <= 1  # a tick may straddle the last chunk boundary
        forces = stack(samples, "force_measured")[:k]
        np.testing.assert_array_equal(log.robots["force_measured"], forces)
        k_object = len(log.object["t"])
        positions = stack(samples, "object_position")[:k_object]
        np.testing.assert_array_equal(log.object["position"], positions)
        assert log.message_counts[TOPIC_ROBOTS] == k
        summary = log_summary(cut)
        assert summary["complete"] is False and summary["metadata"]["scenario"] == SCENARIO
        assert summary["attachments"] == ["model.xml"]
    assert len(read_log(tmp_path / f"cut_{offsets[0]}.mcap").robots["t"]) < len(
        read_log(tmp_path / f"cut_{offsets[3]}.mcap").robots["t"]
    )


def test_cut_before_first_chunk_and_garbage_raise_log_error(tmp_path: Path) -> None:
    path = write_log(tmp_path / "run.mcap", make_samples(3, 100), 3, chunk_size=4096)
    data = path.read_bytes()
    cases = {
        "empty.mcap": b"",
        "random.mcap": np.random.default_rng(1).bytes(5000),
        "magic_only.mcap": data[:8],
        "header_only.mcap": data[:200],
        "text.mcap": b"hello, not a log\n" * 10,
    }
    for name, content in cases.items():
        bad = tmp_path / name
        bad.write_bytes(content)
        with pytest.raises(LogError) as info:
            read_log(bad)
        message = str(info.value)
        assert "\n" not in message and name in message, message
        if name in ("empty.mcap", "random.mcap", "text.mcap"):
            with pytest.raises(LogError):
                log_summary(bad)


def test_unsupported_format_version(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(writer_module, "FORMAT_VERSION", "3")
    path = write_log(tmp_path / "run.mcap", make_samples(3, 2), 3)
    monkeypatch.undo()
    with pytest.raises(LogError, match="version '3'"):
        read_log(path)


def test_log_summary_matches_counts(tmp_path: Path) -> None:
    samples = make_samples(5, 40)
    path = write_log(tmp_path / "run.mcap", samples, 5)
    summary = log_summary(path)
    assert summary["complete"] is True
    assert summary["format_version"] == "2"
    assert summary["topics"] == {
        TOPIC_OBJECT: {
            "schema": "coop_manip/msg/ObjectState",
            "message_encoding": "cdr",
            "message_count": 40,
        },
        TOPIC_ROBOTS: {
            "schema": "coop_manip/msg/RobotsState",
            "message_encoding": "cdr",
            "message_count": 40,
        },
        TOPIC_REFERENCE: {
            "schema": "coop_manip/msg/LeaderReference",
            "message_encoding": "cdr",
            "message_count": 40,
        },
        TOPIC_TF: {
            "schema": "foxglove_msgs/msg/FrameTransforms",
            "message_encoding": "cdr",
            "message_count": 40,
        },
        TOPIC_SCENE: {
            "schema": "foxglove_msgs/msg/SceneUpdate",
            "message_encoding": "cdr",
            "message_count": 40,
        },
    }
    assert summary["message_count"] == 200
    assert summary["start_time"] == 0.0
    assert summary["end_time"] == pytest.approx(samples[-1].t)
    assert summary["duration"] == pytest.approx(samples[-1].t)
    assert set(summary["metadata"]) == {"scenario", "coop_manip", "summary"}
    assert summary["attachments"] == ["model.xml"]
    assert read_log(path).message_counts == {
        topic: info["message_count"] for topic, info in summary["topics"].items()
    }


def test_empty_log_is_complete(tmp_path: Path) -> None:
    path = write_log(tmp_path / "run.mcap", [], 3)
    log = read_log(path)
    assert log.complete and log.message_counts == dict.fromkeys(log.message_counts, 0)
    assert log.robots["force_measured"].shape == (0, 0, 2)
    assert log.object["position"].shape == (0, 2)
    assert log_summary(path)["start_time"] is None


def test_same_samples_give_identical_bytes(tmp_path: Path) -> None:
    samples = make_samples(4, 60)
    a = write_log(tmp_path / "a.mcap", samples, 4, chunk_size=8192)
    b = write_log(tmp_path / "b.mcap", samples, 4, chunk_size=8192)
    assert a.read_bytes() == b.read_bytes()
    # on the writer thread or not, the same bytes
    c = write_log(tmp_path / "c.mcap", samples, 4, chunk_size=8192, background=True)
    assert a.read_bytes() == c.read_bytes()


def test_write_block_gives_the_bytes_of_single_writes(tmp_path: Path) -> None:
    """Ticks handed over in blocks of any size (across flushes, full blocks and a change of
    roles) give the file that one `write` per tick gives."""
    n = 3
    samples = make_samples(n, 130, dt=0.02)
    for s in samples[70:]:
        s.roles = ["detached", "leader", "follower"]
    one = write_log(tmp_path / "one.mcap", samples, n, chunk_size=8192)
    path = tmp_path / "blocks.mcap"
    with LogWriter(
        path, scenario=SCENARIO, model_xml=MODEL_XML, geometry=make_geometry(n), chunk_size=8192
    ) as writer:
        for start, stop in [(0, 1), (1, 37), (37, 70), (70, 71), (71, 130)]:
            part = samples[start:stop]
            writer.write_block(
                [s.t for s in part],
                part[0].roles,
                **{
                    f.name: stack(part, f.name)
                    for f in dataclasses.fields(LogSample)
                    if f.name not in ("t", "roles")
                },
            )
        writer.add_metadata("summary", {"success": "true", "ticks": str(len(samples))})
    assert path.read_bytes() == one.read_bytes()
    with (
        pytest.raises(TypeError, match="missing"),
        LogWriter(
            tmp_path / "bad.mcap", scenario={}, model_xml=MODEL_XML, geometry=make_geometry(n)
        ) as writer,
    ):
        writer.write_block([0.0], samples[0].roles, object_yaw=[0.0])


def test_writer_thread_lags_by_at_most_one_flush(tmp_path: Path) -> None:
    """With the writer thread, what was flushed one interval before the last flush is on the
    OS (kill -9 loses at most two intervals): the unfinished file reads back that far."""
    samples = make_samples(3, 100)  # 50 Hz, 2 s
    path = tmp_path / "run.mcap"
    with LogWriter(
        path,
        scenario={},
        model_xml=MODEL_XML,
        geometry=make_geometry(3),
        background=True,
        flush_interval=0.5,
    ) as writer:
        for sample in samples[:51]:  # t = 1.0 flushes, after the flush at t = 0.5 is done
            writer.write(sample)
        log = read_log(path)
        assert not log.complete and log.robots["t"][-1] >= 0.5 - 1e-9


def test_a_failing_writer_thread_is_reported(tmp_path: Path) -> None:
    """A write that fails on the writer thread (here: the file is closed under it) surfaces
    in the caller, at a later write or at close, instead of being lost."""
    samples = make_samples(3, 200)
    writer = LogWriter(
        tmp_path / "run.mcap",
        scenario={},
        model_xml=MODEL_XML,
        geometry=make_geometry(3),
        chunk_size=4096,
        background=True,
    )
    writer._file.close()
    with pytest.raises(RuntimeError, match="writer thread failed"):
        for sample in samples:
            writer.write(sample)
        writer.close()


def test_a_corrupt_chunk_is_skipped_and_the_others_read(tmp_path: Path) -> None:
    """A chunk that fails its CRC anywhere in a complete file: it is named and skipped, and
    every tick of the other chunks is read (issue 13: the chunks after it were lost)."""
    samples = make_samples(3, 100)
    path = write_log(tmp_path / "run.mcap", samples, 3, chunk_size=4096)
    data = bytearray(path.read_bytes())
    with open(path, "rb") as f:
        chunks = sorted(
            make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset
        )
    assert len(chunks) > 5
    for fraction in (0.2, 0.4, 0.6):
        corrupt = bytearray(data)
        chunk = chunks[int(len(chunks) * fraction)]
        corrupt[chunk.chunk_start_offset + chunk.chunk_length - 10] ^= 0xFF  # compressed data
        bad = tmp_path / f"corrupt_{fraction}.mcap"
        bad.write_bytes(bytes(corrupt))
        log = read_log(bad)
        k = len(log.robots["t"])
        assert log.complete and 0 < k < 100
        assert len(log.damaged) == 1 and "failed its CRC" in log.damaged[0]
        every = stack(samples, "t")
        assert np.isin(log.robots["t"], every).all()  # only real ticks, in order
        assert np.all(np.diff(log.robots["t"]) > 0)
        assert log.robots["t"][-1] == every[-1]  # the chunks after the bad one are read


def test_foxglove_channels_at_a_lower_rate(tmp_path) -> None:
    """log.foxglove_rate = 10 Hz with a 50 Hz log: /scene and /tf on every 5th tick, the
    state channels on every tick."""
    from coop_manip.config.scenario import load_scenario
    from coop_manip.runner.simulation import simulate

    path = tmp_path / "fox.mcap"
    scenario = load_scenario("cb-ants", ["sim.duration=2", "log.foxglove_rate=10"])
    simulate(scenario, out=path, analyse=False)
    topics = log_summary(path)["topics"]
    assert topics["/robots/state"]["message_count"] == 101
    assert topics["/scene"]["message_count"] == topics["/tf"]["message_count"] == 21


def test_a_chunk_that_fails_its_crc_is_skipped_and_named(tmp_path) -> None:
    """One flipped bit in the first chunk: the other chunks are still read, the log is not
    taken for a cut one, and the failure is named with what it cost."""
    from coop_manip.cli.main import main
    from coop_manip.config.scenario import load_scenario
    from coop_manip.runner.simulation import simulate

    path = tmp_path / "bit.mcap"
    simulate(load_scenario("cb-ants", ["sim.duration=4"]), out=path)
    intact = read_log(path)
    with open(path, "rb") as f:
        first = sorted(
            make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset
        )
    count = len(first)
    assert count >= 2
    data = bytearray(path.read_bytes())
    data[first[0].chunk_start_offset + first[0].chunk_length - 5] ^= 0x01  # in its records
    path.write_bytes(bytes(data))
    log = read_log(path)
    assert log.complete
    assert len(log.damaged) == 1 and log.damaged[0].startswith(f"chunk 1 of {count} failed its CRC")
    lost = int(log.damaged[0].split("; ")[1].split()[0])
    assert lost > 0
    kept = len(log.robots["t"])
    assert 0 < kept < len(intact.robots["t"])
    np.testing.assert_array_equal(log.robots["t"], intact.robots["t"][-kept:])  # the rest, intact
    assert main(["inspect", str(path)]) == 0


# --- the table of channels (coop_manip.record.channels) -------------------------------------


def _table_values(n: int, count: int, seed: int = 3) -> dict[str, np.ndarray]:
    """Random values, tick axis first, for every value of the table."""
    rng = np.random.default_rng(seed)
    return {f.sample: rng.normal(size=(count, *f.shape(n))) for f in channels.VALUES}


def test_every_field_of_the_table_round_trips(tmp_path: Path) -> None:
    """Every field of every state channel, written through LogWriter and MemoryLog, reads
    back the same, by read_log and by the independent ROS 2 decoder (`messages`)."""
    n, count = 3, 7
    values = _table_values(n, count)
    t = 0.02 * np.arange(count)
    roles = ["leader", "follower", "detached"]
    path = tmp_path / "run.mcap"
    memory = MemoryLog(scenario=SCENARIO, model_xml=MODEL_XML, robots=n)
    with LogWriter(path, scenario=SCENARIO, model_xml=MODEL_XML, geometry=make_geometry(n)) as w:
        for sink in (w, memory):
            sink.write_block(t, roles, **values)
    memory.close()
    logs = {"file": read_log(path), "memory": memory.log()}
    decoded = {topic: [] for topic in STATE_TOPICS}
    for topic, _, message in logmod.messages(path, topics=list(STATE_TOPICS)):
        decoded[topic].append(message)
    own = {"t": t, "id": np.arange(1, n + 1), "role": np.array([roles] * count)}
    covered = set()
    for c in channels.STATE_CHANNELS:
        for f in c.fields:
            expected = values[f.sample] if f.sample else own[f.name]
            for source, log in logs.items():
                got = getattr(log, c.group)[f.name]
                assert got.shape == expected.shape, (source, c.topic, f.name)
                assert np.array_equal(got, expected), (source, c.topic, f.name)
            wire = [m[f.name] for m in decoded[c.topic]]
            if f.vector:  # {x: .., y: ..}: the pair is the last axis
                wire = [np.stack([np.asarray(v["x"]), np.asarray(v["y"])], axis=-1) for v in wire]
            if f.name == "id":
                wire, expected = wire[0], own["id"]  # the ids, once
            assert np.array_equal(np.asarray(wire), expected), ("wire", c.topic, f.name)
            covered.add(f"{c.group}.{f.name}")
    assert covered == {f"{g}.{name}" for g, names in LOG_FIELDS.items() for name in names}
    assert all(c.values for c in channels.STATE_CHANNELS)  # every state channel has values


def test_the_table_keeps_the_wire_format() -> None:
    """The state channels' definitions come from the table: strings last (every number at a
    fixed byte), names once, and the published definitions unchanged."""
    for c in channels.STATE_CHANNELS:
        kinds = [f.type.startswith("string") for f in c.fields]
        assert kinds == sorted(kinds), c.topic
        assert c.fields[0].name == "t" and len({f.name for f in c.fields}) == len(c.fields)
        assert cdr.DEFINITIONS[c.type] == c.definition()
    assert len({f.sample for f in channels.VALUES}) == len(channels.VALUES)
    assert cdr.DEFINITIONS["coop_manip/ObjectState"].splitlines()[2] == (
        "coop_manip/Vector2 position  # m"
    )
    sample_fields = [f.name for f in dataclasses.fields(LogSample)]
    assert sample_fields == ["t", "roles", *(f.sample for f in channels.VALUES)]


def test_every_sink_implements_the_protocol(tmp_path: Path) -> None:
    from coop_manip.runner.live import _Messages

    with LogWriter(
        tmp_path / "run.mcap", scenario=SCENARIO, model_xml=MODEL_XML, geometry=make_geometry(2)
    ) as writer:
        assert isinstance(writer, Sink)
    assert isinstance(MemoryLog(scenario=SCENARIO, model_xml=MODEL_XML, robots=2), Sink)
    assert isinstance(_Messages(None, None), Sink)  # type: ignore[arg-type]
    assert not isinstance(object(), Sink)


def test_doc_channel_reference_is_the_table() -> None:
    text = DOCS.read_text(encoding="utf-8")
    begin = "<!-- begin channel reference: made by `python -m coop_manip.record.channels`"
    start = text.index("\n", text.index(begin)) + 1
    section = text[start : text.index("<!-- end channel reference -->")]
    assert section == channels.reference_markdown(), (
        "the channel reference of docs/log-format.md is stale: replace it by the output of "
        "python -m coop_manip.record.channels"
    )
    for c in channels.STATE_CHANNELS:
        for f in c.fields:
            assert f"| `{f.name}` | {f.type.split('/')[-1]} |" in section, (c.topic, f.name)
