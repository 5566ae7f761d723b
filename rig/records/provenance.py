"""Where a run's numbers come from: the one provenance record every artefact carries.

A run's figures mean something only with what produced them: which version and commit of
the project, which library versions, which plant model (its GUID and the digest of the
FMU file), which scenario and seed, who kept time, and on which machine.
:func:`provenance` builds that record once, when a run starts; the runner keeps it in
``run.json`` and the trace (``trace.parquet``'s schema metadata), ``metrics.json``,
``junit.xml`` and ``report.html`` all copy it from there, so that re-judging a run later
(``hilrig report DIR``) reports the run's own provenance, not the re-judging machine's.

Nothing here may fail a run: a checkout that is not a git repository, a missing ``git``
or a package that is not installed leave the field ``None``.
"""

from __future__ import annotations

import hashlib
import platform
import socket
import subprocess
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

PROJECT = "conveyor-hil"
# The libraries whose behaviour a run's files depend on (the wire protocols, the plant
# model's runner, the numbers and the files), by their distribution names.
PACKAGES = ("pymodbus", "python-can", "canopen", "fmpy", "numpy", "pyarrow", "pydantic")
REPO_ROOT = Path(__file__).resolve().parents[2]
GIT_TIMEOUT_S = 5.0


@dataclass(frozen=True, kw_only=True)
class Provenance:
    """What produced a run. ``commit`` is the checkout's HEAD (None outside a git
    repository), ``commit_dirty`` whether tracked files differed from it; ``fmu_sha256``
    is the digest of the FMU file the plant ran; ``time_mode`` "real" or "virtual";
    ``started_wall_time`` the run's start on the wall clock (ISO 8601 with offset)."""

    project: str = PROJECT
    project_version: str | None
    commit: str | None
    commit_dirty: bool | None
    packages: dict[str, str | None] = field(default_factory=dict)
    python: str
    scenario: str
    scenario_file: str
    seed: int
    time_mode: str
    fmu_guid: str | None
    fmu_sha256: str | None
    hostname: str
    machine: str
    started_wall_time: str

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def provenance(
    *,
    scenario: str,
    scenario_file: Path | str,
    seed: int,
    time_mode: str,
    fmu_path: Path | None,
    fmu_guid: str | None,
    started_wall_time: str,
) -> Provenance:
    """The provenance of a run starting now (reads git, the installed packages and the
    FMU file once)."""
    commit, dirty = git_commit(REPO_ROOT)
    return Provenance(
        project_version=package_version(PROJECT),
        commit=commit,
        commit_dirty=dirty,
        packages={name: package_version(name) for name in PACKAGES},
        python=platform.python_version(),
        scenario=scenario,
        scenario_file=str(scenario_file),
        seed=seed,
        time_mode=time_mode,
        fmu_guid=fmu_guid,
        fmu_sha256=file_sha256(fmu_path) if fmu_path is not None else None,
        hostname=socket.gethostname(),
        machine=f"{platform.machine()} {platform.system()} {platform.release()}",
        started_wall_time=started_wall_time,
    )


def package_version(name: str) -> str | None:
    """The installed version of distribution ``name`` (None when it is not installed)."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def file_sha256(path: Path) -> str | None:
    """The SHA-256 of a file, hex (None when it cannot be read)."""
    digest = hashlib.sha256()
    try:
        with Path(path).open("rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                digest.update(chunk)
    except OSError:
        return None
    return digest.hexdigest()


def git_commit(root: Path) -> tuple[str | None, bool | None]:
    """HEAD of the checkout at ``root`` and whether tracked files differ from it; (None,
    None) when it is not a git checkout or git cannot be run. Only ``root``'s own
    checkout counts: an installed copy inside some other repository has no commit."""
    if not (root / ".git").exists():  # a directory, or a file in a git worktree
        return None, None
    try:
        head = _git(root, "rev-parse", "HEAD")
        if head is None:
            return None, None
        status = _git(root, "status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return None, None
    return head, None if status is None else bool(status)


def _git(root: Path, *args: str) -> str | None:
    done = subprocess.run(
        ["git", "-C", str(root), *args],
        capture_output=True,
        text=True,
        timeout=GIT_TIMEOUT_S,
        check=False,
        stdin=subprocess.DEVNULL,
    )
    return done.stdout.strip() if done.returncode == 0 else None
