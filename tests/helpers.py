"""Small helpers shared by several test modules: inline maps, folder snapshots, a deterministic policy.

Import them as ``from tests.helpers import grid`` (``tests`` is a package, so
pytest puts the repository root on ``sys.path``). Fixtures live in
``tests/conftest.py``; Hypothesis strategies in ``tests/strategies.py``;
naive reference implementations in ``tests/reference/``.
"""

from __future__ import annotations

from pathlib import Path

from warehouse_marl.core import Decision, DispatchRequest, WarehouseMap, parse_map
from warehouse_marl.core.dispatch_state import DispatchState
from warehouse_marl.envs.dispatch import DispatchEnv

REPO_ROOT = Path(__file__).resolve().parents[1]


def map_text(*rows: str, name: str = "t", source: str = "test", notes: str = "test") -> str:
    """A map file's text: the three header lines, a blank line, then ``rows`` (see ``maps/README.md``)."""
    return f"name: {name}\nsource: {source}\nnotes: {notes}\n\n" + "\n".join(rows) + "\n"


def grid(*rows: str) -> WarehouseMap:
    """A map parsed from grid rows, e.g. ``grid("#####", "#S.D#", "#####")`` (header added)."""
    return parse_map(map_text(*rows))


TINY_ROWS = (
    "##########",
    "#S..S..S.#",
    "#........#",
    "#.##..##.#",
    "#........#",
    "#D......D#",
    "##########",
)
"""A 7 x 10 map with 3 shelves and 2 docks: big enough for 2 AMRs to meet, small enough for fast harness tests."""


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (names relative to it, temporary files included) and its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


class Deterministic:
    """A deterministic policy that is not STD: a task and sometimes waypoints, from the request alone."""

    def __call__(self, request: DispatchRequest):
        k = (request.time * 7 + request.amr * 3 + len(request.tasks)) % len(request.tasks)
        task = int(request.tasks.ids[k])
        if (request.time + request.amr) % 3 == 0:
            wmap = request.map
            cell = wmap.start_cells[(request.time * 13) % len(wmap.start_cells)]
            return Decision(task, [tuple(int(v) for v in wmap.rc(cell))])
        return task


# --------------------------------------------------------------------------- the dispatching-agent env
OPEN = grid(
    ".....",
    ".S.D.",
    ".....",
)  # no walls: the border is the edge of the map


def env_on(wmap, agent, pickups, amrs=(), pickup_tasks=None, **kwargs):
    """A custom-map ``DispatchEnv`` reset to a hand-made state (``(row, col)`` cells).

    Args:
        wmap: The map.
        agent: The dispatching agent's cell.
        pickups: The pickup cells it may go to.
        amrs: Per active AMR, its current cell followed by the cells of its route ahead.
        pickup_tasks: Optional task id per pickup.
        **kwargs: More ``DispatchEnv`` arguments.

    Returns:
        ``(env, obs, info)`` after the reset.
    """
    env = DispatchEnv(wmap=wmap, num_amrs=len(amrs) + 1, **kwargs)
    state = DispatchState.from_cells(wmap, agent, pickups, amrs, pickup_tasks)
    obs, info = env.reset(seed=0, options={"state": state})
    return env, obs, info


class KernelSpy:
    """Stands for the compiled kernel module (``warehouse_marl.core.kernel._kernel``), counting its ``run`` calls."""

    def __init__(self, kernel) -> None:
        self.kernel, self.calls = kernel, 0

    def __getattr__(self, name):
        return getattr(self.kernel, name)

    def run(self, *args):
        self.calls += 1
        return self.kernel.run(*args)

