"""What one simulated (or observed) episode leaves behind: the input of the metrics and plots.

The simulator fills an :class:`EpisodeRecord` step by step; the multi-process harness's observer
fills the same record from the gossiped states, so both report metrics computed by the same code.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from agentd.core.types import Footprint

#: σ as one robot holds it for one conflict zone: the robot ids of the conflict set in turn order.
SigmaView = tuple[str, ...]


@dataclass
class EpisodeRecord:
    """Trajectories of N robots sampled every ``dt`` seconds, T+1 samples (initial state included).

    * ``poses[t, i] = (x, y, θ)`` in the map frame (m, m, rad), shape (T+1, N, 3).
    * ``speeds[t, i]`` translational speed |v| (m/s) at sample t, shape (T+1, N).
    * ``goals[i] = (x, y)`` (m), shape (N, 2).
    * ``decide_ms[t, i]`` wall time of robot i's decide() call at step t (ms), shape (T, N); NaN where
      no call was made (e.g. a parked robot or an observer that cannot see it).
    * ``sigma_views[t][i]`` maps conflict-zone name → :data:`SigmaView` for robot i at step t (an
      empty dict when robot i is in no conflict); the whole list is empty for planners without σ.
    * ``walls`` (M, 4) wall segments ``x1, y1, x2, y2`` (m), for robot–wall contacts.
    * ``gap_line`` two points (m) of the bottleneck line and ``gap_width`` z (m), for ``flow_rate``
      (None when the scenario has no gap).
    * ``ended_by``: ``"all_arrived"``, ``"time_limit"`` or ``"deadlock"``.
    * ``overruns``: share (0–1) of control cycles whose work ended after their deadline, filled by
      the real-time daemon harness; None in the simulator (lockstep, no deadlines).
    """

    dt: float
    robot_ids: list[str]
    footprints: list[Footprint]
    goals: np.ndarray
    poses: np.ndarray
    speeds: np.ndarray
    walls: np.ndarray
    time_limit: float
    ended_by: str
    decide_ms: np.ndarray | None = None
    sigma_views: list[list[dict[str, SigmaView]]] = field(default_factory=list)
    gap_line: tuple[tuple[float, float], tuple[float, float]] | None = None
    gap_width: float | None = None
    success_radius: float = 0.5
    max_speeds: np.ndarray | None = None  # (N,) configured max speed per robot (m/s)
    overruns: float | None = None  # share of daemon cycles past their deadline (0–1); None in the sim

    @property
    def n_robots(self) -> int:
        return len(self.robot_ids)

    @property
    def n_steps(self) -> int:
        return self.poses.shape[0] - 1

    @property
    def times(self) -> np.ndarray:
        """Sample times (s), shape (T+1,)."""
        return np.arange(self.poses.shape[0]) * self.dt
