"""Robot configuration: the typed, validated contents of ``configs/robots/<kind>.yaml``.

Every model forbids unknown keys, so a typo is an error that names the key, and every number has
a documented unit and range. ``load_robot_config`` reads a YAML file (or a bundled kind name) and
applies ``--set key.path=value`` overrides, validated like the file itself.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from agentd.core.types import Footprint, KinematicModel, Limits
from agentd.resources import bundled_config_dir


class ConfigError(ValueError):
    """A robot config that cannot be used; the message names the file and the key."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class FootprintConfig(_Strict):
    length: float = Field(gt=0, le=5, description="body length along x (m)")
    width: float = Field(gt=0, le=5, description="body width along y (m)")
    base_link_offset: float = Field(
        0.0, ge=-2.5, le=2.5, description="rectangle centre ahead of base link (m)"
    )

    def to_footprint(self) -> Footprint:
        return Footprint(self.length, self.width, self.base_link_offset)


class SteeringConfig(_Strict):
    """Servo mapping of an Ackermann car: servo = gain·δ + offset, clipped to [servo_min, servo_max].

    The usable steering range, and so the planner's curvature limit, follows from the clip:
    δ_max = min(|servo_min − offset|, |servo_max − offset|) / |gain|, c_max = tan(δ_max)/wheelbase.
    """

    servo_gain: float
    servo_offset: float = Field(ge=0, le=1)
    servo_min: float = Field(ge=0, le=1)
    servo_max: float = Field(ge=0, le=1)

    @model_validator(mode="after")
    def _check(self) -> SteeringConfig:
        if self.servo_gain == 0:
            raise ValueError("servo_gain must be non-zero")
        if not self.servo_min < self.servo_offset < self.servo_max:
            raise ValueError("need servo_min < servo_offset < servo_max")
        return self

    def max_steering_angle(self) -> float:
        """δ_max (rad): the largest steering angle reachable on both sides."""
        span = min(abs(self.servo_min - self.servo_offset), abs(self.servo_max - self.servo_offset))
        return span / abs(self.servo_gain)


#: Servo presets (protocol facts in shared/reference/protocols.md).
STEERING_PRESETS: dict[str, SteeringConfig] = {
    "ut-automata": SteeringConfig(servo_gain=-0.9015, servo_offset=0.5, servo_min=0.05, servo_max=0.95),
    "f1tenth": SteeringConfig(servo_gain=-1.2135, servo_offset=0.5304, servo_min=0.15, servo_max=0.85),
}


class KinematicsConfig(_Strict):
    model: KinematicModel
    wheelbase: float | None = Field(None, gt=0, le=5, description="Ackermann wheelbase (m)")
    steering_preset: Literal["ut-automata", "f1tenth"] | None = Field(
        None, description="Ackermann servo preset; sets the curvature limit"
    )
    steering: SteeringConfig | None = Field(None, description="explicit servo mapping (overrides the preset)")
    max_curvature: float | None = Field(
        None, gt=0, le=50, description="arc curvature limit (1/m); derived from steering for Ackermann"
    )
    max_curvature_rate: float = Field(20.0, gt=0, le=1000, description="Ackermann steering rate ((1/m)/s)")

    @model_validator(mode="after")
    def _check(self) -> KinematicsConfig:
        if self.model is KinematicModel.ACKERMANN:
            if self.wheelbase is None:
                raise ValueError("ackermann kinematics need 'wheelbase'")
            if self.steering is None and self.steering_preset is None and self.max_curvature is None:
                raise ValueError("ackermann kinematics need 'steering_preset', 'steering' or 'max_curvature'")
        return self

    def steering_mapping(self) -> SteeringConfig | None:
        if self.steering is not None:
            return self.steering
        if self.steering_preset is not None:
            return STEERING_PRESETS[self.steering_preset]
        return None

    def curvature_limit(self) -> float:
        """The planner's curvature limit (1/m)."""
        steering = self.steering_mapping()
        if self.model is KinematicModel.ACKERMANN and steering is not None:
            assert self.wheelbase is not None
            derived = math.tan(steering.max_steering_angle()) / self.wheelbase
            return min(derived, self.max_curvature) if self.max_curvature else derived
        return self.max_curvature if self.max_curvature is not None else 2.5


class LimitsConfig(_Strict):
    max_speed: float = Field(gt=0, le=10, description="m/s")
    max_accel: float = Field(gt=0, le=20, description="m/s²")
    max_decel: float = Field(gt=0, le=20, description="m/s²")
    max_omega: float = Field(gt=0, le=20, description="rad/s")
    max_alpha: float = Field(gt=0, le=100, description="rad/s²")
    max_lateral_speed: float = Field(0.0, ge=0, le=10, description="m/s, holonomic robots only")
    max_lateral_accel: float | None = Field(
        None,
        gt=0,
        le=50,
        description="m/s²: the local planner keeps the centripetal acceleration v²·|c| = v·|ω| of the "
        "arcs it drives below this (it samples sharper arcs only at speeds where they fit, and slows "
        "for them); unset: no such limit",
    )


class CriticWeights(_Strict):
    """Weights w_m of the named critics; cost = Σ w_m φ_m (see agentd.planner.critics)."""

    progress: float = Field(1.0, ge=0, le=100, description="distance from arc end to carrot (m)")
    free_path: float = Field(0.1, ge=0, le=100, description="minus free path length (m)")
    clearance: float = Field(0.5, ge=0, le=100, description="minus clearance from the footprint (m)")
    obstructed: float = Field(0.5, ge=0, le=100, description="arc length cut off by obstacles (m)")
    path_align: float = Field(
        0.0, ge=0, le=100, description="arc end heading off the path's direction at the carrot (rad)"
    )


class PlannerConfig(_Strict):
    num_arcs: int = Field(41, ge=3, le=201, description="constant-curvature arcs sampled per cycle")
    carrot_dist: float = Field(2.0, gt=0, le=20, description="pure-pursuit look-ahead (m)")
    carrot_line_of_sight: bool = Field(
        True, description="pull the carrot back until the corridor to it is free of walls"
    )
    obstacle_margin: float = Field(0.1, ge=0, le=1, description="safety margin around the footprint (m)")
    max_free_path: float = Field(4.0, gt=0, le=20, description="cap on an arc's length (m)")
    max_clearance: float = Field(1.0, gt=0, le=10, description="cap on clearance (m)")
    local_fov_deg: float = Field(90.0, gt=0, le=180, description="turn in place beyond this carrot bearing")
    goal_tolerance: float = Field(0.15, gt=0, le=2, description="stop within this distance of the goal (m)")
    max_plan_deviation: float = Field(0.75, gt=0, le=10, description="replan beyond this distance (m)")
    prediction_horizon: float = Field(0.6, ge=0, le=5, description="others propagated this far ahead (s)")
    robot_margin: float = Field(
        0.1, ge=0, le=1, description="extra margin around other robots' footprints (m)"
    )
    turn_lag: float | None = Field(
        None,
        gt=0,
        le=5,
        description="distance (m) within which the yaw rate must reach an arc's (slow-yawing robots "
        "such as Spot); unset: no such speed limit",
    )
    yaw_slip: float | None = Field(
        0.15,
        gt=0,
        le=3.2,
        description="dynamic window: sample only arcs whose yaw rate the robot reaches with at most "
        "this heading lag (rad); unset: every arc, as if the yaw rate could jump",
    )
    line_up_slack: float | None = Field(
        None,
        ge=0,
        le=1,
        description="a plan segment whose walls come within this distance (m) beyond the footprint's "
        "half-width plus obstacle_margin is tight: the robot lines up with it and searches a "
        "curvature-bounded path, forward and backing, through it (agentd.manoeuvre); unset: 0.15 "
        "for a car, never for a robot that turns in place (set it for long ones such as Spot)",
    )
    keep_path_margin: float | None = Field(
        None,
        ge=0,
        le=1,
        description="a searched path (see line_up_slack) is kept until a robot stops within this "
        "distance (m) of it beyond obstacle_margin; the search keeps robot_margin, so less is a "
        "hysteresis band (a car that drops its path at speed often needs to back up to find "
        "another); unset: robot_margin",
    )
    lead_decel: float = Field(
        6.0,
        gt=0,
        le=50,
        description="the hardest braking (m/s²) a car assumes of a robot ahead of it in σ that it "
        "follows through a tight gap: it keeps off where that robot would stop braking this hard, "
        "not where it is. Never less than the hardest braking of any kind in the fleet (the "
        "bundled kinds: F1/10 6, Jackal 4, Spot 1). Only cars (robots that cannot turn in place) "
        "follow this way; the others ignore it",
    )
    margin_speed: float | None = Field(
        None,
        gt=0,
        le=20,
        description="speed limit (m/s) on an arc that runs inside the obstacle margin: this at no "
        "clearance, rising linearly to the robot's max speed at obstacle_margin (clearance from "
        "walls and from other robots' outlines grown by robot_margin), so that a localization "
        "error does not meet a jamb at speed; unset: no such limit",
    )
    brake_arc: Literal["longest", "clear"] = Field(
        "longest",
        description="when no arc leaves room to stop, the arc to brake along: 'longest', the longest "
        "free path of the footprint with its margin (which inside the margin band is a few "
        "centimetres or nothing, and can be a sharp turn toward the wall); 'clear', the most room "
        "for the bare footprint up to the stopping distance, then the most clearance, then the "
        "curvature it is on (better under localization error, and faster under exact sensing in the "
        "10-robot rows: benchmarks/results/brake-arc-e9c2e5b; 'longest' stays the default until "
        "every stored row is re-run with 'clear')",
    )
    point_spacing: float = Field(0.1, gt=0.005, le=0.5, description="wall/robot sampling spacing (m)")
    weights: CriticWeights = CriticWeights()


class PriorityConfig(_Strict):
    speed_policy: str = Field(
        "by-zone-kind",
        description="how σ limits speed: by-zone-kind (gated-headway in passages, inverse-sigma at "
        "junctions), gated-headway, headway or inverse-sigma",
    )
    headway_s: float = Field(0.3, ge=0, le=30, description="extra time headway between turns (s)")
    path_headway_s: float | None = Field(
        None,
        ge=0,
        le=30,
        description="headway_s while the robot follows a searched path through a tight gap (a car "
        "lining up with it, see planner.line_up_slack); unset: headway_s",
    )
    headway_from: Literal["now", "pass"] = Field(
        "now",
        description="when the robot ahead has passed the conflict point, the headway runs from "
        "'now' (as if it were at the point now) or from its 'pass' (−s/V ago, s its signed distance "
        "to the point, V its max speed)",
    )
    gate_release: Literal["passed", "predicted"] = Field(
        "passed",
        description="when gated-headway lets a robot into a passage behind the robot ahead: "
        "'passed' (once that one has passed the conflict point, or is a body length plus 1 m "
        "ahead going the same way) or 'predicted' (also once that one, inside the zone and moving, "
        "will reach the point before this robot could; only while this robot follows a searched "
        "path, as a car at a tight gap does)",
    )
    approach_gain: float = Field(
        0.0,
        ge=0,
        le=50,
        description="headway policies: how a robot early for its turn slows (1/s). 0: it drives up "
        "to the conflict point at the constant speed that arrives on time; k > 0: it drives no "
        "faster than V − k·(V·t − s) (V its max speed, t its time, s its distance to the point), "
        "holding back while far to reach the point at full speed on time. Only while the robot "
        "follows a searched path through a tight gap (as path_headway_s); elsewhere 0",
    )
    detect_dist: float = Field(3.0, gt=0, le=50, description="join a conflict this close to its zone (m)")
    heading_tol_deg: float = Field(75.0, gt=0, le=180, description="'heading toward the zone' tolerance")

    @model_validator(mode="after")
    def _known_policy(self) -> PriorityConfig:
        from agentd.priority.speed import SPEED_POLICIES

        if self.speed_policy not in SPEED_POLICIES:
            raise ValueError(
                f"unknown speed_policy {self.speed_policy!r}; known: {', '.join(sorted(SPEED_POLICIES))}"
            )
        return self


class LocalizationConfig(_Strict):
    source: Literal["exact", "odometry", "pose_topic"] = "exact"
    topic: str | None = Field(None, description="pose topic key when source is pose_topic")


class DriverConfig(BaseModel):
    """Driver selection; the remaining keys belong to the driver and are validated by it."""

    model_config = ConfigDict(extra="allow", frozen=True)
    name: str = "loopback"


class RobotConfig(_Strict):
    kind: str = Field(description="robot kind, e.g. f110, jackal, spot")
    footprint: FootprintConfig
    kinematics: KinematicsConfig
    limits: LimitsConfig
    planner: PlannerConfig = PlannerConfig()
    priority: PriorityConfig = PriorityConfig()
    localization: LocalizationConfig = LocalizationConfig()
    driver: DriverConfig = DriverConfig()
    control_rate_hz: float = Field(40.0, gt=1, le=1000, description="control loop rate (Hz)")

    @model_validator(mode="after")
    def _check(self) -> RobotConfig:
        if self.kinematics.model is KinematicModel.HOLONOMIC and self.limits.max_lateral_speed == 0:
            pass  # holonomic robot planning with arcs only: lateral speed unused
        return self

    def footprint_obj(self) -> Footprint:
        return self.footprint.to_footprint()

    def limits_obj(self) -> Limits:
        lim = self.limits
        return Limits(
            max_speed=lim.max_speed,
            max_accel=lim.max_accel,
            max_decel=lim.max_decel,
            max_omega=lim.max_omega,
            max_alpha=lim.max_alpha,
            max_curvature=self.kinematics.curvature_limit(),
            max_lateral_speed=lim.max_lateral_speed,
            max_curvature_rate=self.kinematics.max_curvature_rate,
            max_lateral_accel=lim.max_lateral_accel,
        )

    def envelope_width(self) -> float:
        """Width (m) the robot needs to pass a gap: footprint width plus a margin on each side."""
        return self.footprint.width + 2 * self.planner.obstacle_margin


def _format_validation_error(source: str, err: ValidationError) -> str:
    problems = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown key"
        problems.append(f"{loc}: {msg}")
    return f"{source}: invalid robot config: " + "; ".join(problems)


def parse_override(item: str) -> tuple[list[str], Any]:
    """Parse ``key.path=value``; the value is read as YAML (numbers, booleans, lists)."""
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected key.path=value")
    key, _, raw = item.partition("=")
    path = [p for p in key.strip().split(".") if p]
    if not path:
        raise ConfigError(f"--set {item!r}: empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(f"--set {item!r}: cannot read value: {exc}") from exc
    return path, value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Return a copy of ``data`` with each ``key.path=value`` applied (nested dicts are created)."""
    import copy

    out = copy.deepcopy(data)
    for item in overrides:
        path, value = parse_override(item)
        node = out
        for part in path[:-1]:
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            if not isinstance(nxt, dict):
                raise ConfigError(f"--set {item!r}: {part!r} is not a section")
            node = nxt
        node[path[-1]] = value
    return out


def resolve_robot_config_path(name_or_path: str | Path) -> Path:
    """A path to a YAML file, or a bundled kind name (``f110``, ``jackal``, ``spot``)."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise ConfigError(f"{p}: no such robot config file")
        return p
    bundled = bundled_config_dir() / "robots" / f"{name_or_path}.yaml"
    if bundled.is_file():
        return bundled
    kinds = sorted(q.stem for q in (bundled_config_dir() / "robots").glob("*.yaml"))
    raise ConfigError(f"unknown robot kind {str(name_or_path)!r}; bundled kinds: {', '.join(kinds)}")


def load_robot_config(name_or_path: str | Path, overrides: list[str] | None = None) -> RobotConfig:
    """Load and validate a robot config; raises :class:`ConfigError` naming the file and key."""
    path = resolve_robot_config_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    data = apply_overrides(data, overrides or [])
    try:
        return RobotConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_validation_error(str(path), exc)) from None
