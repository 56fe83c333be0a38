"""The sponsored-search auction of the paper (§IV-C), as a small pure library.

k bidders compete for k slots (turns) with slot values α_1 > α_2 > … > α_k > 0, α_{k+1} = 0.

* **Allocation** (the paper's Algorithm 1): sort the bids in decreasing order; the q-th highest
  bidder gets turn σ = q. Ties are broken deterministically by bidder id (smaller id first), so
  every robot that ranks the same numbers gets the same σ.
* **Payment** of the bidder in slot q: p = Σ_{j=q}^{k} b_{σ⁻¹(j+1)} (α_j − α_{j+1}), with
  b_{σ⁻¹(k+1)} = 0: for every slot below its own, the bid of the one who got that slot times the
  value it gave up (the VCG / Myerson payment; Roughgarden, *Twenty Lectures*, lecture 3).
* **Utility** of bidder i with private value ζ_i in slot q: u = ζ_i α_q − p.

With this payment rule bidding truthfully, b = ζ, is a dominant strategy, and the allocation
maximizes Σ ζ_i α_{σ_i}. Payments are ≥ 0 and never exceed the value won (individual rationality).
Robots in agentd never send bids: each robot evaluates everyone's public valuation on what it
observes (``agentd.priority.sigma``); this module is the mechanism they all run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np


def default_slot_values(k: int) -> np.ndarray:
    """α_j = 1/j for j = 1..k: strictly decreasing, positive (the earlier the turn, the more it is worth)."""
    return 1.0 / np.arange(1, k + 1, dtype=float)


def _check_slots(alpha: np.ndarray, k: int) -> np.ndarray:
    alpha = np.asarray(alpha, dtype=float)
    if alpha.shape != (k,):
        raise ValueError(f"need {k} slot values, got shape {alpha.shape}")
    if np.any(alpha <= 0) or np.any(np.diff(alpha) >= 0):
        raise ValueError("slot values must be positive and strictly decreasing")
    return alpha


def allocate(bids: Sequence[float], ids: Sequence[str] | None = None) -> list[int]:
    """Turn order: indices into ``bids`` from the first turn to the last.

    Higher bid first; equal bids by ``ids`` (lexicographic), or by index when no ids are given.
    """
    b = [float(x) for x in bids]
    if any(not np.isfinite(x) for x in b):
        raise ValueError("bids must be finite")
    keys = list(ids) if ids is not None else [f"{i:09d}" for i in range(len(b))]
    if len(keys) != len(b):
        raise ValueError("ids and bids differ in length")
    return sorted(range(len(b)), key=lambda i: (-b[i], keys[i], i))


def turns(order: Sequence[int]) -> list[int]:
    """σ per bidder (1-based turn) from an order of bidder indices."""
    sigma = [0] * len(order)
    for q, i in enumerate(order, start=1):
        sigma[i] = q
    return sigma


def payments(bids: Sequence[float], alpha: np.ndarray, order: Sequence[int]) -> np.ndarray:
    """Payment of each bidder (indexed like ``bids``) under the paper's rule."""
    k = len(bids)
    alpha = _check_slots(alpha, k)
    a = np.append(alpha, 0.0)  # α_{k+1} = 0
    sorted_bids = np.array([bids[i] for i in order] + [0.0])  # b_{σ⁻¹(j)}, j = 1..k+1
    # p at slot q (0-based s) = Σ_{j=s}^{k-1} b_{σ⁻¹(j+2)} (α_{j+1} − α_{j+2}) in 1-based terms
    terms = sorted_bids[1:] * (a[:-1] - a[1:])  # term for j = 0..k-1
    tail = np.cumsum(terms[::-1])[::-1]  # tail[s] = Σ_{j≥s} terms[j]
    out = np.zeros(k)
    for s, i in enumerate(order):
        out[i] = tail[s]
    return out


@dataclass(frozen=True, slots=True)
class Outcome:
    """Result of one auction: ``order`` (bidder indices, first turn first), ``sigma`` (turn per
    bidder, 1-based), ``payment`` and ``utility`` per bidder (utility needs the private values)."""

    order: tuple[int, ...]
    sigma: tuple[int, ...]
    payment: tuple[float, ...]
    utility: tuple[float, ...]


def run_auction(
    bids: Sequence[float],
    values: Sequence[float] | None = None,
    alpha: np.ndarray | None = None,
    ids: Sequence[str] | None = None,
) -> Outcome:
    """Allocate, charge and (given private ``values`` ζ) compute utilities ζ α_σ − p."""
    k = len(bids)
    alpha = default_slot_values(k) if alpha is None else _check_slots(alpha, k)
    order = allocate(bids, ids)
    sigma = turns(order)
    pay = payments(bids, alpha, order)
    vals = bids if values is None else values
    util = [float(vals[i]) * float(alpha[sigma[i] - 1]) - float(pay[i]) for i in range(k)]
    return Outcome(tuple(order), tuple(sigma), tuple(float(p) for p in pay), tuple(util))


def utility_of_bid(
    bid: float,
    value: float,
    proxy_bids: Sequence[float],
    alpha: np.ndarray,
    proxy_ids: Sequence[str] | None = None,
) -> float:
    """Utility of bidding ``bid`` with private ``value`` against the others' (proxy) bids.

    The bidder is index 0 with id ``""`` (sorts before every other id, i.e. it wins ties); pass
    ``proxy_ids`` to control tie-breaking of the proxies among themselves.
    """
    ids = ["", *(proxy_ids or [f"p{i:06d}" for i in range(len(proxy_bids))])]
    out = run_auction([bid, *proxy_bids], [value, *proxy_bids], alpha, ids)
    return out.utility[0]


def optimal_bid(value: float, proxy_bids: Sequence[float], alpha: np.ndarray | None = None) -> float:
    """A utility-maximizing bid against ``proxy_bids``: the robot's best response.

    Utility is piecewise constant in the bid, changing only where the bid crosses a proxy bid, so
    it suffices to try one bid inside every interval between sorted proxies plus the truthful bid;
    the truthful bid is returned whenever it is among the best (which the theory guarantees).
    """
    k = len(proxy_bids) + 1
    alpha = default_slot_values(k) if alpha is None else _check_slots(alpha, k)
    levels = sorted(set(float(b) for b in proxy_bids))
    candidates = [float(value)]
    edges = [min(levels, default=0.0) - 1.0, *levels, max(levels, default=0.0) + 1.0]
    candidates += [0.5 * (a + b) for a, b in pairwise(edges)] + levels
    best_u = utility_of_bid(value, value, proxy_bids, alpha)
    best_b = float(value)
    for b in candidates:
        u = utility_of_bid(b, value, proxy_bids, alpha)
        if u > best_u + 1e-12:
            best_u, best_b = u, b
    return best_b
