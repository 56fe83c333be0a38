"""Where the bundled maps and configs live, in a source checkout and in an installed wheel.

In a wheel they are package data under ``agentd.data`` (``maps/`` → ``agentd/data/maps``,
``configs/`` → ``agentd/data/configs``, see pyproject.toml); in a checkout or an editable install
they are the top-level ``maps/`` and ``configs/`` folders.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

_CHECKOUT_ROOT = Path(__file__).resolve().parent.parent


def _data_dir(name: str) -> Path:
    try:
        spec = importlib.util.find_spec(f"agentd.data.{name}")
    except ModuleNotFoundError:  # a source checkout: no agentd.data package
        spec = None
    if spec is not None and spec.submodule_search_locations:
        for loc in spec.submodule_search_locations:
            p = Path(loc)
            if p.is_dir():
                return p
    return _CHECKOUT_ROOT / name


def bundled_map_dir() -> Path:
    """Folder holding one sub-folder per bundled map / scenario."""
    return _data_dir("maps")


def bundled_config_dir() -> Path:
    """Folder holding ``robots/*.yaml`` and ``zenoh/*.json5``."""
    return _data_dir("configs")
