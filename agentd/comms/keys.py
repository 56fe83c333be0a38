"""Zenoh key expressions of agentd (DESIGN.md §3 "Wire format").

Every key is ``agentd/<fleet>/<robot_id>/<kind>`` with ``kind`` one of:

========  ===========================================================================
``state``  the robot's gossiped state (binary, :mod:`agentd.comms.wire`), read by every robot
``alive``  the robot's liveliness token (presence; no payload)
``diag``   diagnostics for observers and tools (compact JSON); ``decide`` never reads them
``goal``   an operator's new goal for that robot (binary); other robots ignore it
========  ===========================================================================

Fleet names and robot ids are restricted to ``[A-Za-z0-9_-]``, 1..64 characters: that keeps them
single, wildcard-free key chunks (Zenoh forbids empty chunks, ``#``, ``?``; ``*``/``**`` are
wildcards, ``/`` separates chunks) and makes a UTF-8 id exactly one byte per character on the wire.
"""

from __future__ import annotations

import re
from typing import Final, Literal, NamedTuple, get_args

PREFIX: Final = "agentd"
MAX_ID_LEN: Final = 64

Kind = Literal["state", "alive", "diag", "goal"]
KINDS: Final[tuple[str, ...]] = get_args(Kind)

_ID_RE: Final = re.compile(r"[A-Za-z0-9_-]{1,64}")


class ForeignKeyError(ValueError):
    """A key expression that is not one of agentd's (wrong prefix, shape, kind or fleet)."""


def is_valid_id(s: object) -> bool:
    """True if ``s`` is a valid robot id / fleet name (``[A-Za-z0-9_-]``, 1..64 characters)."""
    return isinstance(s, str) and _ID_RE.fullmatch(s) is not None


def validate_id(s: object, what: str = "robot id") -> str:
    """Return ``s`` if it is a valid robot id or fleet name, else raise a ValueError naming the fault.

    Valid: a ``str`` of 1..64 characters from ``[A-Za-z0-9_-]``.
    """
    if not isinstance(s, str):
        raise ValueError(f"{what} must be a string, got {type(s).__name__}")
    if not s:
        raise ValueError(f"{what} must not be empty")
    if len(s) > MAX_ID_LEN:
        raise ValueError(f"{what} is {len(s)} characters long; at most {MAX_ID_LEN} are allowed")
    if _ID_RE.fullmatch(s) is None:
        bad = sorted({c for c in s if not re.fullmatch(r"[A-Za-z0-9_-]", c)})
        raise ValueError(
            f"{what} {s!r} contains {''.join(bad)!r}: only letters A-Z a-z, digits, '_' and '-' are allowed"
        )
    return s


def _validate_kind(kind: str) -> str:
    if kind not in KINDS:
        raise ValueError(f"unknown key kind {kind!r}; expected one of {', '.join(KINDS)}")
    return kind


def key(fleet: str, robot_id: str, kind: Kind) -> str:
    """``agentd/<fleet>/<robot_id>/<kind>``, validating every part."""
    validate_id(fleet, "fleet name")
    validate_id(robot_id)
    _validate_kind(kind)
    return f"{PREFIX}/{fleet}/{robot_id}/{kind}"


def state_key(fleet: str, robot_id: str) -> str:
    return key(fleet, robot_id, "state")


def alive_key(fleet: str, robot_id: str) -> str:
    return key(fleet, robot_id, "alive")


def diag_key(fleet: str, robot_id: str) -> str:
    return key(fleet, robot_id, "diag")


def goal_key(fleet: str, robot_id: str) -> str:
    return key(fleet, robot_id, "goal")


def wildcard(fleet: str, kind: Kind) -> str:
    """``agentd/<fleet>/*/<kind>``: every robot's key of one kind in a fleet."""
    validate_id(fleet, "fleet name")
    _validate_kind(kind)
    return f"{PREFIX}/{fleet}/*/{kind}"


def state_wildcard(fleet: str) -> str:
    return wildcard(fleet, "state")


def alive_wildcard(fleet: str) -> str:
    return wildcard(fleet, "alive")


def diag_wildcard(fleet: str) -> str:
    return wildcard(fleet, "diag")


def fleet_wildcard(fleet: str) -> str:
    """``agentd/<fleet>/**``: every key of a fleet (observers, tools)."""
    validate_id(fleet, "fleet name")
    return f"{PREFIX}/{fleet}/**"


class ParsedKey(NamedTuple):
    fleet: str
    robot_id: str
    kind: str


def parse_key(key_expr: object, *, fleet: str | None = None, kind: str | None = None) -> ParsedKey:
    """Split ``agentd/<fleet>/<robot_id>/<kind>`` into ``(fleet, robot_id, kind)``.

    ``key_expr`` may be a ``str`` or anything whose ``str()`` is the key (a ``zenoh.KeyExpr``).
    With ``fleet`` / ``kind`` given, a key of another fleet / kind is refused too. Raises
    :class:`ForeignKeyError` (a ValueError) for anything that is not a concrete agentd key.
    """
    k = key_expr if isinstance(key_expr, str) else str(key_expr)
    shown = k if len(k) <= 120 else k[:117] + "..."
    parts = k.split("/")
    if len(parts) != 4 or parts[0] != PREFIX:
        raise ForeignKeyError(f"not an agentd key (expected '{PREFIX}/<fleet>/<robot_id>/<kind>'): {shown!r}")
    f, rid, kd = parts[1], parts[2], parts[3]
    try:
        validate_id(f, "fleet name")
        validate_id(rid)
        _validate_kind(kd)
    except ValueError as e:
        raise ForeignKeyError(f"bad agentd key {shown!r}: {e}") from None
    if fleet is not None and f != fleet:
        raise ForeignKeyError(f"key {shown!r} belongs to fleet {f!r}, not {fleet!r}")
    if kind is not None and kd != kind:
        raise ForeignKeyError(f"key {shown!r} is a {kd!r} key, not {kind!r}")
    return ParsedKey(f, rid, kd)
