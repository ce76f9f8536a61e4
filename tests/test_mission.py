"""The traffic-free mission model (``warehouse_marl.core.mission``), its solver and the subset algebra under it.

``solve`` must match a brute force over every assignment and order on small
missions from grid points (and on arbitrary matrices, which take its
fallback), ``work_bound`` and the greedy plan must bracket the optimum, and bad
input must be refused with a message naming the field.
"""

from __future__ import annotations

import functools
import itertools
import math
import operator

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.reference.mission import brute_force_makespan, sequence_end
from tests.strategies import examples
from warehouse_marl.core import mission as mission_module
from warehouse_marl.core import mission_solver, subsets
from warehouse_marl.core.mission import Mission, Solution, greedy_plan, makespan_of, work_bound
from warehouse_marl.core.mission_solver import MAX_SOLVE_TASKS, solve

SPEED = 4  # cells per step, as in the paper
SETTINGS = settings(max_examples=examples(60), deadline=None, suppress_health_check=[HealthCheck.too_slow])


def steps(cells: np.ndarray) -> np.ndarray:
    """Travel steps for distances in cells: ``ceil(cells / SPEED)``."""
    return -(-cells // SPEED)


def manhattan(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(len(a), len(b))`` Manhattan distances between ``(row, col)`` points."""
    return np.abs(a[:, None, :] - b[None, :, :]).sum(axis=-1)


def grid_mission(starts, pickups, dropoffs, avail, floor=0) -> Mission:
    """The mission of AMRs at ``starts`` and tasks ``pickups[j] -> dropoffs[j]`` on an open grid."""
    starts, pickups, dropoffs = (np.asarray(p, dtype=np.int64).reshape(-1, 2) for p in (starts, pickups, dropoffs))
    carry = np.abs(pickups - dropoffs).sum(axis=-1)
    return Mission(avail=np.asarray(avail, dtype=np.int64), lead=steps(manhattan(starts, pickups)),
                   between=steps(manhattan(dropoffs, pickups)), service=30 + steps(carry), floor=floor)


@st.composite
def grid_missions(draw, max_tasks: int = 6, max_amrs: int = 3) -> Mission:
    """Missions from random points on a small grid, with random availability times and floor."""
    num_tasks = draw(st.integers(0, max_tasks))
    num_amrs = draw(st.integers(1, max_amrs))
    cells = st.tuples(st.integers(0, 9), st.integers(0, 13))
    starts = draw(st.lists(cells, min_size=num_amrs, max_size=num_amrs))
    pickups = draw(st.lists(cells, min_size=num_tasks, max_size=num_tasks))
    dropoffs = draw(st.lists(cells, min_size=num_tasks, max_size=num_tasks))
    avail = draw(st.lists(st.integers(0, 40), min_size=num_amrs, max_size=num_amrs))
    floor = draw(st.one_of(st.just(0), st.integers(0, 150)))
    return grid_mission(starts, pickups, dropoffs, avail, floor)


@st.composite
def any_missions(draw, max_tasks: int = 6, max_amrs: int = 3) -> Mission:
    """Missions with arbitrary non-negative matrices: no triangle inequality, so costs need not be monotone."""
    num_tasks = draw(st.integers(1, max_tasks))
    num_amrs = draw(st.integers(1, max_amrs))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    return Mission(avail=rng.integers(0, 30, num_amrs), lead=rng.integers(0, 60, (num_amrs, num_tasks)),
                   between=rng.integers(0, 60, (num_tasks, num_tasks)), service=rng.integers(0, 20, num_tasks),
                   floor=int(rng.integers(0, 40)))


def random_grid_mission(seed: int, num_tasks: int, num_amrs: int, size: int = 60) -> Mission:
    """A mission from uniform random points on a ``size x size`` grid, all AMRs free at 0."""
    rng = np.random.default_rng(seed)
    points = rng.integers(0, size, (num_amrs + 2 * num_tasks, 2))
    return grid_mission(points[:num_amrs], points[num_amrs:num_amrs + num_tasks], points[num_amrs + num_tasks:],
                        np.zeros(num_amrs, dtype=np.int64))


def check_solution(mission: Mission, solution: Solution, optimum: int) -> None:
    """``solution`` is optimal, proven, and its plan achieves ``optimum``."""
    assert solution.makespan == optimum
    assert solution.optimal and solution.bound == optimum
    assert makespan_of(mission, solution.plan) == optimum
    assert len(solution.plan) == mission.num_amrs


# --- exactness against brute force -------------------------------------------------------------------


@SETTINGS
@given(grid_missions())
def test_solve_matches_brute_force_on_grid_missions(mission):
    optimum = brute_force_makespan(mission)
    check_solution(mission, solve(mission), optimum)
    assert work_bound(mission) <= optimum <= makespan_of(mission, greedy_plan(mission))


def test_solve_matches_brute_force_on_six_task_missions():
    # Hypothesis favours small missions; these all have six tasks and most need the search (bound < greedy).
    searched = 0
    for seed in range(30):
        rng = np.random.default_rng(seed)
        num_amrs = 1 + seed % 3
        points = rng.integers(0, 12, (num_amrs + 12, 2))
        mission = grid_mission(points[:num_amrs], points[num_amrs:num_amrs + 6], points[num_amrs + 6:],
                               rng.integers(0, 40, num_amrs), floor=int(rng.integers(0, 60)))
        optimum = brute_force_makespan(mission)
        check_solution(mission, solve(mission), optimum)
        searched += work_bound(mission) < makespan_of(mission, greedy_plan(mission))
    assert searched >= 15


@SETTINGS
@given(any_missions())
def test_solve_matches_brute_force_without_the_triangle_inequality(mission):
    optimum = brute_force_makespan(mission)
    check_solution(mission, solve(mission), optimum)
    assert work_bound(mission) <= optimum <= makespan_of(mission, greedy_plan(mission))


@SETTINGS
@given(grid_missions(max_tasks=9, max_amrs=4))
def test_grid_missions_obey_the_triangle_inequality_and_have_monotone_costs(mission):
    # The docstring's proof: shortest-path distances with ceil give monotone costs, so the fast test applies.
    assert mission_solver._obeys_triangle(mission)
    table = mission_solver._SequenceTable(mission, math.inf)
    assert mission_solver._is_monotone(table.amr_costs(mission))


@pytest.mark.parametrize(("seed", "num_tasks", "num_amrs"), [(0, 10, 3), (1, 11, 4), (2, 9, 2), (3, 12, 5)])
def test_union_counting_and_disjoint_fallback_agree_on_larger_missions(seed, num_tasks, num_amrs, monkeypatch):
    mission = random_grid_mission(seed, num_tasks, num_amrs)
    fast = solve(mission)
    monkeypatch.setattr(mission_solver, "_obeys_triangle", lambda mission: False)
    monkeypatch.setattr(mission_solver, "_is_monotone", lambda costs: False)
    check_solution(mission, solve(mission), fast.makespan)
    assert fast.optimal and makespan_of(mission, fast.plan) == fast.makespan


def test_sequence_table_rows_are_the_best_orders():
    mission = random_grid_mission(7, 6, 2)
    table = mission_solver._SequenceTable(mission, math.inf)
    costs = table.amr_costs(mission)
    for amr in range(2):
        for subset in range(1, 1 << 6):
            tasks = [j for j in range(6) if subset >> j & 1]
            best = min(sequence_end(mission, amr, order) for order in itertools.permutations(tasks))
            assert costs[amr, subset] == best
            assert sequence_end(mission, amr, table.best_order(mission, amr, subset)) == best


# --- the pieces -------------------------------------------------------------------------------------


def reachable_covers(families: np.ndarray) -> bool:
    """Whether one member of each family can cover all tasks, by walking the covered sets."""
    full = families.shape[1] - 1
    covered = {0}
    for family in families:
        covered = {done | member for done in covered for member in np.flatnonzero(family)}
    return full in covered


def down_closed(generators: np.ndarray, num_tasks: int) -> np.ndarray:
    """``(2**num_tasks,) bool``: every subset of some generator."""
    subsets = np.arange(1 << num_tasks)
    family = np.zeros(1 << num_tasks, dtype=bool)
    for g in generators:
        family |= (subsets & ~g) == 0
    return family


@settings(max_examples=examples(40), deadline=None)
@given(st.integers(3, 5), st.integers(1, 20), st.integers(0, 2**32 - 1), st.booleans())
def test_has_cover_is_exact_with_many_families(num_tasks, num_families, seed, small_capacity):
    # With 17+ families the count passes 2**64 and the primes decide; a small capacity forces merges.
    rng = np.random.default_rng(seed)
    families = np.stack([down_closed(rng.integers(0, 1 << num_tasks, rng.integers(1, 3)), num_tasks)
                         for _ in range(num_families)])
    odd = np.array([(num_tasks - bin(s).count("1")) & 1 for s in range(1 << num_tasks)], dtype=bool)
    original = subsets._COUNT_CAPACITY
    try:
        if small_capacity:
            subsets._COUNT_CAPACITY = 2**64
        assert subsets.has_cover(families, odd) == reachable_covers(families)
    finally:
        subsets._COUNT_CAPACITY = original


def test_counting_moduli_are_distinct_primes():
    primes = subsets._PRIMES
    assert len(set(primes)) == len(primes)
    divisors = np.arange(2, math.isqrt(max(primes)) + 1)
    for p in primes:
        assert p < 2**31 and np.all(p % divisors != 0)


@settings(max_examples=examples(40), deadline=None)
@given(st.integers(0, 5), st.integers(0, 2**32 - 1))
def test_subset_algebra_matches_brute_force(num_items, seed):
    rng = np.random.default_rng(seed)
    full = 1 << num_items
    first, second = rng.random(full) < 0.3, rng.random(full) < 0.3
    popcount = np.array([bin(s).count("1") for s in range(full)], dtype=np.uint8)
    unions, disjoint = np.zeros(full, dtype=bool), np.zeros(full, dtype=bool)
    for a in np.flatnonzero(first).tolist():
        for b in np.flatnonzero(second).tolist():
            unions[a | b] = True
            disjoint[a | b] |= not a & b
    np.testing.assert_array_equal(subsets.union_compose(first, second), unions)
    np.testing.assert_array_equal(subsets.disjoint_compose(first, second, popcount), disjoint)
    values = rng.integers(-5, 5, full)
    np.testing.assert_array_equal(subsets.mobius(subsets.zeta(values.copy())), values)
    mask = int(rng.integers(0, full))
    assert sorted(subsets.submasks(mask).tolist()) == [s for s in range(full) if s & ~mask == 0]
    families = rng.random((3, full)) < 0.4
    chain = subsets.split_chain(families, popcount)
    if chain[0][-1]:
        parts = subsets.split_cover(families, chain, popcount)
        assert all(families[k][part] for k, part in enumerate(parts))
        assert sum(parts) == full - 1 and functools.reduce(operator.or_, parts) == full - 1  # disjoint, covering


@settings(max_examples=examples(60), deadline=None)
@given(st.integers(1, 5), st.integers(0, 3), st.integers(0, 2**32 - 1))
def test_min_cost_assignment_matches_brute_force(rows, extra_cols, seed):
    cost = np.random.default_rng(seed).integers(0, 50, (rows, rows + extra_cols))
    choice = mission_module._min_cost_assignment(cost)
    assert len(set(choice.tolist())) == rows
    columns = itertools.permutations(range(cost.shape[1]), rows)
    best = min(sum(cost[r, c] for r, c in enumerate(cols)) for cols in columns)
    assert cost[np.arange(rows), choice].sum() == best


def test_work_bound_parts():
    # Two AMRs free at 0 next to two far-apart long tasks: (b), the latest task's earliest delivery, is tight.
    mission = Mission(avail=[0, 0], lead=[[0, 50], [50, 0]], between=[[0, 50], [50, 0]], service=[100, 90])
    assert work_bound(mission) == 100 == solve(mission).makespan
    # One AMR, three tasks in a line: (c), empty travel plus service, is tight.
    mission = Mission(avail=[5], lead=[[1, 2, 3]], between=[[0, 1, 2], [1, 0, 1], [2, 1, 0]], service=[10, 10, 10])
    assert work_bound(mission) == 5 + 1 + 30 + 2 == solve(mission).makespan
    # The floor dominates.
    assert work_bound(Mission(avail=[0], lead=[[1]], between=[[0]], service=[2], floor=99)) == 99


def test_greedy_plan_is_a_deterministic_valid_plan():
    mission = random_grid_mission(11, 15, 4)
    plan = greedy_plan(mission)
    assert plan == greedy_plan(mission)
    assert sorted(itertools.chain(*plan)) == list(range(15))
    assert makespan_of(mission, plan) >= work_bound(mission)


# --- edge cases ------------------------------------------------------------------------------------


def test_no_tasks():
    mission = Mission(avail=[3, 4], lead=np.zeros((2, 0), dtype=np.int64), between=np.zeros((0, 0), dtype=np.int64),
                      service=np.zeros(0, dtype=np.int64), floor=17)
    solution = solve(mission)
    assert (solution.makespan, solution.bound, solution.plan, solution.optimal) == (17, 17, ((), ()), True)
    assert work_bound(mission) == 17 == makespan_of(mission, ((), ()))
    assert greedy_plan(mission) == ((), ())


def test_one_amr_takes_the_best_order():
    mission = random_grid_mission(5, 7, 1)
    check_solution(mission, solve(mission), brute_force_makespan(mission))


def test_tasks_at_the_amrs_positions():
    # Each AMR stands on a pickup (lead 0); the idle AMR contributes nothing.
    mission = grid_mission(starts=[(0, 0), (5, 5), (9, 9)], pickups=[(0, 0), (5, 5)], dropoffs=[(0, 4), (5, 1)],
                           avail=[0, 2, 0])
    assert mission.lead[0, 0] == 0 and mission.lead[1, 1] == 0
    solution = solve(mission)
    assert solution.makespan == max(0 + 31, 2 + 31) == brute_force_makespan(mission)
    assert solution.plan[2] == ()


# --- time limits -----------------------------------------------------------------------------------


@pytest.mark.parametrize("time_limit", [0.0, 1e-4])
def test_tiny_time_limit_still_returns_a_valid_plan(time_limit):
    mission = random_grid_mission(1, 16, 4)
    solution = solve(mission, time_limit=time_limit)
    assert makespan_of(mission, solution.plan) == solution.makespan
    assert solution.bound <= solution.makespan
    assert solution.optimal == (solution.bound == solution.makespan)
    assert work_bound(mission) <= solution.bound
    exact = solve(mission)
    assert solution.bound <= exact.makespan <= solution.makespan


# --- bad input -------------------------------------------------------------------------------------


def good_fields() -> dict:
    return dict(avail=np.array([0, 3]), lead=np.array([[1, 2, 3], [3, 2, 1]]),
                between=np.array([[0, 1, 2], [1, 0, 1], [2, 1, 0]]), service=np.array([30, 31, 32]), floor=0)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("avail", np.array([[0, 3]])),
        ("avail", np.array([], dtype=np.int64)),
        ("avail", np.array([0, -1])),
        ("avail", np.array([0.0, 3.0])),
        ("lead", np.array([1, 2, 3])),
        ("lead", np.array([[1, 2, 3]])),
        ("lead", np.array([[1, 2, -3], [3, 2, 1]])),
        ("between", np.array([[0, 1], [1, 0]])),
        ("between", np.array([[0, 1, 2], [1, 0, -1], [2, 1, 0]])),
        ("service", np.array([30, 31])),
        ("service", np.array([30, -31, 32])),
        ("service", np.array([30.5, 31, 32])),
        ("service", np.array([True, False, True])),
        ("service", np.array([30, 2**41, 32])),
        ("floor", -1),
        ("floor", 2.5),
    ],
)
def test_bad_mission_fields_are_refused_by_name(field, value):
    fields = good_fields()
    fields[field] = value
    with pytest.raises(ValueError, match=f"Mission.{field}"):
        Mission(**fields)


def test_mission_arrays_are_read_only_copies():
    fields = good_fields()
    fields["between"][1, 1] = -5  # the diagonal is unused: ignored, stored as 0
    mission = Mission(**fields)
    fields["lead"][0, 0] = 99
    assert mission.lead[0, 0] == 1 and mission.between[1, 1] == 0
    for name in ("avail", "lead", "between", "service"):
        array = getattr(mission, name)
        assert array.dtype == np.int64 and not array.flags.writeable


def test_too_many_tasks_for_solve():
    n = MAX_SOLVE_TASKS + 1
    mission = Mission(avail=[0], lead=np.ones((1, n), dtype=np.int64), between=np.ones((n, n), dtype=np.int64),
                      service=np.ones(n, dtype=np.int64))
    with pytest.raises(ValueError, match=r"Mission.service has 23 tasks.*at most 22.*GiB"):
        solve(mission)
    assert work_bound(mission) <= makespan_of(mission, greedy_plan(mission))  # the rest works at any size


def test_negative_time_limit_is_refused():
    with pytest.raises(ValueError, match="time_limit"):
        solve(Mission(**good_fields()), time_limit=-1.0)


@pytest.mark.parametrize(
    ("plan", "message"),
    [
        (((0, 1, 2),), "one entry per AMR"),
        (((0, 1), (1, 2)), "task 1 more than once"),
        (((0,), (2,)), r"leaves out tasks \[1\]"),
        (((0, 1), (2, 3)), "names task 3"),
        (((0, 1), (2.0,)), "not a task id"),
    ],
)
def test_bad_plans_are_refused(plan, message):
    with pytest.raises(ValueError, match=message):
        makespan_of(Mission(**good_fields()), plan)
