"""The expected time of each edge of a route problem: its straight leg through a current field.

What the vehicle expects an edge to take (``T_exp`` of section 4.3, eq. 3's ``t_ij`` with the leg
through the known current in place of ``d / V``: ``mission.current_aware_times``), and what the
Monte Carlo study's offline optimum prices each edge at through the true current. All edges at
once, as paths of ``samples`` points through :func:`auv_mission.common.kinematics.along_path`
(eq. 6-11); a leg the current makes impossible counts at a tenth of the speed, as the path cost
(services/path_planner/cost.py) prices it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.currents import CurrentField
from auv_mission.common.kinematics import along_path
from auv_mission.common.route_problem import RouteProblem

SAMPLES = 24
"""Points per straight leg."""
INFEASIBLE_SPEED_FACTOR = 0.1
"""A leg the current makes impossible is priced at this fraction of the water speed."""


def straight_leg_times_s(
    problem: RouteProblem, currents: CurrentField, samples: int = SAMPLES, depart_s: float = 0.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each edge's straight leg through ``currents``, from ``u`` to ``v`` and back, in seconds,
    set off at ``depart_s`` (a current that changes in time: as it is then)."""
    a, b = problem.nodes_m[problem.edges[:, 0]], problem.nodes_m[problem.edges[:, 1]]
    frac = np.linspace(0.0, 1.0, samples)[None, :, None]
    times = []
    for p0, p1 in ((a, b), (b, a)):
        k = along_path(p0[:, None, :] + frac * (p1 - p0)[:, None, :], currents, problem.speed_mps, depart_s)
        slow = k.piece_length_m / (INFEASIBLE_SPEED_FACTOR * problem.speed_mps)
        times.append(np.maximum(np.where(k.feasible, k.piece_time_s, slow).sum(axis=1), 1e-6))
    return times[0], times[1]


def travel_through_current_s(
    problem: RouteProblem,
    currents: CurrentField,
    samples: int = SAMPLES,
    slower: bool = True,
    depart_s: float = 0.0,
) -> NDArray[np.float64]:
    """Each edge's straight leg through ``currents``, the slower (or faster) of its two
    directions (s), set off at ``depart_s``."""
    there, back = straight_leg_times_s(problem, currents, samples, depart_s)
    return np.asarray(np.maximum(there, back) if slower else np.minimum(there, back), dtype=np.float64)
