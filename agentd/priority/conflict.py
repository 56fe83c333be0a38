"""Conflict detection from observations only: who is in each conflict set C_φ.

A robot (self included) belongs to the conflict set of zone φ when, judged from its observed
**pose and heading** (never its speed, so a robot waiting at v = 0 stays in):

* its base link is inside the zone polygon, or
* it is outside, within ``detect_dist`` metres of the zone, and heading toward it: the angle
  between its heading and the direction to the nearest point of the zone is at most
  ``heading_tol``.

A robot that leaves the zone heading away is out, so everyone behind it moves up. The rule uses
nothing private: every robot evaluates it on the same observed states, so they agree on C.

**Hysteresis** (observations are noisy and late, and every observer sees its own noisy copy): a
robot that was a member last cycle stays one while it is within ``EXIT_INSIDE`` of the zone
whatever its heading, or within ``detect_dist + EXIT_DIST`` heading within
``heading_tol + EXIT_HEADING`` of it. Only a clear exit (leaving the zone heading away, turning
well away, backing well off) removes it, so a robot waiting at v = 0 near a boundary does not
flicker in and out of C.

**Common reference time** (:meth:`Fleet.at`): observations arrive with different ages (latency,
dropped messages), so before judging membership and order every robot brings every state to the
same time ``t_ref`` by constant-twist extrapolation from its stamp. Observers that received
different-age copies of the same robot then rank nearly identical states.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from agentd.core.geometry import advance_pose, wrap_angle
from agentd.core.types import RobotState

#: Membership hysteresis (see the module docs): a member stays in within this distance (m) of the
#: zone whatever its heading ...
EXIT_INSIDE = 0.1
#: ... or within detect_dist plus this (m) ...
EXIT_DIST = 0.25
#: ... heading within heading_tol plus this (rad) of the zone.
EXIT_HEADING = math.radians(10.0)
#: Gain of the observation filter (:func:`smooth`): the weight of a new position/heading
#: measurement against the estimate carried forward along the observed twist ...
SMOOTH_GAIN = 0.05
#: ... while the measurements scatter by at most this much (m, rms; see SCATTER_GAIN): beyond, the
#: gain falls in proportion to the scatter, down to SMOOTH_GAIN_MIN (see :func:`smooth`) ...
SMOOTH_SCATTER_M = 0.004
SMOOTH_GAIN_MIN = 0.01
#: ... the scatter being a running mean, with this gain, of the squared differences between each
#: measured position and the one before it carried forward along the twists (estimate-free: what
#: the measurement noise adds, not how far the estimate lags).
SCATTER_GAIN = 0.05
#: A robot whose own states scatter less than this fraction of its peers' (the others see it
#: through their own noise, not as it published itself) filters itself with its peers' gain.
OWN_CLEAN = 0.25
#: A measurement this far (m, rad) from the track's prediction restarts the track.
SMOOTH_RESET_M = 0.3
SMOOTH_RESET_RAD = 0.5
#: Gain of the forward-acceleration filter, and the largest acceleration believed (m/s²).
ACCEL_GAIN = 0.3
ACCEL_MAX = 8.0
#: A track not updated for this long (s) is restarted from the next observation.
TRACK_TIMEOUT_S = 1.0
#: Observations older than this (s) at the reference time are taken as they are, not extrapolated
#: (a robot not heard from for that long is better left where it was last seen).
MAX_PREDICT_S = 0.5
#: A robot observed backing up faster than this (m/s) is reversing (it gives up a commitment, see
#: ``agentd.priority.sigma``); well above the speed noise, so a standing robot never reads as one,
#: and off the speeds an accelerating robot steps through (multiples of 0.025–0.15 m/s per cycle),
#: where the last bit of a float decides which side of the threshold it is on.
REVERSE_SPEED = 0.12


@dataclass(frozen=True, slots=True)
class Fleet:
    """Observed states of the robots a robot reasons about, as arrays (map frame, SI units)."""

    ids: tuple[str, ...]
    xy: np.ndarray  # (m, 2)
    heading: np.ndarray  # (m,)
    speed: np.ndarray  # (m,) forward speed, m/s
    max_speed: np.ndarray  # (m,)
    length: np.ndarray  # (m,) footprint length, m
    reversing: np.ndarray  # (m,) bool: backing up faster than REVERSE_SPEED

    @classmethod
    def of(cls, states: list[RobotState]) -> Fleet:
        return cls(
            tuple(s.robot_id for s in states),
            np.array([(s.pose.x, s.pose.y) for s in states], dtype=float).reshape(-1, 2),
            np.array([s.pose.theta for s in states], dtype=float),
            np.array([max(s.twist.vx, 0.0) for s in states], dtype=float),
            np.array([s.max_speed for s in states], dtype=float),
            np.array([s.footprint.length for s in states], dtype=float),
            np.array([s.twist.vx < -REVERSE_SPEED for s in states], dtype=bool),
        )

    @classmethod
    def at(
        cls,
        states: list[RobotState],
        t_ref: float,
        max_age: float = MAX_PREDICT_S,
        accel: list[float] | None = None,
    ) -> Fleet:
        """The fleet of ``states`` brought to time ``t_ref`` (s): each state not older than
        ``max_age`` and not marked stale is extrapolated from its ``stamp`` along its observed twist
        (midpoint heading) with the forward acceleration ``accel`` (m/s², per state; default 0);
        others are taken as they are."""
        xy: list[tuple[float, float]] = []
        heading: list[float] = []
        speed: list[float] = []
        reversing: list[bool] = []
        for k, st in enumerate(states):
            age = t_ref - st.stamp
            p, tw = st.pose, st.twist
            if st.stale or not (0.0 < age <= max_age):
                xy.append((p.x, p.y))
                heading.append(p.theta)
                speed.append(max(tw.vx, 0.0))
                reversing.append(tw.vx < -REVERSE_SPEED)
                continue
            a = accel[k] if accel is not None else 0.0
            v_end = tw.vx + a * age
            if tw.vx * v_end < 0.0:  # braking to a stop: it stays stopped
                v_end = 0.0
            x, y, th = advance_pose(p.x, p.y, p.theta, 0.5 * (tw.vx + v_end), tw.vy, tw.omega, age)
            xy.append((x, y))
            heading.append(th)
            speed.append(max(v_end, 0.0))
            reversing.append(v_end < -REVERSE_SPEED)
        return cls(
            tuple(s.robot_id for s in states),
            np.array(xy, dtype=float).reshape(-1, 2),
            np.array(heading, dtype=float),
            np.array(speed, dtype=float),
            np.array([s.max_speed for s in states], dtype=float),
            np.array([s.footprint.length for s in states], dtype=float),
            np.array(reversing, dtype=bool),
        )


@dataclass(frozen=True, slots=True)
class ZoneView:
    """Per-robot geometry relative to one zone: inside flags, distance to the zone (0 inside),
    and membership."""

    inside: np.ndarray  # (m,) bool
    distance: np.ndarray  # (m,) m, 0 when inside
    member: np.ndarray  # (m,) bool


class Track(NamedTuple):
    """One robot's filtered track (map frame, SI units)."""

    stamp: float  # s, of the last observation
    x: float  # m, the estimated pose at the stamp
    y: float
    theta: float  # rad
    vx: float  # m/s, the twist observed at the stamp
    vy: float
    omega: float  # rad/s
    n: int  # how many observations the track has taken
    ax: float  # m/s², the filtered forward acceleration (to extrapolate to the reference time)
    scatter: float  # m², the measurements' scatter (see SCATTER_GAIN)
    mx: float  # m, the last measured pose
    my: float
    mtheta: float  # rad


def _noise_gain(scatter: float, gain: float) -> float:
    """The filter gain for measurements of this scatter (m², see ``SCATTER_GAIN``)."""
    if scatter <= SMOOTH_SCATTER_M**2:
        return gain
    return max(SMOOTH_GAIN_MIN, gain * SMOOTH_SCATTER_M / math.sqrt(scatter))


def smooth(
    tracks: dict[str, Track], states: list[RobotState], gain: float = SMOOTH_GAIN, own: str | None = None
) -> tuple[dict[str, Track], list[RobotState]]:
    """Filter noisy observed poses over time: a complementary filter per robot.

    The estimate is carried from the previous observation's stamp to the new one along the mean of
    the two observed twists (trapezoidal: exact for constant acceleration), then moved toward the
    observed pose by the gain max(g, 1/n) after n observations (a running mean at first).
    Independent position noise shrinks by about √(g / (2 − g)); a motion that the twists
    explain is followed without lag. The gain adapts to how noisy the measurements are, as a
    steady-state Kalman gain does (∝ 1/σ of the measurement noise): g is ``gain`` while each
    measurement lies within ``SMOOTH_SCATTER_M`` rms of the last one carried forward along the
    twists, and falls in proportion beyond, to ``SMOOTH_GAIN_MIN``. Exact observations (only the
    one-step model error, about a millimetre at most) are filtered as with a fixed ``gain``; 2 cm
    noise gets the minimum, 5 times less noise than the fixed gain lets through. The noise left
    decides how often observers rank two robots of nearly equal valuations differently (doorway,
    10 robots, trials 0-9 under 2 cm noise: σ agreement 0.961 with the fixed gain, 0.983 with
    0.01). The robot ``own`` (the one filtering) filters its own state like any other, unless its
    own states scatter far less than its peers' (``OWN_CLEAN``: it measures itself exactly, and
    the others see it through their own noise): then with the median gain of its tracks of the
    others, the gain the others filter it with, so that the same lag puts it where they see it
    (with its exact-measurement gain instead: agreement 0.968 in the run above). When the others
    receive its states as it published them (gossip: its localization's noise is in them for
    everyone), its own scatter is theirs, and so is its gain. A jump
    the twists do not explain (more than ``SMOOTH_RESET_M`` or ``SMOOTH_RESET_RAD``) restarts the
    track. A repeated observation (same stamp: a dropped message) leaves the track as it is. Every
    robot runs the same filter on what it receives (and on its own published state), so under
    exact sensing all hold the same estimates.
    Returns the new tracks (only of ``states``) and the states with their filtered poses.
    """
    new: dict[str, Track] = {}
    out: list[RobotState] = []
    peers = [tr for rid, tr in tracks.items() if rid != own and tr.n > 1]
    own_gain = float(np.median([_noise_gain(tr.scatter, gain) for tr in peers])) if peers else None
    peer_scatter = float(np.median([tr.scatter for tr in peers])) if peers else 0.0
    for st in states:
        p, tw = st.pose, st.twist
        tr = tracks.get(st.robot_id)
        est: Track | None = None
        if tr is not None and not st.stale and 0.0 <= st.stamp - tr.stamp <= TRACK_TIMEOUT_S:
            if st.stamp == tr.stamp:
                est = tr
            else:
                dt = st.stamp - tr.stamp
                vx, vy, w = 0.5 * (tr.vx + tw.vx), 0.5 * (tr.vy + tw.vy), 0.5 * (tr.omega + tw.omega)
                x, y, th = advance_pose(tr.x, tr.y, tr.theta, vx, vy, w, dt)
                ex, ey = p.x - x, p.y - y
                eth = wrap_angle(p.theta - th)
                e2 = ex * ex + ey * ey
                if e2 <= SMOOTH_RESET_M**2 and abs(eth) <= SMOOTH_RESET_RAD:
                    n = min(tr.n + 1, 1_000_000)
                    mx, my, _ = advance_pose(tr.mx, tr.my, tr.mtheta, vx, vy, w, dt)
                    d2 = (p.x - mx) ** 2 + (p.y - my) ** 2
                    scatter = tr.scatter + max(SCATTER_GAIN, 1.0 / (n - 1)) * (d2 - tr.scatter)
                    if st.robot_id == own and own_gain is not None and scatter < OWN_CLEAN * peer_scatter:
                        g = max(own_gain, 1.0 / n)
                    else:
                        g = max(_noise_gain(scatter, gain), 1.0 / n)
                    a_obs = min(max((tw.vx - tr.vx) / dt, -ACCEL_MAX), ACCEL_MAX)
                    ax = tr.ax + ACCEL_GAIN * (a_obs - tr.ax)
                    est = Track(
                        st.stamp, x + g * ex, y + g * ey, th + g * eth, tw.vx, tw.vy, tw.omega,
                        n, ax, scatter, p.x, p.y, p.theta,
                    )
        if est is None:
            est = Track(st.stamp, p.x, p.y, p.theta, tw.vx, tw.vy, tw.omega, 1, 0.0, 0.0, p.x, p.y, p.theta)
        new[st.robot_id] = est
        same = est.x == p.x and est.y == p.y and est.theta == p.theta
        if not same:
            pose = type(p)(est.x, est.y, est.theta)
            st = RobotState(st.robot_id, pose, tw, st.footprint, st.max_speed, st.stamp, st.stale)
        out.append(st)
    return new, out


@lru_cache(maxsize=1024)
def _edges(zone) -> tuple[np.ndarray, ...]:
    """Polygon edges of a zone, computed once: start x, y (P,), edge vector x, y (P,), |e|² (P,)
    and the end y (P,)."""
    a = np.asarray(zone.polygon, dtype=float)
    e = np.roll(a, -1, axis=0) - a
    len2 = np.maximum(np.einsum("pk,pk->p", e, e), 1e-18)
    ax, ay, ex, ey = (np.ascontiguousarray(v) for v in (a[:, 0], a[:, 1], e[:, 0], e[:, 1]))
    return ax, ay, ex, ey, len2, ay + ey


def _inside_and_nearest(zone, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point-in-polygon (boundary inclusive), nearest boundary point and distance, for (m, 2) points."""
    ax, ay, ex, ey, len2, by = _edges(zone)
    px, py = xy[:, 0:1], xy[:, 1:2]
    t = np.minimum(np.maximum(((px - ax) * ex + (py - ay) * ey) / len2, 0.0), 1.0)
    qx = ax + t * ex
    qy = ay + t * ey
    d = np.hypot(qx - px, qy - py)
    k = np.argmin(d, axis=1)
    rows = np.arange(len(xy))
    # even-odd rule on a horizontal ray
    straddle = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = ax + (py - ay) * ex / ey
    dk = d[rows, k]
    inside = (np.count_nonzero(straddle & (px < x_cross), axis=1) % 2 == 1) | (dk <= 1e-9)
    return inside, np.column_stack((qx[rows, k], qy[rows, k])), dk


def zone_edges(zone) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The zone polygon's edges: start points (P, 2), edge vectors (P, 2) and |e|² (P,), m."""
    ax, ay, ex, ey, len2, _ = _edges(zone)
    return np.column_stack((ax, ay)), np.column_stack((ex, ey)), len2


def inside_zone(zone, xy: np.ndarray) -> np.ndarray:
    """(k,) bool: which of the points ``xy`` (k, 2) lie in the zone polygon (boundary inclusive)."""
    if len(xy) == 0:
        return np.zeros(0, dtype=bool)
    return _inside_and_nearest(zone, np.asarray(xy, dtype=float).reshape(-1, 2))[0]


def zone_view(
    zone, fleet: Fleet, detect_dist: float, heading_tol: float, was_member: np.ndarray | None = None
) -> ZoneView:
    """Membership of every robot of ``fleet`` in the conflict set of ``zone`` (a ConflictZone).

    ``was_member`` (m,) bool: who was a member last cycle, for the exit hysteresis (module docs)."""
    if len(fleet.ids) == 0:
        empty = np.zeros(0, dtype=bool)
        return ZoneView(empty, np.zeros(0), empty)
    inside, near, dist = _inside_and_nearest(zone, fleet.xy)
    dist = np.where(inside, 0.0, dist)
    to_zone = np.arctan2(near[:, 1] - fleet.xy[:, 1], near[:, 0] - fleet.xy[:, 0])
    off = np.abs(np.arctan2(np.sin(to_zone - fleet.heading), np.cos(to_zone - fleet.heading)))
    approaching = (~inside) & (dist <= detect_dist) & (off <= heading_tol)
    member = inside | approaching
    if was_member is not None and was_member.any():
        near_facing = (dist <= detect_dist + EXIT_DIST) & (off <= heading_tol + EXIT_HEADING)
        stays = (dist <= EXIT_INSIDE) | near_facing
        member |= was_member & stays
    return ZoneView(inside, dist, member)


def distance_to_zone(zone, xy: np.ndarray) -> np.ndarray:
    """(k,) distance (m) from each of the points ``xy`` (k, 2) to the zone polygon, 0 inside it."""
    if len(xy) == 0:
        return np.zeros(0)
    inside, _, dist = _inside_and_nearest(zone, np.asarray(xy, dtype=float).reshape(-1, 2))
    return np.where(inside, 0.0, dist)


def progress_to_point(fleet: Fleet, point: np.ndarray, may_pass: np.ndarray | None = None) -> np.ndarray:
    """Signed distance (m) to ``point``: the Euclidean distance, negative when the point lies behind
    the robot (it has passed it). Independent of small heading changes, unlike a projection.

    ``may_pass`` (m,) bool: only these robots can have passed the point (e.g. those in the zone);
    the others are before it whatever their heading, so that a robot turning in place far from the
    point does not flip between "before" and "past" (and every observer agrees where it is)."""
    dx = point[0] - fleet.xy[:, 0]
    dy = point[1] - fleet.xy[:, 1]
    ahead = dx * np.cos(fleet.heading) + dy * np.sin(fleet.heading) >= 0.0
    if may_pass is not None:
        ahead |= ~may_pass
    d = np.hypot(dx, dy)
    return np.where(ahead, d, -d)
