"""Where an artifact came from: Python, package and solver versions, the git commit and whether the
checkout was dirty, the OS. Recorded in certificates, archives, the manifest and the report."""
from __future__ import annotations

import platform
import subprocess
import sys
from importlib import metadata

from .paths import REPO


PACKAGES = ("numpy", "scipy", "cvxpy", "clarabel", "mcap", "matplotlib", "pandas", "control")


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, encoding="utf-8",
                             errors="replace", timeout=10)
        return out.stdout.strip() if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def provenance() -> dict:
    """Python, package and solver versions, git commit and dirtiness, OS."""
    versions = {}
    for p in PACKAGES:
        try:
            versions[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            versions[p] = None
    status = _git("status", "--porcelain", "--untracked-files=no")
    return {
        "python": sys.version.split()[0],
        "packages": versions,
        "git_commit": _git("rev-parse", "HEAD"),
        "git_dirty": None if status is None else bool(status),
        "os": platform.platform(),
        "machine": platform.machine(),
    }
