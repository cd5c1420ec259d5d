"""``auv-mission export foxglove``: Foxglove's own schemas, decodable with Foxglove's protobuf types."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader

from auv_mission.cli import main
from auv_mission.foxglove_export import TOPICS
from auv_mission.recording import read_recording

GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "late-3.mcap"
DECODERS: dict[str, Any] = {
    "foxglove.Grid": Grid,
    "foxglove.SceneUpdate": SceneUpdate,
    "foxglove.PoseInFrame": PoseInFrame,
}


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("fox") / "mission-foxglove.mcap"
    assert main(["export", "foxglove", str(GOLDEN), str(out)]) == 0
    return out


def _messages(path: Path) -> list[tuple[str, str, str, bytes]]:
    with path.open("rb") as f:
        return [
            (channel.topic, schema.name if schema else "", schema.encoding if schema else "", message.data)
            for schema, channel, message in make_reader(f).iter_messages()
        ]


def test_channels_use_foxglove_schema_names(exported: Path) -> None:
    found = {(topic, name, encoding) for topic, name, encoding, _ in _messages(exported)}
    assert {t for t, _, _ in found} >= {
        "/map",
        "/graph",
        "/route",
        "/paths",
        "/vehicle/pose",
        "/obstacles/true",
    }
    for topic, name, encoding in found:
        assert TOPICS[topic] == name
        assert name.startswith("foxglove.")
        assert encoding == "protobuf"


def test_messages_decode_with_foxglove_types_and_match_the_mission(exported: Path) -> None:
    recording = read_recording(GOLDEN)
    states = [m.message for m in recording.messages if m.type == "vehicle.state"]
    world_map = next(m.message for m in recording.messages if m.type == "world.map")
    assert world_map is not None
    poses: list[Any] = []
    for topic, name, _, data in _messages(exported):
        decoded = DECODERS[name].FromString(data)
        if topic == "/map":
            assert decoded.column_count == world_map.body["values"].shape[1]
            assert decoded.cell_size.x == pytest.approx(world_map.body["cell_m"])
            assert len(decoded.data) == world_map.body["values"].size * 4
        elif topic == "/vehicle/pose":
            poses.append(decoded)
        elif name == "foxglove.SceneUpdate":
            assert decoded.entities
            assert all(e.frame_id == "map" for e in decoded.entities)
    assert len(poses) == len(states)
    first = states[0]
    assert first is not None
    x, y, depth = first.body["position_m"]
    p = poses[0].pose.position
    assert (p.x, p.y, p.z) == pytest.approx((x, y, -depth))
    q = poses[-1].pose.orientation
    assert np.hypot(q.z, q.w) == pytest.approx(1.0)


def test_export_refuses_a_non_mcap_input(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"nope, this is not an MCAP file at all")
    assert main(["export", "foxglove", str(bad), str(tmp_path / "out.mcap")]) == 2
