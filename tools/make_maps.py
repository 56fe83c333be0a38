#!/usr/bin/env python3
"""Write the bundled maps and scenarios: ``maps/<name>/<name>.{vectormap.txt,navigation.json,scenario.yaml}``.

Run from anywhere: ``python tools/make_maps.py`` (``--out DIR`` writes elsewhere, ``--check`` only
compares with what is on disk and exits 1 if anything differs). The output is committed; this script
is how it was made, so every number below is the source of truth for the bundled geometry.

All coordinates are metres in the map frame (x right, y up), angles in degrees where the key says
``_deg`` and radians otherwise.

Conventions shared by every map:

* The free space of each map is ONE simple polygon (counter-clockwise vertex list); its edges are the
  wall segments of ``<name>.vectormap.txt``. So the rooms are closed (a robot cannot leave) and a
  point-in-polygon test against the wall segments tells free space from wall interior.
* Thick walls are modelled by their faces and their jambs (the doorway's 1 m wall is the polygon's
  indentation), thin walls as 2 cm wide indentations.
* Navigation edges carry ``max_speed`` 2.0 m/s and ``max_clearance`` 1.0 m. Each room holds a *star*:
  a hub node in front of the passage with rays to points spread over the room, so that any free point
  of a room projects onto an edge inside that same room (the rooms are convex) and the path from any
  start to any goal runs hub → passage → hub.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parent.parent
MAX_SPEED = 2.0  # m/s on every nav edge
MAX_CLEARANCE = 1.0  # m on every nav edge

Point = tuple[float, float]


@dataclass
class NavBuilder:
    """Accumulates navigation-graph nodes (deduplicated by position) and undirected edges."""

    nodes: list[Point] = field(default_factory=list)
    edges: list[tuple[int, int]] = field(default_factory=list)

    def node(self, p: Point) -> int:
        """Id of the node at ``p`` (m), created when new."""
        q = (round(float(p[0]), 6), round(float(p[1]), 6))
        if q in self.nodes:
            return self.nodes.index(q)
        self.nodes.append(q)
        return len(self.nodes) - 1

    def chain(self, *points: Point) -> None:
        """Edges between consecutive points."""
        ids = [self.node(p) for p in points]
        for a, b in itertools.pairwise(ids):
            key = (min(a, b), max(a, b))
            if a != b and key not in {(min(u, v), max(u, v)) for u, v in self.edges}:
                self.edges.append((a, b))

    def star(self, hub: Point, targets: list[Point]) -> None:
        """A ray (one edge) from ``hub`` to each target."""
        for t in targets:
            self.chain(hub, t)

    def to_json(self) -> dict[str, Any]:
        return {
            "nodes": [{"id": i, "loc": {"x": x, "y": y}} for i, (x, y) in enumerate(self.nodes)],
            "edges": [
                {
                    "s0_id": a,
                    "s1_id": b,
                    "max_speed": MAX_SPEED,
                    "max_clearance": MAX_CLEARANCE,
                    "has_door": False,
                    "has_stairs": False,
                    "has_elevator": False,
                    "has_automated_door": False,
                }
                for a, b in self.edges
            ],
        }


@dataclass
class MapSpec:
    """One bundled map + scenario: the free-space polygon, the nav graph and the scenario keys."""

    name: str
    comment: str
    outline: list[Point]
    nav: NavBuilder
    scenario: dict[str, Any]


def rect(xmin: float, ymin: float, xmax: float, ymax: float) -> list[float]:
    return [xmin, ymin, xmax, ymax]


def square_zone(name: str, half: float, kind: str = "passage") -> dict[str, Any]:
    """A conflict zone: the axis-aligned square [−half, half]² (m)."""
    return rect_zone(name, -half, -half, half, half, kind)


def rect_zone(
    name: str, xmin: float, ymin: float, xmax: float, ymax: float, kind: str = "passage"
) -> dict[str, Any]:
    """A conflict zone: the axis-aligned rectangle (m), ``passage`` or ``junction``."""
    poly = [[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]]
    return {"name": name, "polygon": poly, "kind": kind}


def mirror_x(points: list[Point]) -> list[Point]:
    return [(-x, y) for x, y in points]


def rot90(p: Point, k: int) -> Point:
    """``p`` rotated by k·90° counter-clockwise about the origin."""
    x, y = p
    for _ in range(k % 4):
        x, y = -y, x
    return (round(x, 6) + 0.0, round(y, 6) + 0.0)


# ---------------------------------------------------------------------------------------------- doorway
def doorway_outline() -> list[Point]:
    """Room x∈[−10,10], y∈[−6,6]; wall x∈[−0.5,0.5] with a gap at y∈[−0.5,0.5] (SocialGym door)."""
    return [
        (-10.0, -6.0), (-0.5, -6.0), (-0.5, -0.5), (0.5, -0.5), (0.5, -6.0), (10.0, -6.0),
        (10.0, 6.0), (0.5, 6.0), (0.5, 0.5), (-0.5, 0.5), (-0.5, 6.0), (-10.0, 6.0),
    ]  # fmt: skip


def doorway_nav() -> NavBuilder:
    """Spine y=0 through the gap between hubs (∓2, 0); a star of rays from each hub over its room."""
    nav = NavBuilder()
    hub_l, hub_r = (-2.0, 0.0), (2.0, 0.0)
    nav.chain(hub_l, hub_r)
    left: list[Point] = [(-9.4, y) for y in (-5.4, -2.7, 0.0, 2.7, 5.4)]
    left += [(x, s * 5.4) for x in (-6.8, -4.2, -1.1) for s in (-1.0, 1.0)]
    nav.star(hub_l, left)
    nav.star(hub_r, mirror_x(left))
    return nav


def doorway_scenario() -> dict[str, Any]:
    left_starts = rect(-7.5, -5.0, -2.5, 5.0)
    right_goals = rect(2.5, -5.0, 7.5, 5.0)
    return {
        "description": "SocialGym doorway: robots on the left pass a 1 m gap in a 1 m thick wall to goals "
        "spread over the right room.",
        "zones": [rect_zone("door", -2.0, -1.0, 2.0, 1.0)],
        "gap": {"width": 1.0, "line": [[0.0, -0.5], [0.0, 0.5]]},
        "kinds": ["jackal", "spot", "f110"],
        "defaults": {"kind": "jackal", "robots": 4, "time_limit": 75.0, "success_radius": 0.5},
        "groups": [
            {
                "name": "left-to-right",
                "start": {"rect": left_starts},
                "goal": {"rect": right_goals},
                "heading": "zone",
            }
        ],
    }


def doorway_swap_scenario() -> dict[str, Any]:
    left = rect(-7.5, -5.0, -2.5, 5.0)
    right = rect(2.5, -5.0, 7.5, 5.0)
    return {
        "description": "The doorway room with robots on both sides, each bound for the other side "
        "(robots alternate between the two groups).",
        "zones": [rect_zone("door", -2.0, -1.0, 2.0, 1.0)],
        "gap": {"width": 1.0, "line": [[0.0, -0.5], [0.0, 0.5]]},
        "kinds": ["jackal", "spot", "f110"],
        "defaults": {"kind": "jackal", "robots": 4, "time_limit": 75.0, "success_radius": 0.5},
        "goals_clear_of_starts": True,
        "groups": [
            {"name": "left-to-right", "start": {"rect": left}, "goal": {"rect": right}, "heading": "zone"},
            {"name": "right-to-left", "start": {"rect": right}, "goal": {"rect": left}, "heading": "zone"},
        ],
    }


# ---------------------------------------------------------------------------------------- intersection
def plus_outline(half_width: float, reach: float) -> list[Point]:
    """A plus of corridors ``2·half_width`` wide reaching ``±reach`` along both axes, capped ends."""
    w, r = half_width, reach
    return [
        (-w, -r), (w, -r), (w, -w), (r, -w), (r, w), (w, w),
        (w, r), (-w, r), (-w, w), (-r, w), (-r, -w), (-w, -w),
    ]  # fmt: skip


def plus_nav(half_width: float, arm_points: list[float], chamfer: bool) -> NavBuilder:
    """Centre node, one spine per arm (centre → mouth → ``arm_points`` along the arm's axis), and with
    ``chamfer`` diagonal edges between neighbouring mouths (shorter turns for cars)."""
    nav = NavBuilder()
    centre = (0.0, 0.0)
    mouths = [rot90((0.0, -half_width), k) for k in range(4)]  # bottom, right, top, left
    for k in range(4):
        nav.chain(centre, mouths[k], *(rot90((0.0, -d), k) for d in arm_points))
    if chamfer:
        for k in range(4):
            nav.chain(mouths[k], mouths[(k + 1) % 4])
    return nav


def intersection_scenario() -> dict[str, Any]:
    return {
        "description": "SocialGym intersection: a plus of 4 m wide corridors 16 m across; two flows, "
        "bottom → top and left → right, cross in the central 4 × 4 m square.",
        "zones": [square_zone("junction", 2.0, "junction")],
        "narrowest_passage": 4.0,
        "kinds": ["jackal", "spot", "f110"],
        "defaults": {"kind": "jackal", "robots": 4, "time_limit": 75.0, "success_radius": 0.5},
        "groups": [
            {
                "name": "bottom-to-top",
                "start": {"rect": rect(-1.5, -7.5, 1.5, -4.0)},
                "goal": {"rect": rect(-1.5, 4.0, 1.5, 7.5)},
                "heading": "zone",
            },
            {
                "name": "left-to-right",
                "start": {"rect": rect(-7.5, -1.5, -4.0, 1.5)},
                "goal": {"rect": rect(4.0, -1.5, 7.5, 1.5)},
                "heading": "zone",
            },
        ],
    }


def intersection_4way_scenario() -> dict[str, Any]:
    ends = {
        "bottom": rect(-1.5, -7.5, 1.5, -4.0),
        "left": rect(-7.5, -1.5, -4.0, 1.5),
        "top": rect(-1.5, 4.0, 1.5, 7.5),
        "right": rect(4.0, -1.5, 7.5, 1.5),
    }
    return {
        "description": "The SocialGym intersection with robots on every arm, each bound for the end of a "
        "random other arm.",
        "zones": [square_zone("junction", 2.0, "junction")],
        "narrowest_passage": 4.0,
        "kinds": ["jackal", "spot", "f110"],
        "defaults": {"kind": "jackal", "robots": 4, "time_limit": 75.0, "success_radius": 0.5},
        "goals_clear_of_starts": True,
        "groups": [
            {
                "name": arm,
                "start": {"rect": r},
                "goal": {"rect": r},
                "goal_choice": "other-group",
                "heading": "zone",
            }
            for arm, r in ends.items()
        ],
    }


# ---------------------------------------------------------------------------------------- doorway-lab
LAB_WALL = 0.01  # m: half thickness of the lab's thin wall (2 cm)
LAB_GAP = 0.25  # m: half width of the lab gap (0.5 m)
LAB_GOALS: list[Point] = [(1.2, -0.85), (1.2, 0.0), (1.2, 0.85)]


def doorway_lab_outline() -> list[Point]:
    """Room x∈[−2.2,1.8], y∈[−1.5,1.5]; a 2 cm wall at x=0 with a 0.5 m gap at y∈[−0.25,0.25]."""
    t, g = LAB_WALL, LAB_GAP
    return [
        (-2.2, -1.5), (-t, -1.5), (-t, -g), (t, -g), (t, -1.5), (1.8, -1.5),
        (1.8, 1.5), (t, 1.5), (t, g), (-t, g), (-t, 1.5), (-2.2, 1.5),
    ]  # fmt: skip


def doorway_lab_nav() -> NavBuilder:
    """Spine y=0 between hubs (−0.5, 0) and (0.35, 0) through the gap; rays from the left hub to points
    on the start arc (1.8 m from the gap centre) and the room's corners, from the right hub to the goals.
    The right hub sits close to the wall so the rays to the outer goals pass 0.60 m from the middle goal
    (an f110 parked there needs 0.57 m: its disc 0.37 m + half the passing car's envelope 0.20 m)."""
    nav = NavBuilder()
    hub_l, hub_r = (-0.5, 0.0), (0.35, 0.0)
    nav.chain(hub_l, hub_r)
    arc = [
        (round(1.8 * math.cos(math.radians(a)), 4), round(1.8 * math.sin(math.radians(a)), 4))
        for a in (142.0, 161.0, 180.0, 199.0, 218.0)
    ]
    nav.star(hub_l, [*arc, (-1.95, 1.2), (-1.95, -1.2), (-0.35, 1.2), (-0.35, -1.2)])
    nav.chain(hub_r, LAB_GOALS[1], (1.55, 0.0))
    nav.star(hub_r, [LAB_GOALS[0], LAB_GOALS[2], (1.55, 1.2), (1.55, -1.2), (0.35, 1.2), (0.35, -1.2)])
    return nav


def doorway_lab_scenario() -> dict[str, Any]:
    return {
        "description": "The paper's lab doorway for F1/10 cars: a thin wall with a 0.5 m gap; the cars start "
        "on an arc 1.8 m from the gap, facing it, and park at x = 1.2 m behind it.",
        "zones": [square_zone("door", 0.8)],
        "gap": {"width": 2 * LAB_GAP, "line": [[0.0, -LAB_GAP], [0.0, LAB_GAP]]},
        "kinds": ["f110"],
        "defaults": {"kind": "f110", "robots": 3, "time_limit": 75.0, "success_radius": 0.5},
        "groups": [
            {
                "name": "through-the-gap",
                # 1.8 m from the gap centre; the wall clearance trims the ends (|y| ≤ 1.13 m for f110)
                "start": {"arc": {"center": [0.0, 0.0], "radius": 1.8, "from_deg": 140.0, "to_deg": 220.0}},
                "goal": {"points": [list(p) for p in LAB_GOALS]},
                "heading": "gap",
            }
        ],
    }


# ----------------------------------------------------------------------------------- intersection-lab
LAB_ARM = 0.8  # m: half width of the lab intersection's arms (1.6 m)
LAB_REACH = 3.8  # m: arm end from the centre (1.6 m square + 3 m arms)
LAB_START = (0.35, -2.5)  # m: bottom arm's start, right-hand lane, 2.52 m from the centre
LAB_ARRIVAL = (-0.35, -3.35)  # m: bottom arm's goal, the other lane at the arm's end


def intersection_lab_scenario() -> dict[str, Any]:
    arms = ["bottom", "right", "top", "left"]
    groups = []
    for k, arm in enumerate(arms):
        sx, sy = rot90(LAB_START, k)
        gx, gy = rot90(LAB_ARRIVAL, k)
        heading = round((math.pi / 2, math.pi, -math.pi / 2, 0.0)[k], 6)  # facing the centre
        groups.append(
            {
                "name": arm,
                "start": {"points": [[sx, sy, heading]]},
                "goal": {"points": [[gx, gy]]},
                "goal_choice": "other-group",
            }
        )
    return {
        "description": "The paper's lab intersection: four 1.6 m wide arms 3 m long around a 1.6 m square; "
        "one robot per arm 2.5 m from the centre facing it (in the right-hand lane), each bound for the end "
        "of a random other arm (parked in the other lane, so an arriving robot can pass a waiting one).",
        "zones": [square_zone("junction", 1.0, "junction")],
        "narrowest_passage": 2 * LAB_ARM,
        "kinds": ["f110", "jackal"],
        "defaults": {"kind": "f110", "robots": 4, "time_limit": 75.0, "success_radius": 0.5},
        "groups": groups,
    }


# -------------------------------------------------------------------------------------------- hallway
def hallway_outline() -> list[Point]:
    """Rooms x∈[−8,−5] and [5,8], y∈[−1.5,1.5], joined by a corridor x∈[−5,5], y∈[−0.5,0.5]."""
    return [
        (-8.0, -1.5), (-5.0, -1.5), (-5.0, -0.5), (5.0, -0.5), (5.0, -1.5), (8.0, -1.5),
        (8.0, 1.5), (5.0, 1.5), (5.0, 0.5), (-5.0, 0.5), (-5.0, 1.5), (-8.0, 1.5),
    ]  # fmt: skip


def hallway_nav() -> NavBuilder:
    """Spine y=0 from room to room through the corridor (to x = ∓7.5 at the back walls); hubs (∓5.8, 0)
    with rays over the front of each room; the back corners hang off the spine's ends (x = ∓7.5, y = ±1),
    so the way to a back corner runs down the middle of the room, clear of robots parked in front of it."""
    nav = NavBuilder()
    hub_l, hub_r = (-5.8, 0.0), (5.8, 0.0)
    nav.chain((-7.5, 0.0), hub_l, (-5.0, 0.0), (5.0, 0.0), hub_r, (7.5, 0.0))
    room: list[Point] = [(-6.6, -1.0), (-6.6, 1.0), (-5.5, -1.0), (-5.5, 1.0)]
    nav.star(hub_l, room)
    nav.star(hub_r, mirror_x(room))
    for end in ((-7.5, 0.0), (7.5, 0.0)):
        nav.star(end, [(end[0], -1.0), (end[0], 1.0)])
    return nav


def hallway_scenario() -> dict[str, Any]:
    left_room, right_room = rect(-8.0, -1.5, -5.0, 1.5), rect(5.0, -1.5, 8.0, 1.5)
    left_back, right_back = rect(-8.0, -1.5, -6.2, 1.5), rect(6.2, -1.5, 8.0, 1.5)
    return {
        "description": "Two 3 × 3 m rooms joined by a 10 m corridor 1.0 m wide (one Jackal at a time); two "
        "opposing streams; the whole corridor is the conflict zone. Goals lie in the back of the rooms, "
        "clear of the corridor mouth.",
        "zones": [rect_zone("corridor", -5.0, -0.5, 5.0, 0.5)],
        "gap": {"width": 1.0, "line": [[0.0, -0.5], [0.0, 0.5]]},
        "narrowest_passage": 1.0,
        "kinds": ["jackal", "f110", "spot"],
        "defaults": {"kind": "jackal", "robots": 4, "time_limit": 75.0, "success_radius": 0.5},
        "goals_clear_of_starts": True,
        "groups": [
            {
                "name": "left-to-right",
                "start": {"rect": left_room},
                "goal": {"rect": right_back},
                "heading": "zone",
            },
            {
                "name": "right-to-left",
                "start": {"rect": right_room},
                "goal": {"rect": left_back},
                "heading": "zone",
            },
        ],
    }


# ------------------------------------------------------------------------------------------- writing
def all_maps() -> list[MapSpec]:
    doorway_c = "SocialGym doorway (see shared/reference/graph_navigation.md §3.1)"
    return [
        MapSpec("doorway", doorway_c, doorway_outline(), doorway_nav(), doorway_scenario()),
        MapSpec(
            "doorway-swap", doorway_c + ", two-way", doorway_outline(), doorway_nav(), doorway_swap_scenario()
        ),
        MapSpec(
            "intersection",
            "SocialGym intersection, 4 m corridors",
            plus_outline(2.0, 8.0),
            plus_nav(2.0, [5.0, 7.5], chamfer=False),
            intersection_scenario(),
        ),
        MapSpec(
            "intersection-4way",
            "SocialGym intersection, robots on all four arms",
            plus_outline(2.0, 8.0),
            plus_nav(2.0, [5.0, 7.5], chamfer=False),
            intersection_4way_scenario(),
        ),
        MapSpec(
            "doorway-lab",
            "the paper's lab doorway",
            doorway_lab_outline(),
            doorway_lab_nav(),
            doorway_lab_scenario(),
        ),
        MapSpec(
            "intersection-lab",
            "the paper's lab intersection",
            plus_outline(LAB_ARM, LAB_REACH),
            plus_nav(LAB_ARM, [2.5, 3.4], chamfer=True),
            intersection_lab_scenario(),
        ),
        MapSpec(
            "hallway", "two rooms and a 1 m corridor", hallway_outline(), hallway_nav(), hallway_scenario()
        ),
    ]


def _num(v: float) -> str:
    return f"{v:.6g}"


def vectormap_text(outline: list[Point]) -> str:
    """One wall segment a line, ``x1, y1, x2, y2`` (m): the closed outline's edges."""
    lines = []
    for (x1, y1), (x2, y2) in zip(outline, outline[1:] + outline[:1], strict=True):
        lines.append(f"{_num(x1)}, {_num(y1)}, {_num(x2)}, {_num(y2)}")
    return "\n".join(lines) + "\n"


def navigation_text(nav: NavBuilder) -> str:
    """navigation.json V2, one node or edge a line."""
    data = nav.to_json()
    nodes = ",\n".join("    " + json.dumps(n) for n in data["nodes"])
    edges = ",\n".join("    " + json.dumps(e) for e in data["edges"])
    return '{\n  "nodes": [\n' + nodes + '\n  ],\n  "edges": [\n' + edges + "\n  ]\n}\n"


def scenario_text(spec: MapSpec) -> str:
    header = (
        f"# {spec.name}: {spec.comment}.\n"
        "# Written by tools/make_maps.py (edit the script, not this file). Format: maps/README.md.\n"
        "# Units: metres and seconds in the map frame; headings in radians, arc angles in degrees.\n"
    )
    body = yaml.safe_dump(
        spec.scenario, sort_keys=False, default_flow_style=None, width=110, allow_unicode=True
    )
    return header + body


def render(spec: MapSpec) -> dict[str, str]:
    """File name → content for one map folder."""
    return {
        f"{spec.name}.vectormap.txt": vectormap_text(spec.outline),
        f"{spec.name}.navigation.json": navigation_text(spec.nav),
        f"{spec.name}.scenario.yaml": scenario_text(spec),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "maps", help="maps folder (default: the repo's maps/)")
    ap.add_argument("--check", action="store_true", help="only compare with the files on disk")
    args = ap.parse_args(argv)
    stale = []
    for spec in all_maps():
        folder = args.out / spec.name
        for fname, text in render(spec).items():
            path = folder / fname
            if args.check:
                if not path.is_file() or path.read_text() != text:
                    stale.append(str(path))
                continue
            folder.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
    if args.check:
        for s in stale:
            print(f"out of date: {s}", file=sys.stderr)
        return 1 if stale else 0
    print(f"wrote {len(all_maps())} maps to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
