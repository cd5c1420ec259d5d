"""Which numeric kernels a process runs: what a recording notes so that ``replay --check`` can
plan again with the same ones.

The planners' searches amplify a last-bit difference into another path, and the bits depend on
more than the code: numpy picks its SIMD kernels from the CPU's features at run time (less those
``NPY_DISABLE_CPU_FEATURES`` names), OpenBLAS its kernel from the CPU (or ``OPENBLAS_CORETYPE``)
and the split of its work from its thread count. Two things are noted:

- :func:`environment`: the variables that choose them (:data:`VARIABLES`), as set in this process
  (the recorder's, which the supervisor started with the planners' own environment);
- :func:`fingerprint`: what they chose here: the machine, numpy's version and the CPU features
  its dispatch uses, and each BLAS library's version, kernel and threads (``threadpoolctl``).

A process started with a recording's :func:`environment` on a machine whose :func:`fingerprint`
then equals the recording's computes the same bits; one whose fingerprint differs cannot, and
``replay --check`` says so (:func:`differences`).
"""

from __future__ import annotations

import importlib
import json
import os
import platform
from typing import Any

VARIABLES = (
    "NPY_DISABLE_CPU_FEATURES",
    "NPY_ENABLE_CPU_FEATURES",
    "OPENBLAS_CORETYPE",
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "GOTO_NUM_THREADS",
    "MKL_NUM_THREADS",
    "MKL_CBWR",
)
"""Environment variables that choose numpy's and the BLAS libraries' kernels or threads."""


def environment(env: dict[str, str] | None = None) -> dict[str, str]:
    """The :data:`VARIABLES` set in ``env`` (this process's environment by default)."""
    source = os.environ if env is None else env
    return {name: source[name] for name in VARIABLES if name in source}


def fingerprint() -> dict[str, Any]:
    """What the kernels of this process are (module docstring), as plain JSON values."""
    import numpy as np
    import scipy.linalg  # noqa: F401  (loads scipy's BLAS: the planners use both libraries)
    import threadpoolctl

    umath = importlib.import_module("numpy._core._multiarray_umath")  # numpy's dispatch tables

    features = getattr(umath, "__cpu_features__", {})
    dispatch = [*getattr(umath, "__cpu_baseline__", []), *getattr(umath, "__cpu_dispatch__", [])]
    blas = [
        {
            "library": str(info.get("internal_api", "")),
            "version": str(info.get("version", "")),
            "kernel": str(info.get("architecture", "")),
            "threads": int(info.get("num_threads", 0)),
        }
        for info in threadpoolctl.threadpool_info()
        if info.get("user_api") == "blas"
    ]
    return {
        "machine": platform.machine(),
        "numpy": np.__version__,
        "numpy_dispatch": sorted(f for f in dict.fromkeys(dispatch) if features.get(f)),
        "blas": sorted(blas, key=lambda b: (b["library"], b["version"])),
    }


def metadata() -> dict[str, str]:
    """The recording's ``kernels`` metadata record (MCAP metadata values are strings)."""
    return {"environment": json.dumps(environment()), "fingerprint": json.dumps(fingerprint())}


def from_metadata(record: dict[str, str] | None) -> tuple[dict[str, str], dict[str, Any]] | None:
    """The environment and fingerprint of a ``kernels`` metadata record, or ``None`` (a
    recording made before it was noted, or a record that does not read)."""
    if not record:
        return None
    try:
        env, found = json.loads(record["environment"]), json.loads(record["fingerprint"])
    except (KeyError, TypeError, ValueError):
        return None
    if not isinstance(env, dict) or not isinstance(found, dict):
        return None
    return {str(k): str(v) for k, v in env.items()}, found


def differences(recorded: dict[str, Any], here: dict[str, Any]) -> list[str]:
    """What differs between two fingerprints, one phrase each (empty: the same kernels)."""
    out = []
    for name in sorted(set(recorded) | set(here)):
        if recorded.get(name) != here.get(name):
            out.append(f"{name}: recorded {recorded.get(name)!r}, here {here.get(name)!r}")
    return out
