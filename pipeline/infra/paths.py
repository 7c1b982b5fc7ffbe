"""Where the package and the repository are: one definition for every module that reads a file
shipped beside the code (case files, the reference set, the Foxglove layout, the lock file)."""
from __future__ import annotations

from pathlib import Path

#: ``pipeline/``: the package folder.
PACKAGE = Path(__file__).resolve().parents[1]
#: The repository (or source tree) that holds the package, ``paper_cases/`` and ``artifacts/``.
REPO = PACKAGE.parent
