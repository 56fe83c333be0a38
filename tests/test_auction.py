"""The sponsored-search auction (agentd.priority.auction): incentive properties and hand examples.

Property tests draw k ∈ [1, 8] bidders, valuations ζ ≥ 0, strictly decreasing positive slot
values α (cumulative sums of positive increments, largest first) and the others' proxy bids; the
claims are the ones the module and the paper (§IV-C) make: truthful bidding is dominant, the
allocation maximizes Σ ζ α, payments are non-negative and individually rational.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agentd.priority.auction import (
    allocate,
    default_slot_values,
    optimal_bid,
    payments,
    run_auction,
    turns,
    utility_of_bid,
)

TOL = 1e-9

# values from a coarse grid as well as from the reals, so that exact ties are common
value = st.one_of(
    st.floats(min_value=0.0, max_value=100.0, allow_nan=False, allow_infinity=False),
    st.integers(min_value=0, max_value=6).map(float),
)


@st.composite
def slot_values(draw: st.DrawFn, k: int) -> np.ndarray:
    inc = draw(
        st.lists(st.floats(min_value=0.01, max_value=3.0), min_size=k, max_size=k),
    )
    alpha = np.sort(np.cumsum(inc))[::-1].copy()
    assert np.all(np.diff(alpha) < 0) and np.all(alpha > 0)
    return alpha


@st.composite
def market(draw: st.DrawFn, max_k: int = 8) -> tuple[int, np.ndarray, float, list[float]]:
    """(k, α, ζ of the bidder, the k − 1 proxy bids)."""
    k = draw(st.integers(min_value=1, max_value=max_k))
    alpha = draw(slot_values(k))
    zeta = draw(value)
    proxies = draw(st.lists(value, min_size=k - 1, max_size=k - 1))
    return k, alpha, zeta, proxies


def reference_payments(bids: list[float], alpha: np.ndarray) -> list[float]:
    """The paper's rule written out literally, with its own sort (higher bid first, ties by index):
    p of slot q = Σ_{j=q}^{k} b_{σ⁻¹(j+1)} (α_j − α_{j+1}), b_{σ⁻¹(k+1)} = α_{k+1} = 0."""
    k = len(bids)
    order = sorted(range(k), key=lambda i: (-bids[i], i))
    a = [*map(float, alpha), 0.0]  # a[j-1] = α_j, j = 1..k+1
    b = [bids[i] for i in order] + [0.0]  # b[j-1] = b_{σ⁻¹(j)}
    out = [0.0] * k
    for q in range(1, k + 1):
        out[order[q - 1]] = sum(b[j] * (a[j - 1] - a[j]) for j in range(q, k + 1))
    return out


# --------------------------------------------------------------------------- (a) dominance


@settings(max_examples=300, deadline=None)
@given(m=market(), extra=st.lists(st.floats(min_value=0.0, max_value=1e6), max_size=5))
def test_truthful_bidding_is_dominant(m: tuple, extra: list[float]) -> None:
    _, alpha, zeta, proxies = m
    truthful = utility_of_bid(zeta, zeta, proxies, alpha)
    deviations = [0.0, 1e9, 0.5 * zeta, 2.0 * zeta + 1.0, zeta + 1e-7, max(zeta - 1e-7, 0.0), *extra]
    for p in proxies:
        deviations += [p, p + 1e-6, max(p - 1e-6, 0.0), p + 1.0, max(p - 1.0, 0.0)]
    for b in deviations:
        u = utility_of_bid(b, zeta, proxies, alpha)
        assert u <= truthful + TOL, f"bid {b} beats truthful {zeta}: {u} > {truthful}"


@settings(max_examples=200, deadline=None)
@given(m=market())
def test_truthful_dominance_with_shuffled_proxy_ids(m: tuple) -> None:
    """Dominance does not depend on how the proxies break ties among themselves."""
    k, alpha, zeta, proxies = m
    ids = [f"q{(7 * i) % (k + 3):03d}-{i}" for i in range(k - 1)][::-1]
    truthful = utility_of_bid(zeta, zeta, proxies, alpha, ids)
    for b in [0.0, *proxies, *(p + 1e-6 for p in proxies), 1e9]:
        assert utility_of_bid(b, zeta, proxies, alpha, ids) <= truthful + TOL


# --------------------------------------------------------------------------- (b) efficiency


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_allocation_maximizes_welfare(data: st.DataObject) -> None:
    k = data.draw(st.integers(min_value=1, max_value=6))
    alpha = data.draw(slot_values(k))
    zeta = data.draw(st.lists(value, min_size=k, max_size=k))
    out = run_auction(zeta, zeta, alpha)
    assert sorted(out.order) == list(range(k))
    welfare = sum(zeta[i] * alpha[q] for q, i in enumerate(out.order))
    best = max(sum(zeta[i] * alpha[q] for q, i in enumerate(p)) for p in itertools.permutations(range(k)))
    assert welfare >= best - TOL * max(1.0, abs(best))
    # σ is the inverse of the order, 1-based
    assert [out.order[s - 1] for s in out.sigma] == list(range(k))


# --------------------------------------------------------------------------- (c) payments


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_payments_nonnegative_and_individually_rational(data: st.DataObject) -> None:
    k = data.draw(st.integers(min_value=1, max_value=8))
    alpha = data.draw(slot_values(k))
    zeta = data.draw(st.lists(value, min_size=k, max_size=k))
    out = run_auction(zeta, zeta, alpha)
    for i in range(k):
        won = zeta[i] * alpha[out.sigma[i] - 1]
        assert out.payment[i] >= 0.0
        assert out.payment[i] <= won + TOL
        assert out.utility[i] >= -TOL
        assert out.utility[i] == pytest.approx(won - out.payment[i], abs=TOL)
    # the last slot pays nothing (nobody below it)
    assert out.payment[out.order[-1]] == 0.0


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_payments_match_the_paper_formula(data: st.DataObject) -> None:
    k = data.draw(st.integers(min_value=1, max_value=8))
    alpha = data.draw(slot_values(k))
    bids = data.draw(st.lists(value, min_size=k, max_size=k))
    got = payments(bids, alpha, allocate(bids))
    np.testing.assert_allclose(got, reference_payments(bids, alpha), rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------- (d) best response


@settings(max_examples=300, deadline=None)
@given(m=market())
def test_optimal_bid_is_as_good_as_truthful(m: tuple) -> None:
    _, alpha, zeta, proxies = m
    b = optimal_bid(zeta, proxies, alpha)
    assert math.isfinite(b)
    truthful = utility_of_bid(zeta, zeta, proxies, alpha)
    assert utility_of_bid(b, zeta, proxies, alpha) == pytest.approx(truthful, abs=TOL)
    # documented: the truthful bid is returned whenever it is among the best, which it always is
    assert b == zeta


@settings(max_examples=100, deadline=None)
@given(zeta=value, proxies=st.lists(value, max_size=7))
def test_optimal_bid_default_slot_values(zeta: float, proxies: list[float]) -> None:
    alpha = default_slot_values(len(proxies) + 1)
    b = optimal_bid(zeta, proxies)
    assert utility_of_bid(b, zeta, proxies, alpha) == pytest.approx(
        utility_of_bid(zeta, zeta, proxies, alpha), abs=TOL
    )


def test_default_slot_values() -> None:
    np.testing.assert_allclose(default_slot_values(4), [1.0, 0.5, 1 / 3, 0.25])


# --------------------------------------------------------------------------- (e) tie-break


def test_equal_bids_are_ordered_by_id() -> None:
    assert allocate([1.0, 1.0, 1.0], ids=["c", "a", "b"]) == [1, 2, 0]
    assert allocate([2.0, 5.0, 2.0, 5.0], ids=["z", "y", "a", "b"]) == [3, 1, 2, 0]
    assert allocate([1.0, 1.0, 1.0]) == [0, 1, 2]  # no ids: by index
    out = run_auction([4.0, 4.0], ids=["r9", "r10"])  # lexicographic: "r10" < "r9"
    assert out.order == (1, 0) and out.sigma == (2, 1)


@settings(max_examples=200, deadline=None)
@given(
    bids=st.lists(st.integers(min_value=0, max_value=3).map(float), min_size=1, max_size=8),
    perm_seed=st.integers(min_value=0, max_value=2**32 - 1),
)
def test_tie_break_is_deterministic_and_order_independent(bids: list[float], perm_seed: int) -> None:
    ids = [f"robot{i}" for i in range(len(bids))]
    order = [ids[i] for i in allocate(bids, ids)]
    assert order == sorted(ids, key=lambda r: (-bids[ids.index(r)], r))
    # listing the bidders in another order gives the same turn order of ids
    perm = np.random.default_rng(perm_seed).permutation(len(bids))
    b2, i2 = [bids[j] for j in perm], [ids[j] for j in perm]
    assert [i2[i] for i in allocate(b2, i2)] == order


def test_turns_inverts_order() -> None:
    assert turns([2, 0, 1]) == [2, 3, 1]


# --------------------------------------------------------------------------- (f) hand example, errors


def test_hand_computed_payments() -> None:
    alpha = np.array([1.0, 0.5, 0.25])
    bids = [3.0, 2.0, 1.0]
    order = allocate(bids)
    assert order == [0, 1, 2]
    # slot 1: 2·(1 − 0.5) + 1·(0.5 − 0.25) = 1.25; slot 2: 1·(0.5 − 0.25) + 0·0.25 = 0.25; slot 3: 0
    np.testing.assert_allclose(payments(bids, alpha, order), [1.25, 0.25, 0.0], atol=1e-15)
    # the same bidders listed in another order: payments follow the bidders
    shuffled = [1.0, 3.0, 2.0]
    np.testing.assert_allclose(payments(shuffled, alpha, allocate(shuffled)), [0.0, 1.25, 0.25], atol=1e-15)
    out = run_auction(bids, [3.0, 2.0, 1.0], alpha)
    np.testing.assert_allclose(out.utility, [3.0 - 1.25, 1.0 - 0.25, 0.25], atol=1e-15)


@pytest.mark.parametrize(
    "alpha",
    [
        [1.0, 1.0, 0.5],  # not strictly decreasing
        [0.25, 0.5, 1.0],  # increasing
        [1.0, 0.5],  # too short
        [1.0, 0.5, 0.25, 0.1],  # too long
        [1.0, 0.5, 0.0],  # α_k must be > 0
        [1.0, 0.5, -0.25],
    ],
)
def test_invalid_slot_values_raise(alpha: list[float]) -> None:
    bids = [3.0, 2.0, 1.0]
    with pytest.raises(ValueError):
        payments(bids, np.array(alpha), allocate(bids))
    with pytest.raises(ValueError):
        run_auction(bids, alpha=np.array(alpha))
    with pytest.raises(ValueError):
        utility_of_bid(3.0, 3.0, [2.0, 1.0], np.array(alpha))
    with pytest.raises(ValueError):
        optimal_bid(3.0, [2.0, 1.0], np.array(alpha))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_bids_raise(bad: float) -> None:
    with pytest.raises(ValueError):
        allocate([1.0, bad, 2.0])
    with pytest.raises(ValueError):
        run_auction([1.0, bad, 2.0])
    with pytest.raises(ValueError):
        utility_of_bid(bad, 1.0, [2.0, 0.5], default_slot_values(3))
    with pytest.raises(ValueError):
        utility_of_bid(1.0, 1.0, [bad, 0.5], default_slot_values(3))


def test_ids_length_mismatch_raises() -> None:
    with pytest.raises(ValueError):
        allocate([1.0, 2.0], ids=["a"])
