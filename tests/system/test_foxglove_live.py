"""The live view (issue 16): during a mission run with ``--foxglove PORT``, a WebSocket client
speaking the Foxglove protocol subscribes to the vehicle's pose and decodes poses in the map's
frame, inside the box; the mission itself goes on as without the view."""

from __future__ import annotations

import asyncio
import json
import struct
import subprocess
import sys
from pathlib import Path

import pytest
import websockets
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

from auv_mission.supervisor import free_endpoint

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[2]
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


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
    endpoint = free_endpoint()
    port = int(free_endpoint().rsplit(":", 1)[1])
    command = [
        sys.executable,
        "-m",
        "auv_mission",
        "run",
        "--scenario",
        str(ROOT / "scenarios" / "small.toml"),
    ]
    command += ["--out", str(tmp_path), "--quiet", "--endpoint", endpoint, "--foxglove", str(port)]
    run = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        seen, schemas = asyncio.run(poses(port, 5, 120.0))
    finally:
        _out, err = run.communicate(timeout=300)
    assert run.returncode == 0, err
    assert schemas["/vehicle/pose"] == "foxglove.PoseInFrame"
    assert schemas["/map"] == "foxglove.Grid"  # the same schemas as export foxglove
    assert schemas["/map received"] == "yes"
    assert len(seen) >= 5
    for pose in seen:
        assert pose.frame_id == "map"
        assert 0.0 <= pose.pose.position.x <= 10_000.0
        assert 0.0 <= pose.pose.position.y <= 10_000.0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["success"]
