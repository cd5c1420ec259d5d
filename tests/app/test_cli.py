"""The ``auv-mission`` command: what docs/contracts.md promises of it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from auv_mission.cli import build_parser, main
from auv_mission.supervisor import endpoint_reachable, free_endpoint

ROOT = Path(__file__).resolve().parents[2]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_world_info_json_is_one_document(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["world", "info", "--json"]) == 0
    out = capsys.readouterr().out
    summary = json.loads(out)
    assert summary["graph"]["connected"] is True
    assert summary["tasks"]["count"] == 15
    assert summary["map"]["cells"]["land"] > 0
    assert summary["map"]["cells"]["water"] > 0


def test_world_info_text(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["world", "info", "--scenario", str(ROOT / "scenarios" / "small.toml")]) == 0
    out = capsys.readouterr().out
    assert "scenario small, seed 7" in out
    assert "15 waypoints" in out


def test_world_render_writes_a_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sub" / "world.png"
    assert main(["world", "render", "--seed", "4", "--out", str(out), "--json"]) == 0
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert out.stat().st_size > 50_000
    assert json.loads(capsys.readouterr().out)["png"] == str(out)


def test_route_problem_to_stdout_and_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["world", "route-problem", "--seed", "3"]) == 0
    printed = json.loads(capsys.readouterr().out)
    target = tmp_path / "problem.json"
    assert main(["world", "route-problem", "--seed", "3", "--out", str(target)]) == 0
    assert json.loads(target.read_text()) == printed
    assert printed["start"] != printed["goal"]


@pytest.mark.parametrize("scenario", sorted((ROOT / "scenarios").glob("*.toml")), ids=lambda p: p.name)
def test_every_example_scenario_builds(scenario: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["world", "info", "--json", "--scenario", str(scenario)]) == 0
    assert json.loads(capsys.readouterr().out)["graph"]["connected"] is True


def test_bad_input_exits_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nspeed_mps = -1.0\n")
    assert main(["world", "render", "--scenario", str(bad), "--out", str(tmp_path / "x.png")]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1
    assert "vehicle.speed_mps = -1.0" in captured.err
    assert not (tmp_path / "x.png").exists()


def test_missing_coastline_file_is_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[map]\ncoastline = "nowhere.npz"\n')
    assert main(["world", "info", "--scenario", str(bad)]) == 2
    assert "map.coastline = 'nowhere.npz'" in capsys.readouterr().err


def test_box_outside_the_extract_is_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[map]\ncenter_lat_deg = -20.0\n")
    assert main(["world", "info", "--scenario", str(bad)]) == 2
    assert "map.center_lat_deg" in capsys.readouterr().err


def test_extract_without_the_data_set_fails_clearly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["world", "extract-coastline", "--west", "1", "--east", "2", "--south", "1", "--north", "2"]
    assert main([*args, "--gshhg", str(tmp_path), "--out", str(tmp_path / "x.npz")]) == 1
    assert "cannot read" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["world"],
        ["world", "info"],
        ["world", "render"],
        ["world", "route-problem"],
        ["world", "extract-coastline"],
    ],
)
def test_every_command_has_help(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args([*argv, "--help"])
    assert exit_info.value.code == 0
    assert "usage: auv-mission" in capsys.readouterr().out


def test_unknown_option_exits_2() -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["world", "info", "--bogus"])
    assert exit_info.value.code == 2


def test_console_script_is_installed() -> None:
    script = Path(sys.executable).with_name("auv-mission")
    result = subprocess.run(
        [str(script), "world", "info", "--json"], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["scenario"] == "paper"


def test_an_empty_extract_region_is_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Before: exit 1, as if the data set were broken."""
    args = ["world", "extract-coastline", "--west", "2", "--east", "1", "--south", "1", "--north", "2"]
    assert main([*args, "--gshhg", str(tmp_path), "--out", str(tmp_path / "x.npz")]) == 2
    assert "region = [2.0, 1.0, 1.0, 2.0]" in capsys.readouterr().err


def test_a_reader_that_stops_early_gets_no_error_message() -> None:
    """``world route-problem | head -1``: before, ``error: [Errno 32] Broken pipe`` on stderr."""
    script = Path(sys.executable).with_name("auv-mission")
    with subprocess.Popen(
        [str(script), "world", "route-problem"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    ) as writer:
        assert writer.stdout is not None
        assert writer.stderr is not None
        writer.stdout.close()  # the reader goes away while the world is still being built
        assert writer.wait(timeout=60) == 1
        assert writer.stderr.read() == b""


def test_up_detach_names_an_unknown_replace_at_once(capsys: pytest.CaptureFixture[str]) -> None:
    """Before: only the detached child saw it; ``up`` waited 60 s and exited 1."""
    endpoint = free_endpoint()
    assert main(["up", "--detach", "--endpoint", endpoint, "--replace", "bogus=true"]) == 2
    assert "--replace = 'bogus': is not a service" in capsys.readouterr().err
    assert not endpoint_reachable(endpoint)
