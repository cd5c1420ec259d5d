"""The live view (issue 16): during a mission served with ``--foxglove PORT``, a WebSocket client
speaking the Foxglove protocol subscribes to the vehicle's pose and decodes poses in the map's
frame, inside the box; the mission itself goes on as without the view."""

from __future__ import annotations

import asyncio
import json
import struct
import threading
import time
from pathlib import Path

import pytest
import websockets
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

from auv_mission.run import run_mission
from auv_mission.supervisor import Supervisor, free_endpoint

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[2]
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
HANG_S = 120.0


async def poses(port: int, wanted: int, timeout_s: float) -> tuple[list[PoseInFrame], dict[str, str]]:
    """Connect (retrying until the server is up), subscribe to /vehicle/pose, decode ``wanted``."""

    async def connect() -> websockets.ClientConnection:
        for _ in range(int(timeout_s / 0.2)):
            try:
                return await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS)  # type: ignore[arg-type]
            except OSError:
                await asyncio.sleep(0.2)
        raise TimeoutError(f"no Foxglove server on port {port}")

    got: list[PoseInFrame] = []
    schemas: dict[str, str] = {}
    async with asyncio.timeout(timeout_s):
        ws = await connect()
        async with ws:
            async for frame in ws:
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message.get("op") != "advertise":
                        continue
                    for channel in message["channels"]:
                        schemas[channel["topic"]] = channel["schemaName"]
                        if channel["topic"] in ("/vehicle/pose", "/map"):
                            sid = 1 if channel["topic"] == "/vehicle/pose" else 2
                            subscribe = {"id": sid, "channelId": channel["id"]}
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [subscribe]}))
                    continue
                opcode, subscription = frame[0], struct.unpack_from("<I", frame, 1)[0]
                if opcode == 1 and subscription == 2:  # the map: sent again to a late subscriber
                    schemas["/map received"] = "yes"
                if opcode == 1 and subscription == 1:  # Message Data: opcode, id, log time, payload
                    pose = PoseInFrame()
                    pose.ParseFromString(bytes(frame[13:]))
                    got.append(pose)
                    if len(got) >= wanted and "/map received" in schemas:
                        return got, schemas
    return got, schemas


def test_a_foxglove_client_sees_the_vehicle_fly_during_the_mission(tmp_path: Path) -> None:
    """``up --foxglove``'s live view: a client subscribed before the mission (its log says so)
    receives the vehicle's poses as it flies, and the mission goes on as without the view."""
    port = int(free_endpoint().rsplit(":", 1)[1])
    supervisor = Supervisor(free_endpoint(), log_dir=tmp_path / "logs", foxglove_port=port)
    got: list[tuple[list[PoseInFrame], dict[str, str]]] = []
    try:
        supervisor.start()
        supervisor.wait_ready(HANG_S)
        client = threading.Thread(target=lambda: got.append(asyncio.run(poses(port, 5, HANG_S))))
        client.start()
        log = tmp_path / "logs" / "foxglove.log"
        deadline = time.monotonic() + HANG_S  # only bounds a hang
        while "subscribed to /vehicle/pose" not in (log.read_text() if log.is_file() else ""):
            assert client.is_alive(), "the client ended before it subscribed"
            assert time.monotonic() < deadline, "the client never subscribed"
            time.sleep(0.05)
        summary = run_mission(
            ROOT / "scenarios" / "small.toml",
            None,
            tmp_path / "out",
            supervisor.endpoint,
            show_progress=False,
        )
        client.join(HANG_S)
    finally:
        supervisor.stop()
    assert summary["success"]
    assert got, "the client ended without an answer"
    seen, schemas = got[0]
    assert schemas["/vehicle/pose"] == "foxglove.PoseInFrame"
    assert schemas["/map"] == "foxglove.Grid"  # the same schemas as export foxglove
    assert schemas["/map received"] == "yes"
    assert len(seen) >= 5
    for pose in seen:
        assert pose.frame_id == "map"
        assert 0.0 <= pose.pose.position.x <= 10_000.0
        assert 0.0 <= pose.pose.position.y <= 10_000.0
