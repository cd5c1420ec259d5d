"""B-spline paths between two waypoints (eq. 8), for whole populations of control points.

A path is a clamped B-spline (degree 3, or less with few points) whose first and last control
points are the start and goal waypoints and whose ``n`` inner control points are what the
optimiser moves (``X = sum_i theta_x(i) B_i,K``, the same for ``Y`` and ``Z``: eq. 8). The curve is
sampled at ``M`` uniformly spaced parameter values; the basis matrix ``B (M, n + 2)`` comes from
``scipy.interpolate.BSpline.design_matrix`` once, so a population of ``P`` paths is one product:
``points (P, M, 3) = B @ control (P, n + 2, 3)``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline


def clamped_knots(count: int, degree: int) -> NDArray[np.float64]:
    """Knots on [0, 1] of a clamped spline with ``count`` control points: ends repeated."""
    inner = np.linspace(0.0, 1.0, count - degree + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])


@lru_cache(maxsize=64)
def basis_matrix(count: int, samples: int, degree: int = 3) -> NDArray[np.float64]:
    """``(samples, count)``: the B-spline basis at ``samples`` parameters in [0, 1].

    Each row sums to 1, the first is ``(1, 0, ...)`` and the last ``(..., 0, 1)``: the curve
    starts at the first control point and ends at the last. Cached: it depends only on sizes.
    """
    if count < 2 or samples < 2:
        raise ValueError(f"need at least 2 control points and 2 samples, got {count} and {samples}")
    k = min(degree, count - 1)
    u = np.linspace(0.0, 1.0, samples)
    matrix = np.asarray(BSpline.design_matrix(u, clamped_knots(count, k), k).toarray(), dtype=np.float64)
    matrix.setflags(write=False)
    return matrix


def curves(
    inner_m: ArrayLike, start_m: ArrayLike, goal_m: ArrayLike, samples: int, degree: int = 3
) -> NDArray[np.float64]:
    """Sampled paths ``(P, samples, 3)`` from inner control points ``(P, n, 3)`` (eq. 8)."""
    inner = np.asarray(inner_m, dtype=float)
    if inner.ndim == 2:
        inner = inner[np.newaxis]
    pop = inner.shape[0]
    start = np.broadcast_to(np.asarray(start_m, dtype=float), (pop, 1, 3))
    goal = np.broadcast_to(np.asarray(goal_m, dtype=float), (pop, 1, 3))
    control = np.concatenate([start, inner, goal], axis=1)
    basis = basis_matrix(control.shape[1], samples, degree)
    return np.asarray(basis @ control, dtype=np.float64)  # (M, K) @ (P, K, 3), broadcast over P


def fit_inner(polyline_m: ArrayLike, inner: int, samples: int = 200, degree: int = 3) -> NDArray[np.float64]:
    """Inner control points ``(inner, 3)`` whose curve best fits a polyline (least squares).

    The polyline is resampled uniformly by arc length; its ends stay the curve's ends.
    """
    line = np.asarray(polyline_m, dtype=float)
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
    u = np.linspace(0.0, along[-1], samples)
    target = np.column_stack([np.interp(u, along, line[:, d]) for d in range(3)])
    basis = basis_matrix(inner + 2, samples, degree)
    rhs = target - np.outer(basis[:, 0], line[0]) - np.outer(basis[:, -1], line[-1])
    solution, *_ = np.linalg.lstsq(basis[:, 1:-1], rhs, rcond=None)
    return np.asarray(solution, dtype=np.float64)


def points_at(
    inner_m: ArrayLike, start_m: ArrayLike, goal_m: ArrayLike, u: ArrayLike, degree: int = 3
) -> NDArray[np.float64]:
    """The curve of inner control points ``(n, 3)`` (eq. 8) at the parameters ``u`` in [0, 1]."""
    inner = np.asarray(inner_m, dtype=float).reshape(-1, 3)
    control = np.concatenate([np.asarray(start_m, float)[None], inner, np.asarray(goal_m, float)[None]])
    k = min(degree, len(control) - 1)
    params = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    basis = BSpline.design_matrix(params, clamped_knots(len(control), k), k).toarray()
    return np.asarray(basis @ control, dtype=np.float64)


def by_arc_length(
    inner_m: ArrayLike, start_m: ArrayLike, goal_m: ArrayLike, spacing_m: float, degree: int = 3
) -> NDArray[np.float64]:
    """The curve of ``inner_m`` sampled evenly by arc length, consecutive points at most
    ``spacing_m`` apart (the parameter is not proportional to arc length: uniform parameter
    samples bunch where the control points are close and spread where they are far apart).

    The arc length comes from a dense polyline of the curve (at least 8 points per final
    step); the points returned lie on the curve itself, so the chord between two of them is
    at most the arc between them.
    """
    inner = np.asarray(inner_m, dtype=float).reshape(-1, 3)
    dense = max(8 * (inner.shape[0] + 2), 64)
    for _ in range(8):
        u = np.linspace(0.0, 1.0, dense)
        line = points_at(inner, start_m, goal_m, u, degree)
        along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
        steps = max(int(np.ceil(along[-1] / (0.98 * spacing_m))), 1)
        if dense >= 8 * steps:
            break
        dense = 8 * steps + 1
    target = np.linspace(0.0, along[-1], steps + 1)
    points = points_at(inner, start_m, goal_m, np.interp(target, along, u), degree)
    points[0], points[-1] = np.asarray(start_m, float), np.asarray(goal_m, float)
    return points


def refine_inner(
    inner_m: ArrayLike, start_m: ArrayLike, goal_m: ArrayLike, count: int, samples: int = 400, degree: int = 3
) -> NDArray[np.float64]:
    """``count`` inner control points whose curve is the curve of ``inner_m`` (least squares on
    the same parameters; exact where the new knots contain the old ones: 5 inner points -> 9 -> 17)."""
    inner = np.asarray(inner_m, dtype=float).reshape(-1, 3)
    if count == inner.shape[0]:
        return inner.copy()
    ends = np.stack([np.asarray(start_m, float), np.asarray(goal_m, float)])
    old = basis_matrix(inner.shape[0] + 2, samples, degree)
    new = basis_matrix(count + 2, samples, degree)
    target = old[:, 1:-1] @ inner + (old[:, [0, -1]] - new[:, [0, -1]]) @ ends
    solution, *_ = np.linalg.lstsq(new[:, 1:-1], target, rcond=None)
    return np.asarray(solution, dtype=np.float64)
