"""The mission figure (paper Fig. 12): routes planned, the one kept and the path flown."""

from __future__ import annotations

from pathlib import Path

import networkx as nx
import numpy as np

from auv_mission.common.scenario import load_scenario
from auv_mission.figures import render_mission
from auv_mission.inprocess import setup_of
from auv_mission.services.vehicle.flight import fly
from auv_mission.services.world.model import build_world

ROOT = Path(__file__).resolve().parents[2]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_render_mission_writes_a_png(tmp_path: Path) -> None:
    world = build_world(load_scenario(ROOT / "scenarios" / "small.toml"))
    final = [int(n) for n in nx.shortest_path(world.graph, world.start, world.goal, weight="length_m")]
    others = list(nx.shortest_simple_paths(world.graph, world.start, world.goal))
    discarded = [int(n) for n in next(p for p in others if p != final)]
    terrain = setup_of(world).terrain
    flight = fly(world.nodes_m[final], terrain, world.scenario.vehicle.speed_mps, 0.0)
    assert len(flight.points_m) > 2
    out = render_mission(
        world, flight.points_m, [(discarded, True), (final, False)], tmp_path / "sub" / "mission.png"
    )
    assert out == tmp_path / "sub" / "mission.png"
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert out.stat().st_size > 50_000
    titled = render_mission(world, np.zeros((0, 3)), [], tmp_path / "empty.png", title="nothing flown")
    assert titled.read_bytes()[:8] == PNG_MAGIC
