"""The top level of the bi-level planner: conflict sets, decentralized σ and the speed cap.

``snupi_priority(observation, memory)`` is the priority policy of the planner named ``snupi``
(registered in ``agentd.agent``): for every conflict zone near the robot it finds the conflict
set from observed poses and headings, computes σ with the auction on public valuations, and turns
the robot's own turn into a speed cap with the configured speed policy. It returns the cap (m/s,
``inf`` when the robot is in no conflict with others) and its memory, which also carries the σ
views that the simulator records for ``sigma_agreement``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from agentd.core.types import RobotState
from agentd.priority.conflict import Fleet
from agentd.priority.sigma import conflict_order
from agentd.priority.speed import get_speed_policy

if TYPE_CHECKING:
    from agentd.agent import Memory, Observation


@dataclass(frozen=True)
class PriorityMemory:
    """``last_own``: the robot's state as it published it last cycle (what the others see);
    ``sigma_views``: zone → member ids in turn order, for zones this robot is a member of;
    ``sigma``: zone → this robot's turn (1-based); ``cap``: the last speed cap (m/s);
    ``committed``: zone → the committed robots in turn order (they keep their turns)."""

    last_own: RobotState | None = None
    sigma_views: dict[str, tuple[str, ...]] = field(default_factory=dict)
    sigma: dict[str, int] = field(default_factory=dict)
    cap: float = math.inf
    committed: dict[str, tuple[str, ...]] = field(default_factory=dict)


def _zones_near(obs: Observation, reach: float) -> list[Any]:
    x, y = obs.own.pose.x, obs.own.pose.y
    out = []
    for z in obs.world.zones:
        xmin, ymin, xmax, ymax = z.bbox()
        dx = max(xmin - x, 0.0, x - xmax)
        dy = max(ymin - y, 0.0, y - ymax)
        if math.hypot(dx, dy) <= reach:
            out.append(z)
    return out


def snupi_priority(obs: Observation, memory: Memory) -> tuple[float, PriorityMemory]:
    """Speed cap from this robot's σ in every conflict it is part of (see module docs)."""
    prev = memory.priority if isinstance(memory.priority, PriorityMemory) else PriorityMemory()
    pcfg = obs.spec.config.priority
    own_pub = prev.last_own if prev.last_own is not None else obs.own
    zones = _zones_near(obs, pcfg.detect_dist + 1.0)
    if not zones:
        return math.inf, PriorityMemory(last_own=obs.own)
    fleet = Fleet.of([own_pub, *obs.others])
    policy = get_speed_policy(pcfg.speed_policy)
    tol = math.radians(pcfg.heading_tol_deg)
    cap = math.inf
    views: dict[str, tuple[str, ...]] = {}
    sigma: dict[str, int] = {}
    committed: dict[str, tuple[str, ...]] = {}
    for z in zones:
        conflict = conflict_order(z, fleet, pcfg.detect_dist, tol, prev.committed.get(z.name, ()))
        if conflict is None:
            continue
        committed[z.name] = tuple(fleet.ids[i] for i in conflict.order if conflict.committed[i])
        if 0 not in conflict.order:
            continue
        views[z.name] = tuple(fleet.ids[i] for i in conflict.order)
        sigma[z.name] = conflict.order.index(0) + 1
        if len(conflict.order) >= 2:
            cap = min(cap, policy(conflict, fleet, 0, pcfg.headway_s))
    return cap, PriorityMemory(last_own=obs.own, sigma_views=views, sigma=sigma, cap=cap, committed=committed)
