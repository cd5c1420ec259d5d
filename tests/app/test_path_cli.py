"""`auv-mission path` and the path problem schema: docs/contracts.md's output and bad input."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from auv_mission.cli import main
from auv_mission.common.path_problem import path_problem_from_dict
from auv_mission.common.validation import InputError

GOOD: dict[str, Any] = {
    "start": [200.0, 200.0, 10.0],
    "goal": [3200.0, 3000.0, 20.0],
    "speed_mps": 2.0,
    "bounds": {"x_m": [0, 3500], "y_m": [0, 3500], "z_m": [0, 100]},
    "currents": {"lamb_vortices": [{"center": [1000.0, 2000.0], "radius_m": 300.0, "strength": 800.0}]},
    "obstacles": [{"center": [1700.0, 1600.0, 15.0], "radius_m": 300.0}],
    "land": [[[2300.0, 0.0], [3500.0, 0.0], [3500.0, 1500.0]]],
}


def _write(tmp_path: Path, document: object) -> Path:
    path = tmp_path / "problem.json"
    path.write_text(json.dumps(document))
    return path


@pytest.mark.parametrize("planner", ["firefly", "grid"])
def test_json_has_the_contract_keys(planner: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["path", str(_write(tmp_path, GOOD)), "--planner", planner, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"points", "time_s", "length_m", "violation", "cpu_s"}
    assert out["points"][0] == GOOD["start"]
    assert out["points"][-1] == GOOD["goal"]
    assert out["time_s"] > 0.0


def _set(document: dict[str, Any], dotted: str, value: object) -> dict[str, Any]:
    out = copy.deepcopy(document)
    *parents, last = dotted.split(".")
    target: Any = out
    for key in parents:
        target = target[int(key)] if key.isdigit() else target[key]
    if last.isdigit():
        target[int(last)] = value
    else:
        target[last] = value
    return out


@pytest.mark.parametrize(
    ("dotted", "value", "field"),
    [
        ("start", [1800.0, 1600.0, 15.0], "start"),  # inside the obstacle
        ("goal", [3400.0, 200.0, 10.0], "goal"),  # on land
        ("start", [-5.0, 200.0, 10.0], "start"),  # outside the bounds
        ("goal", [3200.0, 3000.0, 150.0], "goal"),  # below the bounds
        ("start", [float("nan"), 200.0, 10.0], "start[0]"),
        ("speed_mps", 0.0, "speed_mps"),
        ("speed_mps", -1.0, "speed_mps"),
        ("obstacles.0.radius_m", 0.0, "obstacles[0].radius_m"),
        ("currents.lamb_vortices.0.radius_m", -3.0, "currents.lamb_vortices[0].radius_m"),
        ("bounds.x_m", [100, 0], "bounds.x_m"),
        ("start", [1.0, 2.0], "start"),
        ("land", [[[0.0, 0.0], [1.0, 1.0]]], "land[0]"),
        ("colour", "blue", "colour"),
    ],
)
def test_bad_input_names_the_field(dotted: str, value: object, field: str) -> None:
    with pytest.raises(InputError) as info:
        path_problem_from_dict(_set(GOOD, dotted, value))
    assert info.value.field == field


def test_bad_input_through_the_cli_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = _write(tmp_path, _set(GOOD, "start", [1800.0, 1600.0, 15.0]))
    assert main(["path", str(bad), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1
    assert "start = [1800.0, 1600.0, 15.0]: is inside obstacles[0]" in captured.err
    assert main(["path", str(tmp_path / "missing.json")]) == 2
