"""The true obstacles, the sonar that sees them and the vehicle's tracks of them."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray

from auv_mission.common.scenario import ObstaclesConfig, ObstacleSpec, SonarConfig
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.common.validation import InputError
from auv_mission.services.world.model import World, build_world
from auv_mission.services.world.obstacles import (
    Contacts,
    Obstacles,
    ObstacleTracks,
    random_obstacles,
    sonar_contacts,
)

EXACT = SonarConfig(range_m=400.0, position_sigma_m=0.0, radius_sigma_m=0.0)
"""A noiseless sonar: contacts carry the true centre and radius."""

VEHICLE = np.array([0.0, 0.0, 50.0])


def _obstacles(rows: list[tuple[float, float, float, float, float]]) -> Obstacles:
    """Obstacles from ``(x, y, z, radius, appear_time)`` rows."""
    table = np.array(rows, dtype=float).reshape(-1, 5)
    return Obstacles(table[:, :3], table[:, 3], table[:, 4])


# Distances of each surface from VEHICLE, against a 400 m range:
RANGE_CASES = _obstacles(
    [
        (450.0, 0.0, 50.0, 51.0, 0.0),  # 0: surface 399 m away: seen
        (0.0, 452.0, 50.0, 51.0, 0.0),  # 1: surface 401 m away: not seen
        (-300.0, 0.0, 50.0, 100.0, 500.0),  # 2: 200 m, but appears at 500 s
        (300.0, 0.0, 450.0, 101.0, 0.0),  # 3: 3-D distance 500 m, surface 399 m: seen
        (0.0, 0.0, 480.0, 29.0, 0.0),  # 4: straight below, surface 401 m: not seen
        (3000.0, 3000.0, 50.0, 100.0, 0.0),  # 5: far away
        (0.0, -380.0, 50.0, 30.0, 1000.0),  # 6: 350 m, appears at 1000 s
    ]
)


# --- sonar contacts ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("time_s", "expected"),
    [(0.0, [0, 3]), (499.9, [0, 3]), (500.0, [0, 2, 3]), (999.0, [0, 2, 3]), (1e6, [0, 2, 3, 6])],
)
def test_sonar_sees_present_obstacles_within_range(time_s: float, expected: list[int]) -> None:
    contacts = sonar_contacts(RANGE_CASES, VEHICLE, time_s, EXACT, np.random.default_rng(0))
    assert contacts.time_s == time_s
    assert contacts.ids.dtype == np.int64
    assert contacts.ids.tolist() == expected
    np.testing.assert_array_equal(contacts.centers_m, RANGE_CASES.centers_m[expected])
    np.testing.assert_array_equal(contacts.radii_m, RANGE_CASES.radii_m[expected])


def test_sonar_range_is_measured_to_the_surface() -> None:
    one = _obstacles([(500.0, 0.0, 50.0, 100.0, 0.0)])  # surface exactly 400 m away
    rng = np.random.default_rng(0)
    assert sonar_contacts(one, VEHICLE, 0.0, EXACT, rng).ids.tolist() == [0]
    short = replace(EXACT, range_m=399.0)
    assert sonar_contacts(one, VEHICLE, 0.0, short, rng).ids.tolist() == []
    assert sonar_contacts(one, [150.0, 0.0, 50.0], 0.0, short, rng).ids.tolist() == [0]


def test_sonar_sees_nothing_far_away_or_of_no_obstacles() -> None:
    rng = np.random.default_rng(0)
    far = sonar_contacts(RANGE_CASES, [9000.0, 9000.0, 0.0], 1e6, EXACT, rng)
    assert far.ids.shape == (0,)
    assert far.centers_m.shape == (0, 3)
    assert far.radii_m.shape == (0,)
    empty = sonar_contacts(Obstacles.none(), VEHICLE, 0.0, EXACT, rng)
    assert empty.ids.shape == (0,)
    assert empty.centers_m.shape == (0, 3)


def test_sonar_contacts_match_a_brute_force_check() -> None:
    rng = np.random.default_rng(42)
    k = 300
    obstacles = Obstacles(
        rng.uniform([0.0, 0.0, 0.0], [3000.0, 3000.0, 100.0], (k, 3)),
        rng.uniform(20.0, 200.0, k),
        np.where(rng.random(k) < 0.3, rng.uniform(0.0, 2000.0, k), 0.0),
    )
    cfg = SonarConfig(range_m=500.0, position_sigma_m=10.0, radius_sigma_m=5.0)
    for _ in range(50):
        vehicle = rng.uniform([0.0, 0.0, 0.0], [3000.0, 3000.0, 100.0])
        time_s = float(rng.uniform(0.0, 2500.0))
        contacts = sonar_contacts(obstacles, vehicle, time_s, cfg, rng)
        expected = [
            i
            for i in range(k)
            if obstacles.appear_time_s[i] <= time_s
            and np.linalg.norm(obstacles.centers_m[i] - vehicle) - obstacles.radii_m[i] <= cfg.range_m
        ]
        assert contacts.ids.tolist() == expected
        assert len(contacts.centers_m) == len(contacts.radii_m) == len(expected)


# Statistical tolerances. With N independent N(0, s^2) draws the sample mean has standard error
# s / sqrt(N) and the sample standard deviation about s / sqrt(2 N). Five standard errors leave
# a chance below 1e-6 per check of failing by bad luck (and the seed is fixed, so it is repeatable).
PINGS = 4000
Z = 5.0


def test_sonar_noise_is_unbiased_with_the_configured_sigma() -> None:
    centre = np.array([1000.0, 2000.0, 30.0])
    one = Obstacles(centre[np.newaxis], np.array([100.0]), np.zeros(1))
    cfg = SonarConfig(range_m=400.0, position_sigma_m=10.0, radius_sigma_m=5.0)
    rng = np.random.default_rng(20240611)
    centres = np.empty((PINGS, 3))
    radii = np.empty(PINGS)
    for n in range(PINGS):
        contacts = sonar_contacts(one, centre + np.array([150.0, 0.0, 0.0]), float(n), cfg, rng)
        assert contacts.ids.tolist() == [0]
        centres[n], radii[n] = contacts.centers_m[0], contacts.radii_m[0]
    error = centres - centre
    sigma = cfg.position_sigma_m
    np.testing.assert_array_less(np.abs(error.mean(axis=0)), Z * sigma / np.sqrt(PINGS))
    np.testing.assert_array_less(np.abs(error.std(axis=0, ddof=1) - sigma), Z * sigma / np.sqrt(2 * PINGS))
    # The three axes are independent: sample correlations have standard error 1 / sqrt(N).
    correlation = np.corrcoef(error.T)
    off_diagonal = correlation[~np.eye(3, dtype=bool)]
    np.testing.assert_array_less(np.abs(off_diagonal), Z / np.sqrt(PINGS))
    # The radius noise, far from the 1 m floor.
    r_sigma = cfg.radius_sigma_m
    assert abs(radii.mean() - 100.0) < Z * r_sigma / np.sqrt(PINGS)
    assert abs(radii.std(ddof=1) - r_sigma) < Z * r_sigma / np.sqrt(2 * PINGS)


def test_sonar_noise_is_reproducible_with_the_seed() -> None:
    cfg = SonarConfig()
    a = sonar_contacts(RANGE_CASES, VEHICLE, 1e6, cfg, np.random.default_rng(3))
    b = sonar_contacts(RANGE_CASES, VEHICLE, 1e6, cfg, np.random.default_rng(3))
    c = sonar_contacts(RANGE_CASES, VEHICLE, 1e6, cfg, np.random.default_rng(4))
    np.testing.assert_array_equal(a.centers_m, b.centers_m)
    np.testing.assert_array_equal(a.radii_m, b.radii_m)
    assert not np.array_equal(a.centers_m, c.centers_m)


def test_zero_sigma_gives_exact_centre_and_radius() -> None:
    contacts = sonar_contacts(RANGE_CASES, VEHICLE, 1e6, EXACT, np.random.default_rng(1))
    assert len(contacts.ids) > 0
    np.testing.assert_array_equal(contacts.centers_m, RANGE_CASES.centers_m[contacts.ids])
    np.testing.assert_array_equal(contacts.radii_m, RANGE_CASES.radii_m[contacts.ids])


def test_noisy_radius_never_drops_below_one_metre() -> None:
    tiny = _obstacles([(10.0, 0.0, 50.0, 2.0, 0.0)])
    cfg = SonarConfig(position_sigma_m=0.0, radius_sigma_m=50.0)
    rng = np.random.default_rng(5)
    radii = np.concatenate([sonar_contacts(tiny, VEHICLE, 0.0, cfg, rng).radii_m for _ in range(200)])
    assert radii.min() >= 1.0


# --- tracks --------------------------------------------------------------------------------------


def _contacts(time_s: float, rows: list[tuple[int, float, float, float, float]]) -> Contacts:
    """Contacts from ``(id, x, y, z, radius)`` rows."""
    table = np.array([r[1:] for r in rows], dtype=float).reshape(-1, 4)
    return Contacts(
        time_s=time_s,
        ids=np.array([r[0] for r in rows], dtype=np.int64),
        centers_m=table[:, :3],
        radii_m=table[:, 3],
    )


def test_tracks_start_empty() -> None:
    tracks = ObstacleTracks.empty()
    assert tracks.ids.shape == (0,)
    assert tracks.centers_m.shape == (0, 3)
    assert tracks.uncertainty_m(10.0, SonarConfig()).shape == (0,)


def test_update_adds_rows_and_folds_repeats_into_the_mean() -> None:
    tracks = ObstacleTracks.empty().update(
        _contacts(10.0, [(2, 100.0, 200.0, 30.0, 50.0), (5, -40.0, 0.0, 10.0, 20.0)])
    )
    assert tracks.ids.tolist() == [2, 5]
    assert tracks.counts.tolist() == [1, 1]
    assert tracks.last_seen_s.tolist() == [10.0, 10.0]
    np.testing.assert_allclose(tracks.centers_m, [[100.0, 200.0, 30.0], [-40.0, 0.0, 10.0]])
    np.testing.assert_allclose(tracks.radii_m, [50.0, 20.0])

    tracks = tracks.update(_contacts(20.0, [(5, -20.0, 10.0, 20.0, 30.0), (7, 1.0, 2.0, 3.0, 4.0)]))
    assert tracks.ids.tolist() == [2, 5, 7]
    assert tracks.counts.tolist() == [1, 2, 1]
    assert tracks.last_seen_s.tolist() == [10.0, 20.0, 20.0]
    np.testing.assert_allclose(tracks.centers_m, [[100.0, 200.0, 30.0], [-30.0, 5.0, 15.0], [1.0, 2.0, 3.0]])
    np.testing.assert_allclose(tracks.radii_m, [50.0, 25.0, 4.0])

    # A new id below the existing ones goes in its sorted place; old rows keep their data.
    tracks = tracks.update(_contacts(30.0, [(0, 9.0, 9.0, 9.0, 9.0), (5, -60.0, 40.0, 0.0, 0.0)]))
    assert tracks.ids.tolist() == [0, 2, 5, 7]
    assert tracks.counts.tolist() == [1, 1, 3, 1]
    assert tracks.last_seen_s.tolist() == [30.0, 10.0, 30.0, 20.0]
    np.testing.assert_allclose(tracks.centers_m[2], [-40.0, 50.0 / 3.0, 10.0])
    np.testing.assert_allclose(tracks.radii_m[2], 50.0 / 3.0)
    np.testing.assert_allclose(tracks.centers_m[[1, 3]], [[100.0, 200.0, 30.0], [1.0, 2.0, 3.0]])


def test_update_with_no_contacts_changes_nothing() -> None:
    tracks = ObstacleTracks.empty().update(_contacts(10.0, [(3, 1.0, 2.0, 3.0, 4.0)]))
    same = tracks.update(_contacts(50.0, []))
    assert same.ids.tolist() == [3]
    assert same.counts.tolist() == [1]
    assert same.last_seen_s.tolist() == [10.0]
    np.testing.assert_array_equal(same.sums_m, tracks.sums_m)


def test_update_does_not_modify_the_old_tracks() -> None:
    first = ObstacleTracks.empty().update(_contacts(10.0, [(3, 1.0, 2.0, 3.0, 4.0)]))
    first.update(_contacts(20.0, [(3, 5.0, 6.0, 7.0, 8.0)]))
    assert first.counts.tolist() == [1]
    assert first.last_seen_s.tolist() == [10.0]
    np.testing.assert_array_equal(first.sums_m, [[1.0, 2.0, 3.0, 4.0]])


def test_tracks_of_noisy_pings_converge_to_the_truth() -> None:
    centre = np.array([1000.0, 2000.0, 30.0])
    one = Obstacles(centre[np.newaxis], np.array([100.0]), np.zeros(1))
    cfg = SonarConfig(position_sigma_m=10.0, radius_sigma_m=5.0)
    rng = np.random.default_rng(7)
    tracks = ObstacleTracks.empty()
    for n in range(PINGS):
        tracks = tracks.update(sonar_contacts(one, centre + np.array([0.0, 100.0, 0.0]), float(n), cfg, rng))
    assert tracks.counts.tolist() == [PINGS]
    # The track is the mean of the pings: standard error sigma / sqrt(N) per axis.
    np.testing.assert_array_less(np.abs(tracks.centers_m[0] - centre), Z * 10.0 / np.sqrt(PINGS))
    assert abs(tracks.radii_m[0] - 100.0) < Z * 5.0 / np.sqrt(PINGS)


def _seen(counts: list[int], last_seen_s: list[float]) -> ObstacleTracks:
    n = len(counts)
    return ObstacleTracks(
        np.arange(n, dtype=np.int64),
        np.column_stack([np.zeros((n, 3)), 100.0 * np.array(counts, dtype=float)]),  # radius 100
        np.array(counts, dtype=np.int64),
        np.array(last_seen_s, dtype=float),
    )


def test_uncertainty_when_just_seen_shrinks_with_the_count() -> None:
    cfg = SonarConfig(position_sigma_m=10.0, sigmas=3.0, uncertainty_growth_mps=0.2)
    tracks = _seen([1, 4, 9, 100], [50.0, 50.0, 50.0, 50.0])
    np.testing.assert_allclose(tracks.uncertainty_m(50.0, cfg), [30.0, 15.0, 10.0, 3.0])


def test_uncertainty_grows_linearly_after_last_seen() -> None:
    cfg = SonarConfig(position_sigma_m=10.0, sigmas=3.0, uncertainty_growth_mps=0.2)
    tracks = _seen([1, 4], [10.0, 40.0])
    fresh = 3.0 * 10.0 / np.sqrt([1.0, 4.0])
    for time_s in (40.0, 41.0, 100.0, 1000.0):
        expected = fresh + 0.2 * (time_s - np.array([10.0, 40.0]))
        np.testing.assert_allclose(tracks.uncertainty_m(time_s, cfg), expected)
    # Linear: equal steps in time give equal growth.
    u = np.array([tracks.uncertainty_m(t, cfg) for t in (100.0, 200.0, 300.0)])
    np.testing.assert_allclose(np.diff(u, axis=0), 20.0)


def test_uncertainty_never_drops_below_fresh_before_last_seen() -> None:
    cfg = SonarConfig(position_sigma_m=10.0, sigmas=3.0, uncertainty_growth_mps=0.2)
    tracks = _seen([1], [100.0])
    np.testing.assert_allclose(tracks.uncertainty_m(20.0, cfg), [30.0])


def test_uncertainty_after_real_updates() -> None:
    cfg = SonarConfig(position_sigma_m=8.0, sigmas=2.0, uncertainty_growth_mps=0.5)
    tracks = ObstacleTracks.empty()
    for time_s in (0.0, 10.0, 20.0, 30.0):
        tracks = tracks.update(_contacts(time_s, [(4, 0.0, 0.0, 0.0, 10.0)]))
    tracks = tracks.update(_contacts(35.0, [(9, 0.0, 0.0, 0.0, 10.0)]))
    np.testing.assert_allclose(tracks.uncertainty_m(30.0, cfg), [2.0 * 8.0 / 2.0, 2.0 * 8.0])
    np.testing.assert_allclose(tracks.uncertainty_m(60.0, cfg), [8.0 + 0.5 * 30.0, 16.0 + 0.5 * 25.0])


def test_avoid_radii_are_radius_plus_uncertainty() -> None:
    cfg = SonarConfig(position_sigma_m=10.0, sigmas=3.0, uncertainty_growth_mps=0.2)
    tracks = ObstacleTracks.empty()
    tracks = tracks.update(_contacts(0.0, [(1, 0.0, 0.0, 0.0, 40.0), (2, 0.0, 0.0, 0.0, 70.0)]))
    tracks = tracks.update(_contacts(10.0, [(1, 0.0, 0.0, 0.0, 60.0)]))
    for time_s in (10.0, 110.0):
        avoid = tracks.avoid_radii_m(time_s, cfg)
        np.testing.assert_allclose(avoid, tracks.radii_m + tracks.uncertainty_m(time_s, cfg))
    np.testing.assert_allclose(
        tracks.avoid_radii_m(110.0, cfg), [50.0 + 30.0 / np.sqrt(2.0) + 20.0, 70.0 + 30.0 + 22.0]
    )


# --- inside ----------------------------------------------------------------------------------------

INSIDE = _obstacles([(0.0, 0.0, 0.0, 10.0, 0.0), (100.0, 0.0, 0.0, 20.0, 50.0)])


def test_inside_without_margin() -> None:
    points = [[9.9, 0.0, 0.0], [10.1, 0.0, 0.0], [0.0, 0.0, -9.0], [6.0, 6.0, 6.0], [0.0, 50.0, 0.0]]
    np.testing.assert_array_equal(INSIDE.inside(points, 0.0), [True, False, True, False, False])


def test_inside_with_margin() -> None:
    points = [[14.0, 0.0, 0.0], [16.0, 0.0, 0.0], [0.0, 0.0, 9.0], [6.0, 6.0, 6.0]]
    np.testing.assert_array_equal(INSIDE.inside(points, 0.0, margin_m=5.0), [True, False, True, True])


def test_inside_respects_appear_time() -> None:
    point = [110.0, 0.0, 0.0]
    assert INSIDE.inside(point, 0.0).tolist() == [False]
    assert INSIDE.inside(point, 49.9).tolist() == [False]
    assert INSIDE.inside(point, 50.0).tolist() == [True]
    assert INSIDE.inside(point, 1e6).tolist() == [True]
    assert INSIDE.inside([[125.0, 0.0, 0.0]], 60.0, margin_m=10.0).tolist() == [True]
    assert INSIDE.inside([[125.0, 0.0, 0.0]], 40.0, margin_m=10.0).tolist() == [False]
    np.testing.assert_array_equal(INSIDE.present(49.0), [True, False])


def test_inside_with_no_obstacles() -> None:
    result = Obstacles.none().inside(np.zeros((4, 3)), 0.0, margin_m=100.0)
    assert result.dtype == np.bool_
    assert result.tolist() == [False] * 4
    assert Obstacles.none().count == 0


# --- random obstacles on the default world -------------------------------------------------------


@pytest.fixture(scope="module")
def world() -> World:
    return build_world(load_scenario())


def _edges(world: World) -> NDArray[np.int64]:
    return np.array(sorted(world.graph.edges), dtype=np.int64)


def _check_obstacles(world: World, cfg: ObstaclesConfig, obstacles: Obstacles) -> None:
    assert obstacles.count == cfg.count
    assert obstacles.centers_m.shape == (cfg.count, 3)
    x, y = obstacles.centers_m[:, 0], obstacles.centers_m[:, 1]
    assert world.seamap.is_navigable(x, y).all()
    nodes = world.nodes_m
    horizontal = np.linalg.norm(obstacles.centers_m[:, np.newaxis, :2] - nodes[np.newaxis, :, :2], axis=2)
    assert (horizontal >= (obstacles.radii_m + cfg.clearance_m)[:, np.newaxis]).all()
    assert (obstacles.radii_m >= cfg.radius_m[0]).all()
    assert (obstacles.radii_m <= cfg.radius_m[1]).all()
    depth = obstacles.centers_m[:, 2]
    assert (depth >= cfg.depth_m[0]).all()
    assert (depth <= cfg.depth_m[1]).all()
    sudden = obstacles.appear_time_s > 0.0
    assert np.count_nonzero(sudden) == cfg.sudden
    assert (obstacles.appear_time_s[~sudden] == 0.0).all()
    assert (obstacles.appear_time_s[sudden] >= cfg.appear_time_s[0]).all()
    assert (obstacles.appear_time_s[sudden] <= cfg.appear_time_s[1]).all()


def test_default_world_obstacles_follow_the_config(world: World) -> None:
    cfg = world.scenario.obstacles
    assert (cfg.count, cfg.sudden) == (6, 2)
    _check_obstacles(world, cfg, world.obstacles)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_random_obstacles_follow_the_config(world: World, seed: int) -> None:
    cfg = world.scenario.obstacles
    obstacles = random_obstacles(cfg, world.nodes_m, _edges(world), world.seamap, np.random.default_rng(seed))
    _check_obstacles(world, cfg, obstacles)


@pytest.mark.parametrize(
    "changes",
    [
        {"count": 20, "sudden": 7, "appear_time_s": (100.0, 200.0)},
        {"count": 10, "sudden": 10, "clearance_m": 300.0, "radius_m": (30.0, 60.0)},
        {"count": 5, "sudden": 0, "depth_m": (40.0, 45.0), "lateral_sigma_m": 0.0},
        {"count": 1, "sudden": 1, "appear_time_s": (1000.0, 1000.0)},
    ],
)
def test_random_obstacles_follow_other_configs(world: World, changes: dict[str, object]) -> None:
    cfg = replace(world.scenario.obstacles, **changes)  # type: ignore[arg-type]
    obstacles = random_obstacles(cfg, world.nodes_m, _edges(world), world.seamap, np.random.default_rng(11))
    _check_obstacles(world, cfg, obstacles)


def test_random_obstacles_same_seed_same_arrays(world: World) -> None:
    cfg = world.scenario.obstacles
    edges = _edges(world)

    def draw(seed: int) -> Obstacles:
        return random_obstacles(cfg, world.nodes_m, edges, world.seamap, np.random.default_rng(seed))

    a, b, c = draw(8), draw(8), draw(9)
    np.testing.assert_array_equal(a.centers_m, b.centers_m)
    np.testing.assert_array_equal(a.radii_m, b.radii_m)
    np.testing.assert_array_equal(a.appear_time_s, b.appear_time_s)
    assert not np.array_equal(a.centers_m, c.centers_m)


def test_world_obstacles_are_reproducible(world: World) -> None:
    again = build_world(load_scenario())
    np.testing.assert_array_equal(again.obstacles.centers_m, world.obstacles.centers_m)
    np.testing.assert_array_equal(again.obstacles.radii_m, world.obstacles.radii_m)
    np.testing.assert_array_equal(again.obstacles.appear_time_s, world.obstacles.appear_time_s)


def test_random_obstacles_listed_ones_are_returned_as_given(world: World) -> None:
    cfg = replace(
        world.scenario.obstacles,
        obstacles=(ObstacleSpec((1.0, 2.0, 3.0), 4.0), ObstacleSpec((5.0, 6.0, 7.0), 8.0, 90.0)),
    )
    obstacles = random_obstacles(cfg, world.nodes_m, _edges(world), world.seamap, np.random.default_rng(0))
    np.testing.assert_array_equal(obstacles.centers_m, [[1.0, 2.0, 3.0], [5.0, 6.0, 7.0]])
    np.testing.assert_array_equal(obstacles.radii_m, [4.0, 8.0])
    np.testing.assert_array_equal(obstacles.appear_time_s, [0.0, 90.0])


def test_random_obstacles_zero_count(world: World) -> None:
    cfg = replace(world.scenario.obstacles, count=0, sudden=0)
    obstacles = random_obstacles(cfg, world.nodes_m, _edges(world), world.seamap, np.random.default_rng(0))
    assert obstacles.count == 0
    assert obstacles.centers_m.shape == (0, 3)


def test_random_obstacles_that_cannot_fit_name_the_count(world: World) -> None:
    cfg = replace(world.scenario.obstacles, clearance_m=50_000.0)
    with pytest.raises(InputError) as info:
        random_obstacles(
            cfg, world.nodes_m, _edges(world), world.seamap, np.random.default_rng(0), max_tries=5
        )
    assert info.value.field == "obstacles.count"
    assert str(info.value).startswith("obstacles.count = 6: ")


def test_random_obstacles_need_edges(world: World) -> None:
    with pytest.raises(InputError) as info:
        random_obstacles(
            world.scenario.obstacles,
            world.nodes_m,
            np.zeros((0, 2), dtype=np.int64),
            world.seamap,
            np.random.default_rng(0),
        )
    assert info.value.field == "obstacles.count"
