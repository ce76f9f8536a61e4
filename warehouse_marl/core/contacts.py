"""Contact detection for the Python engine: which pairs of AMRs come within the radius, and when, without stepping.

Between boundaries :class:`~warehouse_marl.core.sim.Simulation` jumps to the next scheduled change or to the
first new contact before it. Pairs of AMRs that cannot come within the radius over the span are ruled out from
where they are and how far they move (:meth:`ContactDetection._scan`); for the rest, the sub-steps at which
their closeness cannot change are skipped (:meth:`ContactDetection._first_contact`). New contacts are then
applied by their mode (:meth:`ContactDetection._contacts`: hold, count or ignore).
"""

from __future__ import annotations

import math

from warehouse_marl.core.types import HANDLING_STATES, STOPPED_STATES, TRAVELLING_STATES

SWEEP_FROM = 12
"""Fleets larger than this find the pairs that can meet by a sweep, not by testing all pairs."""


class ContactDetection:
    """The contact half of :class:`~warehouse_marl.core.sim.Simulation` (a mixin over its per-AMR lists)."""

    def _mode(self, i: int, j: int) -> str:
        rules = self.config.traffic
        if self.state[i] in HANDLING_STATES or self.state[j] in HANDLING_STATES:
            return rules.handling_contacts
        if self.state[i] in STOPPED_STATES or self.state[j] in STOPPED_STATES:
            return rules.parked_contacts
        return "hold"

    def _scan(self, mobile: list[int], span: int) -> tuple[int, list[tuple[int, int]]]:
        """The first sub-step (1..span) of this motion with a new counted contact, and those contacts.

        Returns ``(span, [])`` if there is none. Also updates ``_contact`` to the pairs close at that sub-step.

        No sub-step loop: an AMR that moves ``e`` cells in the span stays in the square of half-side ``e``
        around its cell, and two AMRs whose squares are at least the radius apart cannot meet. Small fleets
        test every pair (a few scalar tests beat anything else); larger ones sweep the squares sorted by
        top row (:meth:`_sweep`, O(n log n + k), k the pairs whose rows overlap) instead of testing all
        n (n - 1) / 2 pairs. For a pair that can meet, the distance changes by at most one cell per moving
        AMR and sub-step, so :meth:`_first_contact` jumps over sub-steps whose closeness cannot change.
        """
        n, w, r2 = self._n, self._width, self._radius2
        rows, cols, route_idx = self._rows, self._cols, self.route_idx
        ends = [0] * n  # sub-steps of this span in which each AMR moves
        for i in mobile:
            ends[i] = min(span, len(rows[i]) - route_idx[i])
        here = [divmod(c, w) for c in self._cells]
        pairs = self._pairs if n <= SWEEP_FROM else self._sweep(here, ends)
        radius = self._radius
        near = []
        for pair in pairs:
            i, j = pair
            e = ends[i] + ends[j]
            if not e:
                continue  # neither moves: their closeness cannot change
            (ri, ci), (rj, cj) = here[i], here[j]
            gap_r = abs(ri - rj) - e
            gap_c = abs(ci - cj) - e
            if gap_r >= radius or gap_c >= radius:
                continue
            gap_r = max(0, gap_r)
            gap_c = max(0, gap_c)
            if gap_r * gap_r + gap_c * gap_c < r2:
                near.append(pair)
        if not near:
            return span, []
        stop, first = span, {}
        can_ignore = self._can_ignore
        for pair in near:
            if not can_ignore or self._mode(*pair) != "ignore":
                k = self._first_contact(pair, ends, stop)
                if k is not None:
                    first[pair] = k
                    stop = min(stop, k)
        at = {}  # (row, col) after ``stop`` sub-steps
        for i in {a for pair in near for a in pair}:
            k = min(stop, ends[i])
            at[i] = (rows[i][route_idx[i] + k - 1], cols[i][route_idx[i] + k - 1]) if k else here[i]
        contact = self._contact
        for pair in near:
            (ri, ci), (rj, cj) = at[pair[0]], at[pair[1]]
            if (ri - rj) ** 2 + (ci - cj) ** 2 < r2:
                contact.add(pair)
            else:
                contact.discard(pair)
        return stop, sorted(pair for pair, k in first.items() if k == stop)

    def _sweep(self, here: list[tuple[int, int]], ends: list[int]) -> list[tuple[int, int]]:
        """Pairs ``(i, j)``, ``i < j``, whose row ranges over the span come within the radius (sweep and prune).

        AMR ``a`` spans rows ``row_a - ends[a] .. row_a + ends[a]``; sorted by the top row, each range is
        compared only with those that start before it ends (plus the radius).
        """
        radius = self._radius
        spans = sorted((r - e, r + e, i) for (r, _), e, i in zip(here, ends, range(self._n)))
        pairs = []
        for p, (_, bottom, i) in enumerate(spans):
            reach = bottom + radius
            for q in range(p + 1, len(spans)):
                top, _, j = spans[q]
                if top >= reach:
                    break
                pairs.append((i, j) if i < j else (j, i))
        return pairs

    def _first_contact(self, pair: tuple[int, int], ends: list[int], limit: int) -> int | None:
        """The first sub-step ``k <= limit`` at which the pair comes into a new contact, or ``None``.

        From a sub-step at distance ``d``, with ``v`` of the two AMRs still moving, the distance after ``m``
        more sub-steps is within ``d +- m v``: closeness cannot change while ``m v < |d - r|``, so those
        sub-steps are skipped (the bound is rounded down, so a skip is never too long).
        """
        i, j = pair
        radius, r2, sqrt = self._radius, self._radius2, math.sqrt
        ri, ci = divmod(self._cells[i], self._width)
        rj, cj = divmod(self._cells[j], self._width)
        # After k sub-steps AMR a is at route cell idx_a + min(k, end_a) - 1 (its current cell while k = 0).
        end_i, end_j = ends[i], ends[j]
        base_i, base_j = self.route_idx[i] - 1, self.route_idx[j] - 1
        rows_i, cols_i, rows_j, cols_j = self._rows[i], self._cols[i], self._rows[j], self._cols[j]
        d2 = (ri - rj) ** 2 + (ci - cj) ** 2
        close = pair in self._contact
        k = 0
        while True:
            moving = (k < end_i) + (k < end_j)
            if not moving:
                return None
            k += 1 + int(abs(sqrt(d2) - radius) / moving - 1e-9)
            if k > limit:
                return None
            if end_i:
                a = base_i + min(k, end_i)
                ri, ci = rows_i[a], cols_i[a]
            if end_j:
                a = base_j + min(k, end_j)
                rj, cj = rows_j[a], cols_j[a]
            d2 = (ri - rj) ** 2 + (ci - cj) ** 2
            now = d2 < r2
            if now and not close:
                return k
            close = now

    def _contacts(self, new_pairs: list[tuple[int, int]], step: int) -> None:
        """Count and apply the new counted contacts (pairs ``i < j``, sorted) of one sub-step of step ``step``."""
        rules = self.config.traffic
        held, involved = set(), set()
        for i, j in new_pairs:
            mode = self._mode(i, j)
            self.contacts += 1
            involved.update((i, j))
            self.events.append((self.substep, i, j, mode))
            if mode == "hold":
                for a in (i, j):
                    if rules.holders == "all" or self.state[a] in TRAVELLING_STATES:
                        held.add(a)
        self.traffic += len(involved) if rules.event_unit == "amr" else len(new_pairs)
        until = step + 1 + rules.hold_steps
        for a in held:
            self._held_steps[a] += max(until - max(self.hold_until[a], step + 1), 0)
            self.hold_until[a] = max(self.hold_until[a], until)
