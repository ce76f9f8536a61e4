"""Set functions over the subsets of ``n`` items (bit masks), for :func:`~warehouse_marl.core.mission_solver.solve`.

A family of subsets is a ``(2**n,) bool`` array indexed by bit mask (bit ``j``
set: item ``j`` is in). Here: the zeta and Mobius transforms (subset sums and
their inverse), the union and disjoint-union composition of two families, the
chain of such compositions over a list of families, whether one member of each
family can cover all items (by exact counting) and a split that does, and the
submasks of a mask. The solver's families are "the task sets AMR ``k`` can
finish by time ``T``".
"""

from __future__ import annotations

import math

import numpy as np

# Pairwise coprime moduli for exact counting: 2**64 (uint64 wrap-around) and the largest primes below 2**31.
_PRIMES = (2147483647, 2147483629, 2147483587, 2147483579, 2147483563, 2147483549,
           2147483543, 2147483497, 2147483489, 2147483477, 2147483423, 2147483399)
_COUNT_CAPACITY = 2**64 * math.prod(_PRIMES)


def zeta(values: np.ndarray) -> np.ndarray:
    """Subset sums along the last axis, in place: ``out[..., S] = sum over A subset of S of values[..., A]``.

    Args:
        values: ``(..., 2**n)`` integer array, overwritten.

    Returns:
        ``values``, transformed.
    """
    for bit in range(values.shape[-1].bit_length() - 1):
        pairs = values.reshape(values.shape[:-1] + (-1, 2, 1 << bit))
        pairs[..., 1, :] += pairs[..., 0, :]
    return values


def mobius(values: np.ndarray) -> np.ndarray:
    """The inverse of :func:`zeta`, in place: from subset sums back to the values.

    Args:
        values: ``(..., 2**n)`` integer array, overwritten.

    Returns:
        ``values``, transformed.
    """
    for bit in range(values.shape[-1].bit_length() - 1):
        pairs = values.reshape(values.shape[:-1] + (-1, 2, 1 << bit))
        pairs[..., 1, :] -= pairs[..., 0, :]
    return values


def union_compose(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """The union family: which subsets are ``A | B`` with ``first[A]`` and ``second[B]``.

    Exact in int64: a subset-sum is at most ``2**n``, a product ``4**n`` and a
    count of pairs ``3**n``; the Mobius transform's partial results count pairs too.

    Args:
        first, second: ``(2**n,) bool`` families.

    Returns:
        ``(2**n,) bool``.
    """
    counts = zeta(first.astype(np.int64))
    counts *= zeta(second.astype(np.int64))
    return mobius(counts) > 0


def disjoint_compose(first: np.ndarray, second: np.ndarray, popcount: np.ndarray) -> np.ndarray:
    """The disjoint-union family: which subsets are ``A | B`` with ``A & B`` empty, ``first[A]`` and ``second[B]``.

    Ranked subset convolution: the pairs with ``A | B = S`` and ``|A| + |B| =
    |S|`` are exactly the disjoint ones.

    Args:
        first, second: ``(2**n,) bool`` families.
        popcount: ``(2**n,)`` the number of items in each subset.

    Returns:
        ``(2**n,) bool``.
    """
    num_items, full = int(popcount[-1]), len(popcount)
    subsets = np.arange(full)
    ranked_first = np.zeros((num_items + 1, full), dtype=np.int64)
    ranked_first[popcount, subsets] = first
    ranked_second = np.zeros((num_items + 1, full), dtype=np.int64)
    ranked_second[popcount, subsets] = second
    zeta(ranked_first)
    zeta(ranked_second)
    products = np.zeros_like(ranked_first)
    for size in range(num_items + 1):
        for part in range(size + 1):
            products[size] += ranked_first[part] * ranked_second[size - part]
    return mobius(products)[popcount, subsets] > 0


def split_chain(families: np.ndarray, popcount: np.ndarray | None) -> list[np.ndarray]:
    """The subsets that split into one member of each of the families ``k .. q-1``, for every ``k``.

    Args:
        families: ``(q, 2**n) bool``.
        popcount: ``(2**n,)`` items per subset, when the pieces must be
            disjoint (families not closed under subsets); ``None`` when the
            families are closed under subsets, so that unions suffice.

    Returns:
        ``chain`` with ``chain[k]`` the ``(2**n,) bool`` family of such
        subsets for families ``k ..`` (``chain[q - 1]`` is the last family).
    """
    chain = [families[-1]]
    for family in families[-2::-1]:
        if popcount is None:
            chain.append(union_compose(family, chain[-1]))
        else:
            chain.append(disjoint_compose(family, chain[-1], popcount))
    return chain[::-1]


def has_cover(families: np.ndarray, odd: np.ndarray) -> bool:
    """Whether all items are the union of one member of each family, by exact counting.

    The count of such tuples is ``sum over S of (-1)^(n - |S|) prod_k
    zeta(F_k)[S]`` (inclusion-exclusion over the subsets the union stays in),
    and at most ``(2^q - 1)^n`` for ``q`` families (each item picks which
    members hold it). It is computed as residues modulo 2^64 (uint64
    arithmetic wraps) and then, if that is 0, modulo primes until the moduli's
    product exceeds the bound: the count is 0 iff every residue is. With too
    many families for the primes at hand, the last two are merged first.

    Args:
        families: ``(q, 2**n) bool``.
        odd: ``(2**n,) bool`` whether ``n - |S|`` is odd.
    """
    num_items = len(odd).bit_length() - 1
    families = list(families)
    while len(families) > 1 and (2 ** len(families) - 1) ** num_items >= _COUNT_CAPACITY:
        families[-2:] = [union_compose(families[-2], families[-1])]
    sums = [zeta(family.astype(np.int32)) for family in families]  # each at most 2**n
    signed = np.where(odd, -sums[0], sums[0]).astype(np.int64)
    residue = signed.view(np.uint64).copy()
    for subset_sums in sums[1:]:
        residue *= subset_sums.astype(np.uint64)
    if residue.sum(dtype=np.uint64) != 0:
        return True
    bound, modulus = (2 ** len(families) - 1) ** num_items, 2**64
    for prime in _PRIMES:
        if modulus > bound:
            break
        residue = signed % prime
        for subset_sums in sums[1:]:
            residue *= subset_sums  # < 2**31 * 2**23: no overflow
            residue %= prime
        if int(residue.sum()) % prime != 0:  # the sum is < 2**22 * 2**31
            return True
        modulus *= prime
    return False


def split_cover(families: np.ndarray, chain: list[np.ndarray], popcount: np.ndarray) -> list[int]:
    """A split of all items into disjoint subsets, one member of each family, read back along ``chain``.

    Args:
        families: ``(q, 2**n) bool``.
        chain: :func:`split_chain` of ``families`` (``chain[0]`` must hold the full set).
        popcount: ``(2**n,)`` items per subset.

    Returns:
        ``q`` bit masks, ``parts[k]`` in ``families[k]``; each, in order, is
        the largest that leaves a split of the rest to the families after it.
    """
    rest = len(popcount) - 1
    parts = []
    for k in range(len(families) - 1):
        options = submasks(rest)
        is_ok = families[k][options] & chain[k + 1][rest ^ options]
        options = options[is_ok]
        part = int(options[np.argmax(popcount[options])])  # any will do; the largest keeps AMRs busy in order
        parts.append(part)
        rest ^= part
    assert families[-1][rest], "the last family does not hold what is left"
    parts.append(rest)
    return parts


def submasks(mask: int) -> np.ndarray:
    """Every subset of ``mask``, as a ``(2**popcount(mask),) int64`` array of bit masks."""
    subsets = np.zeros(1, dtype=np.int64)
    for bit in range(mask.bit_length()):
        if mask >> bit & 1:
            subsets = np.concatenate([subsets, subsets | (1 << bit)])
    return subsets
