"""A fleet's recording (several vehicles' channels in one MCAP): its vehicles, their summaries
(not the fleet service's record), the planner queries checked, and the figure with every vehicle.

The fleet recordings here are synthetic: the golden single-vehicle mission ``small-7`` with its
``auv/auv1/...`` messages copied under other vehicles' names, and a fleet service's record (a
``mission.summary`` on ``auv/auv1/fleet/summary/reply``) and fleet route queries added, so no
fleet has to fly. That the single-vehicle figure draws is ``test_mission_figure.py``'s.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from matplotlib.figure import Figure

from auv_mission import replay
from auv_mission.common.messages import Message, encode
from auv_mission.recording import RecordedMessage, Recording, read_recording

GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "small-7.mcap"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
RECORD = {"vehicles": ["auv1", "auv2"], "done_by": {}, "tasks": {}, "tasks_twice": [], "weight": 0.0}


@pytest.fixture(scope="module")
def golden() -> Recording:
    return read_recording(GOLDEN)


def fleet_record(after_ns: int) -> RecordedMessage:
    """The fleet service's record, a ``mission.summary`` that is no vehicle's, at ``after_ns``."""
    message = Message("mission.summary", {"mission": "fleet", "summary": RECORD}, None, "fleet-record")
    return RecordedMessage(after_ns, "auv/auv1/fleet/summary/reply", "mission.summary", encode(message))


def with_record(recording: Recording) -> Recording:
    """``recording`` with the fleet service's record as its last message."""
    last = recording.messages[-1].log_time_ns
    return replace(recording, messages=[*recording.messages, fleet_record(last + 1)])


def fleet(golden: Recording, names: tuple[str, ...], lost: str = "") -> Recording:
    """The golden mission flown by each of ``names`` (``auv1``'s messages copied under each name),
    plus fleet route queries and the fleet's record; ``lost``: a vehicle whose process was killed
    half-way (its summary and its later messages missing)."""
    own = [m for m in golden.messages if m.key.startswith("auv/auv1/")]
    states = [m.log_time_ns for m in own if m.key == "auv/auv1/vehicle/state"]
    halfway = states[len(states) // 2]
    messages = [m for m in golden.messages if not m.key.startswith("auv/auv1/")]
    for name in names:
        for m in own:
            if name == lost and (m.key.endswith("/vehicle/summary") or m.log_time_ns > halfway):
                continue
            messages.append(replace(m, key=m.key.replace("auv/auv1/", f"auv/{name}/", 1)))
            if m.key.startswith("auv/auv1/route_planner/plan/"):  # the fleet's route query, alike
                fleet_key = m.key.replace("auv/auv1/route_planner/plan/", f"auv/{name}/fleet/route/")
                messages.append(replace(m, key=fleet_key))
    messages.sort(key=lambda m: m.log_time_ns)
    return with_record(replace(golden, messages=messages))


@pytest.fixture
def legends(monkeypatch: pytest.MonkeyPatch) -> list[list[str]]:
    """The legend labels of each figure saved while the test runs."""
    saved: list[list[str]] = []
    save = Figure.savefig

    def keep(fig: Figure, *args: Any, **kwargs: Any) -> None:
        legend = fig.axes[0].get_legend()
        saved.append([t.get_text() for t in legend.get_texts()] if legend is not None else [])
        save(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    return saved


def test_the_summary_is_the_vehicles_not_the_fleet_services_record(golden: Recording) -> None:
    alone = replay.mission_summary(golden)
    recorded = with_record(golden)
    assert recorded.messages[-1].type == "mission.summary"
    assert replay.mission_summary(recorded) == alone
    assert "routes" in alone
    assert "done_by" not in alone
    summary = replay.mission_summary(fleet(golden, ("auv1", "auv2")))
    assert "track_m" in summary
    assert "done_by" not in summary


def test_the_vehicles_are_those_with_states_or_a_summary(golden: Recording) -> None:
    assert replay.vehicles(golden) == ["auv1"]
    assert replay.vehicles(with_record(golden)) == ["auv1"]
    assert replay.vehicles(fleet(golden, ("auv10", "auv2", "auv1"))) == ["auv1", "auv2", "auv10"]


def test_each_vehicle_has_its_own_summary_and_a_lost_one_a_partial_one(golden: Recording) -> None:
    whole = replay.mission_summary(golden)
    summaries = replay.fleet_summaries(fleet(golden, ("auv1", "auv2", "auv3"), lost="auv2"))
    assert list(summaries) == ["auv1", "auv2", "auv3"]
    assert summaries["auv1"] == summaries["auv3"] == whole
    partial = summaries["auv2"]
    assert partial["outcome"] == "incomplete"
    assert partial["complete"] is False
    assert 0 < partial["states"] < len(whole["track_m"])
    assert partial["routes"]
    assert partial["routes"][0]["nodes"] == whole["routes"][0]["nodes"]


def test_the_fleets_queries_are_no_planner_requests(golden: Recording) -> None:
    recording = fleet(golden, ("auv1", "auv2"))
    assert any("/fleet/route/request" in m.key for m in recording.messages)
    pairs = list(replay.planner_pairs(recording))
    assert {key for _, _, key, _ in pairs} == {
        f"auv/{name}/{service}/plan" for name in ("auv1", "auv2") for service in replay.PLANNERS
    }
    alone = list(replay.planner_pairs(golden))
    assert len(pairs) == 2 * len(alone)


def test_a_fleet_is_drawn_with_one_legend_entry_per_vehicle(
    golden: Recording, tmp_path: Path, legends: list[list[str]]
) -> None:
    out = replay.figure(fleet(golden, ("auv1", "auv2")), tmp_path / "fleet.png")
    assert out.read_bytes()[:8] == PNG_MAGIC
    (labels,) = legends
    for name in ("auv1", "auv2"):
        mine = [label for label in labels if label.startswith(f"{name}:")]
        assert len(mine) == 1, labels
        assert "goal" in mine[0]
        assert "lost" not in mine[0]


def test_a_lost_vehicle_is_drawn_from_its_states_and_said_lost(
    golden: Recording, tmp_path: Path, legends: list[list[str]]
) -> None:
    recording = fleet(golden, ("auv1", "auv2"), lost="auv2")
    recording = replace(  # nor has the recorded vehicle's world: the other vehicle's is drawn
        recording, messages=[m for m in recording.messages if not m.key.startswith("auv/auv1/world/")]
    )
    out = replay.figure(recording, tmp_path / "lost.png")
    assert out.read_bytes()[:8] == PNG_MAGIC
    (labels,) = legends
    (lost,) = [label for label in labels if label.startswith("auv2:")]
    assert "lost" in lost
    (flown,) = [label for label in labels if label.startswith("auv1:")]
    assert "lost" not in flown
