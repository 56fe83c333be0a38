"""Where the shared real map files live: ``<repo>/../shared/data/maps`` (CI lays shared/ beside the
clone). ``AGENTD_SHARED`` overrides the shared folder."""

from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("AGENTD_SHARED", REPO.parent / "shared"))
SHARED_MAPS = SHARED / "data" / "maps"
