"""World benchmark: the current (eq. 5, and a gridded one changing in time) at 10^6 points, the
default world, weight models.

    .venv/bin/python benchmarks/world.py [--repeats N]

Prints wall times (best of N for the current, median of N for the world) and, as a figure that
travels between machines, the current's time as a ratio to a reference run in the same process:
one ``np.exp`` over as many values as the field needs (points x vortices), the transcendental
work eq. 5 cannot avoid. Peak memory of the evaluation is measured with tracemalloc.
"""

from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc
from collections.abc import Callable

import numpy as np

from auv_mission.common.currents import GriddedField, LambField
from auv_mission.common.geo import LocalFrame
from auv_mission.common.scenario import WEIGHT_MODELS
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.services.world import coastline
from auv_mission.services.world.graph import assign_tasks, edge_weight
from auv_mission.services.world.model import build_world
from auv_mission.services.world.ocean import true_field
from auv_mission.services.world.seamap import rasterise

POINTS = 1_000_000


def timings(repeats: int, func: Callable[[], object]) -> list[float]:
    """Wall seconds of ``repeats`` calls of ``func``."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return times


def best_of(repeats: int, func: Callable[[], object]) -> float:
    return min(timings(repeats, func))


def median_of(repeats: int, func: Callable[[], object]) -> float:
    return statistics.median(timings(repeats, func))


def bench_currents(repeats: int) -> None:
    scenario = load_scenario()
    field = true_field(scenario.currents, 10_000.0, 10_000.0, scenario.rng("currents"))
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 10_000, POINTS)
    y = rng.uniform(0, 10_000, POINTS)
    args = rng.uniform(-5, 0, POINTS * field.count)
    field.velocity(x, y)  # warm up
    t_field = best_of(repeats, lambda: field.velocity(x, y))
    t_exp = best_of(repeats, lambda: np.exp(args))
    tracemalloc.start()
    field.velocity(x, y)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    grid = np.linspace(0, 10_000, 1000)
    t_grid = best_of(repeats, lambda: field.on_grid(grid, grid))
    print(f"current, eq. 5, {field.count} vortices, {POINTS:,} points")
    print(f"  time                 {t_field * 1e3:8.1f} ms  ({t_field / POINTS * 1e9:.0f} ns per point)")
    print(f"  reference np.exp     {t_exp * 1e3:8.1f} ms  over {POINTS * field.count:,} values")
    print(f"  ratio to reference   {t_field / t_exp:8.2f}")
    print(f"  peak memory          {peak / 2**20:8.1f} MiB  ({peak / POINTS:.0f} B per point)")
    print(f"  1000 x 1000 grid     {t_grid * 1e3:8.1f} ms")
    one = LambField(field.centers_m, field.radii_m, field.strengths_m2ps)
    t_single = best_of(max(repeats, 5) * 20, lambda: one.velocity(5000.0, 5000.0))
    print(f"  one point            {t_single * 1e6:8.1f} us")
    bench_gridded(repeats, field, x, y, t_field)


def bench_gridded(repeats: int, lamb: LambField, x: np.ndarray, y: np.ndarray, t_lamb_s: float) -> None:
    """A gridded field that changes in time (issue 16: an ocean model's hourly output over a
    day, the Lamb field sampled on a 1/100 degree grid, ~100 x 110 points, 25 times), at the
    same 10^6 points, each at its own time; goal: within 3x of the Lamb field's time."""
    xs, ys, hours = np.linspace(-500, 10_500, 110), np.linspace(-500, 10_500, 100), np.arange(25.0)
    u, v = lamb.on_grid(xs, ys)
    tide = np.cos(2.0 * np.pi * hours / 12.42)[:, None, None]
    field = GriddedField(xs, ys, hours * 3600.0, u[None] * tide, v[None] * tide)
    t = np.random.default_rng(1).uniform(0.0, 24 * 3600.0, len(x))
    field.velocity(x, y, t)  # warm up
    t_grid = best_of(repeats, lambda: field.velocity(x, y, t))
    tracemalloc.start()
    field.velocity(x, y, t)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(
        f"current, gridded {len(xs)} x {len(ys)} x {len(hours)} times, {len(x):,} points at their own times"
    )
    print(f"  time                 {t_grid * 1e3:8.1f} ms  ({t_grid / len(x) * 1e9:.0f} ns per point)")
    print(f"  ratio to eq. 5       {t_grid / t_lamb_s:8.2f}  (goal: <= 3)")
    print(f"  peak memory          {peak / 2**20:8.1f} MiB")


def bench_world(repeats: int) -> None:
    scenario = load_scenario()
    build_world(scenario)  # warm caches and imports
    t_world = median_of(repeats, lambda: build_world(scenario))
    m = scenario.map
    frame = LocalFrame(m.center_lat_deg, m.center_lon_deg, m.width_m, m.height_m)
    t_load = median_of(repeats, coastline.load)
    land = [ring for level, ring in coastline.load().to_local(frame) if level == 1]
    print(f"default world ({scenario.name}, seed {scenario.seed}), median of {repeats}")
    print(f"  build_world          {t_world * 1e3:8.1f} ms")
    print(f"  of which: coastline  {t_load * 1e3:8.1f} ms (load the shipped extract)")
    for cell in (50.0, 25.0, 10.0):
        t_raster = median_of(repeats, lambda cell=cell: rasterise(frame, land, cell, m.coast_band_m))  # type: ignore[misc]
        cells = int(round(m.width_m / cell) * round(m.height_m / cell))
        print(f"  rasterise at {cell:4.0f} m  {t_raster * 1e3:8.1f} ms ({cells:,} cells)")
    t_field = median_of(
        repeats, lambda: true_field(scenario.currents, m.width_m, m.height_m, scenario.rng("currents"))
    )
    print(f"  random current field {t_field * 1e3:8.1f} ms (incl. the 200 x 200 cap check)")


def compare_weight_models(worlds: int) -> None:
    """Eq. 3 as printed against the default model, over the tasks of many generated worlds."""
    rng = np.random.default_rng(0)
    cfg = load_scenario().tasks
    tasks = [assign_tasks(np.array([[i, i + 1] for i in range(60)]), cfg, rng) for _ in range(worlds)]
    every = [t for world in tasks for t in world.values()]
    print(f"edge weights of {len(every):,} tasks ({worlds} worlds x {cfg.count}), plain edge = 1")
    for model in WEIGHT_MODELS:
        w = np.array([edge_weight(t, model, cfg.plain_edge_weight) for t in every])
        print(
            f"  {model:7s} below a plain edge {np.mean(w < cfg.plain_edge_weight):6.1%}   "
            f"median {np.median(w):6.2f}   5th-95th percentile {np.percentile(w, 5):.2f}-"
            f"{np.percentile(w, 95):.2f}   max {w.max():.1f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    bench_currents(args.repeats)
    bench_world(args.repeats)
    compare_weight_models(100)


if __name__ == "__main__":
    main()
