#!/usr/bin/env python3
"""The quick start: sets up ``.venv`` with the pinned dependencies on first use, then runs.

    python3 dev.py run    [ARGS...]   the main job: fly the default mission (ARGS go to auv-mission run)
    python3 dev.py test   [ARGS...]   the test suite (pytest, one worker per core; ARGS go to pytest)
    python3 dev.py lint               ruff (lint and format check) and mypy
    python3 dev.py golden             re-record the golden missions (tests/golden/), after changing
                                      a planner on purpose
    python3 dev.py docs               write docs/scenario.md's field tables from the declarations
    python3 dev.py setup              only create or update .venv

Needs only Python 3.11+. ``.venv`` is rebuilt whenever ``requirements.lock`` or
``pyproject.toml`` changes (a hash of both is kept in ``.venv/auv-mission.stamp``).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
STAMP = VENV / "auv-mission.stamp"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
PYTHON = BIN / ("python.exe" if os.name == "nt" else "python")
LOCK_INPUTS = ("requirements.lock", "pyproject.toml")


def _fingerprint() -> str:
    digest = hashlib.sha256()
    for name in LOCK_INPUTS:
        digest.update((ROOT / name).read_bytes())
    return digest.hexdigest()


def _pip(*args: str) -> None:
    subprocess.run([str(PYTHON), "-m", "pip", "--disable-pip-version-check", "-q", *args], check=True)


def setup() -> None:
    """Create ``.venv`` and install the locked dependencies and the project (editable)."""
    if sys.version_info < (3, 11):  # noqa: UP036 (dev.py may be started by an older python3)
        sys.exit(f"dev.py: Python 3.11 or newer is needed, this is {sys.version.split()[0]}")
    if STAMP.is_file() and STAMP.read_text().strip() == _fingerprint() and PYTHON.exists():
        return
    if not PYTHON.exists():
        print(f"dev.py: creating {VENV} ...", file=sys.stderr, flush=True)
        venv.EnvBuilder(with_pip=True, clear=True).create(VENV)
    print("dev.py: installing the pinned dependencies (first run only) ...", file=sys.stderr, flush=True)
    # With bytecode compiled here (pip's default): where PYTHONDONTWRITEBYTECODE is set, as on the
    # CI machines, nothing would be compiled later and every process would compile its imports.
    _pip("install", "-r", str(ROOT / "requirements.lock"))
    _pip("install", "--no-deps", "-e", str(ROOT))
    STAMP.write_text(_fingerprint() + "\n")


GOLDEN = (("small", 7), ("late", 3))
"""The golden missions: (scenario in scenarios/, seed) -> tests/golden/<scenario>-<seed>.mcap."""
GOLDEN_ENV = {
    "NPY_DISABLE_CPU_FEATURES": "AVX512_ICL AVX512_SPR X86_V4",
    "OPENBLAS_CORETYPE": "Haswell",
    "OPENBLAS_NUM_THREADS": "1",
}
"""= auv_mission.replay.PORTABLE_ENV (a test keeps them equal): recorded where they are checked."""


def _golden() -> int:
    import shutil
    import tempfile

    for name, seed in GOLDEN:
        with tempfile.TemporaryDirectory() as tmp:
            code = _run(
                BIN / "auv-mission", "run", "--scenario", ROOT / "scenarios" / f"{name}.toml",
                "--seed", str(seed), "--out", tmp, "--quiet", env=GOLDEN_ENV,
            )  # fmt: skip
            if code:
                return code
            target = ROOT / "tests" / "golden" / f"{name}-{seed}.mcap"
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(Path(tmp) / "mission.mcap", target)
            print(f"dev.py: recorded {target.relative_to(ROOT)}", file=sys.stderr)
    return 0


def _run(*command: str | Path, env: dict[str, str] | None = None) -> int:
    full = {**os.environ, **env} if env else None
    return subprocess.run([str(c) for c in command], cwd=ROOT, env=full).returncode


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in {"run", "test", "lint", "setup", "golden", "docs"}:
        print(__doc__, file=sys.stderr)
        return 2
    action, rest = argv[0], argv[1:]
    setup()
    if action == "setup":
        return 0
    if action == "run":
        args = rest or ["--out", str(ROOT / "out")]
        return _run(BIN / "auv-mission", "run", *args)
    if action == "test":
        # One pytest worker per core (pytest-xdist): most tests are CPU-bound planning, and the
        # suite fits the CI's 10 minutes only spread over the machine's cores. `-n 0` runs it
        # in one process. Each module stays on one worker (`loadscope`): a module's fixtures
        # (a supervisor, a mission, a study, a fresh venv) are then made once, not once per
        # worker that runs one of its tests (1109 tests in 450 s here, against 495 s).
        chosen = any(a.startswith(("-n", "--numprocesses")) for a in rest)
        workers = [] if chosen else ["-n", "auto", "--dist", "loadscope"]
        return _run(PYTHON, "-m", "pytest", *workers, *rest)
    if action == "golden":
        return _golden()
    if action == "docs":
        write = "from auv_mission.common.scenario_docs import rewrite; rewrite('docs/scenario.md')"
        return _run(PYTHON, "-c", write)
    for command in ((BIN / "ruff", "check", "."), (BIN / "ruff", "format", "--check", ".")):
        code = _run(*command)
        if code:
            return code
    return _mypy()


TYPECHECK = VENV / "typecheck"
"""Where :func:`_mypy` lays the package out as it is installed (``pyproject.toml``'s package-dir)."""
LAYOUT = {"auv_mission/common": "common", "auv_mission/services": "services"}


def _typecheck_tree() -> Path:
    """``.venv/typecheck/auv_mission``: links to each entry of ``auv_mission/`` plus ``common`` and
    ``services`` under their import names. mypy cannot follow setuptools' editable import hook,
    so it checks the package through this tree (made anew each time: new files are seen)."""
    import shutil

    shutil.rmtree(TYPECHECK, ignore_errors=True)
    package = TYPECHECK / "auv_mission"
    package.mkdir(parents=True)
    for entry in (ROOT / "auv_mission").iterdir():
        if entry.name != "__pycache__":
            (package / entry.name).symlink_to(entry)
    for name, folder in LAYOUT.items():
        (TYPECHECK / name).symlink_to(ROOT / folder, target_is_directory=True)
    return package


def _mypy() -> int:
    """mypy over the package (through :func:`_typecheck_tree`), tests, benchmarks and this file;
    paths in its report are shown as the repository's own."""
    _typecheck_tree()
    result = subprocess.run([str(BIN / "mypy")], cwd=ROOT, capture_output=True, text=True)
    prefix = f"{TYPECHECK.relative_to(ROOT)}/"
    report = result.stdout + result.stderr
    for name, folder in LAYOUT.items():
        report = report.replace(prefix + name + "/", folder + "/")
    print(report.replace(prefix, ""), end="")
    return result.returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
