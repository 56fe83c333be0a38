"""World model: vector maps (walls), navigation graphs with the global planner, conflict zones.

Coordinates are metres in the map frame throughout.
"""

from agentd.world.errors import MapError, NoPathError
from agentd.world.mapdata import MapData, list_bundled_maps, load_map
from agentd.world.navgraph import DEFAULT_MAX_CLEARANCE, DEFAULT_MAX_SPEED, NavGraph, load_navgraph
from agentd.world.vectormap import load_vectormap
from agentd.world.zones import (
    ConflictZone,
    cast_rays,
    derive_zones,
    free_width,
    narrow_threshold,
    plot_zones,
)

__all__ = [
    "DEFAULT_MAX_CLEARANCE",
    "DEFAULT_MAX_SPEED",
    "ConflictZone",
    "MapData",
    "MapError",
    "NavGraph",
    "NoPathError",
    "cast_rays",
    "derive_zones",
    "free_width",
    "list_bundled_maps",
    "load_map",
    "load_navgraph",
    "load_vectormap",
    "narrow_threshold",
    "plot_zones",
]
