"""The mission figure (paper Fig. 12): routes planned, the one kept and the path flown, drawn from
a built world or from a recording alone."""

from __future__ import annotations

from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

from auv_mission.cli import main
from auv_mission.common.currents import CurrentField, LambField
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.figures import Scene, render_mission
from auv_mission.inprocess import setup_of
from auv_mission.recording import read_recording
from auv_mission.replay import scene
from auv_mission.services.vehicle.flight import fly
from auv_mission.services.world.model import build_world


def lamb(field: CurrentField) -> LambField:
    """The field as eq. 5's vortices (what these scenarios make)."""
    assert isinstance(field, LambField)
    return field


ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "tests" / "golden" / "small-7.mcap"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_render_mission_writes_a_png(tmp_path: Path) -> None:
    world = build_world(load_scenario(ROOT / "scenarios" / "small.toml"))
    final = [int(n) for n in nx.shortest_path(world.graph, world.start, world.goal, weight="length_m")]
    others = list(nx.shortest_simple_paths(world.graph, world.start, world.goal))
    discarded = [int(n) for n in next(p for p in others if p != final)]
    terrain = setup_of(world).terrain
    flight = fly(world.nodes_m[final], terrain, world.scenario.vehicle.speed_mps, 0.0)
    assert len(flight.points_m) > 2
    drawn = Scene.of_world(world)
    out = render_mission(
        drawn, flight.points_m, [(discarded, True), (final, False)], tmp_path / "sub" / "mission.png"
    )
    assert out == tmp_path / "sub" / "mission.png"
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert out.stat().st_size > 50_000
    titled = render_mission(drawn, np.zeros((0, 3)), [], tmp_path / "empty.png", title="nothing flown")
    assert titled.read_bytes()[:8] == PNG_MAGIC


def test_the_recording_holds_the_world_the_figure_shows() -> None:
    """The scene from the recorded replies is the scene of the world built again from the scenario."""
    recorded = scene(read_recording(GOLDEN))
    built = Scene.of_world(build_world(load_scenario(ROOT / "scenarios" / "small.toml", recorded.seed)))
    assert (recorded.name, recorded.seed, recorded.weight_model) == (
        built.name,
        built.seed,
        built.weight_model,
    )
    assert np.array_equal(recorded.values, built.values)
    assert recorded.cell_m == built.cell_m
    assert (recorded.west_deg, recorded.south_deg) == pytest.approx((built.west_deg, built.south_deg))
    assert np.allclose(lamb(recorded.currents).centers_m, lamb(built.currents).centers_m)
    assert np.allclose(lamb(recorded.currents).strengths_m2ps, lamb(built.currents).strengths_m2ps)
    assert np.allclose(recorded.obstacle_centers_m, built.obstacle_centers_m)
    assert np.array_equal(recorded.obstacle_appear_s, built.obstacle_appear_s)
    assert recorded.fresh_uncertainty_m == built.fresh_uncertainty_m
    assert np.allclose(recorded.graph.nodes_m, built.graph.nodes_m, atol=1e-3)  # sent to the mm
    assert np.array_equal(recorded.graph.edges, built.graph.edges)
    assert np.allclose(recorded.graph.weights, built.graph.weights)


def chunk_ends(path: Path) -> list[int]:
    """The byte offset after each chunk of an MCAP file (where a crash can cut it cleanly)."""
    ends = []
    with path.open("rb") as f:
        for record in StreamReader(f, emit_chunks=True).records:
            if isinstance(record, Chunk):
                ends.append(f.tell())
    return ends


def test_replay_draws_any_recorded_mission_even_one_cut_short(tmp_path: Path) -> None:
    assert main(["replay", str(GOLDEN), "--figure", str(tmp_path / "whole.png")]) == 0
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(GOLDEN.read_bytes()[: chunk_ends(GOLDEN)[-2]])  # the world, states, no summary
    assert "mission.summary" not in {m.type for m in read_recording(cut).messages}
    assert main(["replay", str(cut), "--figure", str(tmp_path / "cut.png")]) == 0
    for name in ("whole.png", "cut.png"):
        assert (tmp_path / name).read_bytes()[:8] == PNG_MAGIC


def test_a_recording_without_its_world_cannot_be_drawn_and_says_why(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(GOLDEN.read_bytes()[:2000])  # the header and metadata, no world yet
    assert main(["replay", str(empty), "--figure", str(tmp_path / "none.png")]) == 2
    assert "auv/auv1/world" in capsys.readouterr().err
    assert not (tmp_path / "none.png").exists()
