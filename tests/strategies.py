"""Hypothesis strategies shared by the property tests, and how many examples a test runs.

``warehouse_maps`` / ``configs`` / ``seeds`` draw simulator replications (random
small maps, fleets, tasks and traffic rules); ``scenes`` draws episode states
for the dispatching-agent env. ``examples(n)`` scales a test's example count
with the Hypothesis profile (see ``tests/conftest.py``).
"""

from __future__ import annotations

from collections import deque

import numpy as np
from hypothesis import HealthCheck, assume, settings
from hypothesis import strategies as st

from warehouse_marl.core import MapError, SimConfig, TrafficRules, parse_map
from warehouse_marl.core.dispatch_state import DispatchState

CI_MAX_EXAMPLES = 100
"""The ``ci`` profile's ``max_examples`` (Hypothesis' default); the counts written in tests are for this profile."""


def examples(n: int) -> int:
    """``n`` examples under the ``ci`` profile, scaled by the loaded profile's ``max_examples`` relative to it.

    An explicit ``@settings(max_examples=...)`` beats every profile, so tests
    write ``@settings(max_examples=examples(300))``: 300 in CI, 3000 under
    ``thorough`` (whose ``max_examples`` is ten times ``ci``'s).
    """
    return max(1, round(n * settings.default.max_examples / CI_MAX_EXAMPLES))


# --------------------------------------------------------------------------- simulator replications
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
"""Settings for the replication property tests: no deadline, and the random maps' filtering is expected."""

MODES = ("hold", "count", "ignore")
RADII = (1.0, 1.25, 1.5, 2.0, 2.25, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0)  # exact squares: no float ties


@st.composite
def warehouse_maps(draw):
    """A random valid map: obstacles, then 1..4 shelves and 1..3 docks in one connected region."""
    small = st.integers(6, 8)  # half the maps crowded
    h, w = draw(st.one_of(small, st.integers(6, 16))), draw(st.one_of(small, st.integers(6, 16)))
    density = draw(st.sampled_from([0.0, 0.1, 0.2, 0.3]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    grid = np.where(rng.random((h, w)) < density, "#", ".")
    free = [(r, c) for r in range(h) for c in range(w) if grid[r, c] == "."]
    assume(free)
    root = free[rng.integers(len(free))]
    region, frontier = {root}, deque([root])
    while frontier:
        r, c = frontier.popleft()
        for nb in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= nb[0] < h and 0 <= nb[1] < w and grid[nb] == "." and nb not in region:
                region.add(nb)
                frontier.append(nb)
    region = sorted(region)
    shelves, docks = draw(st.one_of(st.just(1), st.integers(1, 4))), draw(st.one_of(st.just(1), st.integers(1, 3)))
    assume(len(region) >= shelves + docks + 5)
    picks = rng.choice(len(region), shelves + docks, replace=False)
    for k, idx in enumerate(picks):
        grid[region[idx]] = "S" if k < shelves else "D"
    text = "name: random\nsource: hypothesis\nnotes: test\n\n" + "\n".join("".join(row) for row in grid) + "\n"
    return parse_map(text)


rules_st = st.builds(
    TrafficRules,
    radius_ft=st.sampled_from(RADII),
    hold_steps=st.one_of(st.sampled_from([0, 1, 15]), st.integers(0, 20)),
    holders=st.sampled_from(["all", "moving"]),
    handling_contacts=st.sampled_from(MODES),
    parked_contacts=st.sampled_from(MODES),
    event_unit=st.sampled_from(["pair", "amr"]),
)


def configs(max_steps=st.just(20_000)):
    """``SimConfig`` with 1..16 AMRs, 1..8 tasks, speeds 1..5, handling 0..20 steps and any traffic rules."""
    return st.builds(
        SimConfig,
        num_amrs=st.one_of(st.integers(3, 5), st.integers(1, 5), st.integers(6, 16)),
        num_tasks=st.integers(1, 8),
        speed_cells=st.integers(1, 5),
        load_steps=st.one_of(st.just(0), st.integers(0, 20)),
        unload_steps=st.one_of(st.just(0), st.integers(0, 20)),
        retrieval_prob=st.sampled_from([0.0, 0.5, 1.0]),
        max_steps=max_steps,
        traffic=rules_st,
    )


seeds = st.integers(0, 2**31 - 1)  # replication seeds


def fits(wmap, config) -> bool:
    """Whether the map has a start cell for every AMR of ``config``."""
    return config.num_amrs <= len(wmap.start_cells)


# --------------------------------------------------------------------------- dispatching-agent episodes
@st.composite
def scenes(draw):
    """A random small valid map and a random episode state on it (routes are random walks)."""
    height, width = draw(st.integers(2, 7)), draw(st.integers(2, 9))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    glyphs = np.where(rng.random((height, width)) < draw(st.sampled_from([0.0, 0.15, 0.3])), "#", ".")
    cells = rng.permutation(height * width)
    glyphs.flat[cells[0]], glyphs.flat[cells[1]] = "S", "D"
    try:
        wmap = parse_map("name: h\nsource: h\nnotes: h\n\n" + "\n".join("".join(r) for r in glyphs) + "\n")
    except MapError:
        return None
    free = np.flatnonzero(wmap.passable)
    agent = int(rng.choice(free))
    others = free[free != agent]
    if others.size == 0:
        return None
    pickups = rng.choice(others, size=int(rng.integers(1, min(4, others.size) + 1)), replace=False)
    starts, routes = [], []
    for _ in range(int(rng.integers(0, 4))):  # AMRs anywhere (sharing cells too), random-walk routes
        cell = int(rng.choice(free))
        starts.append(cell)
        route = []
        for _ in range(int(rng.integers(0, 12))):
            options = [n for n in wmap.neighbours[cell].tolist() if n >= 0]
            if not options:
                break
            cell = int(rng.choice(options))
            route.append(cell)
        routes.append(np.array(route, np.int64))
    state = DispatchState(wmap, agent, np.array(starts, np.int64), tuple(routes), pickups.astype(np.int64))
    view = draw(st.sampled_from(["global", "egocentric"]))
    frame_shape = None if draw(st.booleans()) else (draw(st.integers(1, 12)), draw(st.integers(1, 12)))
    if view == "global" and frame_shape is not None:
        frame_shape = (height + frame_shape[0] - 1, width + frame_shape[1] - 1)
    route_horizon = draw(st.sampled_from([0, 0, 1, 3, 12, 31]))
    return (state, view, frame_shape, draw(st.integers(1, 4)), draw(st.integers(1, 30)), route_horizon,
            draw(st.booleans()), int(rng.integers(2**31)))
