"""The simulator core: maps, routes and the discrete-time warehouse simulation.

Depends on numpy alone; the environments, policies and CLI are layers on top.
"""

from warehouse_marl.core.config import SimConfig, TrafficRules
from warehouse_marl.core.grid import DOCK, FLOOR, GLYPHS, OBSTACLE, SHELF, MapError, WarehouseMap, load_map, parse_map
from warehouse_marl.core.mission import Mission, Solution, makespan_of, mission_at, solve, work_bound
from warehouse_marl.core.routing import RouteBudgetError, RouteTable, bfs_fields
from warehouse_marl.core.sim import (
    AmrState,
    Decision,
    DispatchRequest,
    InvalidDecision,
    Metrics,
    Simulation,
    TaskKind,
    TaskSet,
    draw_starts,
    fork_count,
    generate_tasks,
    replication_streams,
    route_table,
)

__all__ = [
    "DOCK", "FLOOR", "GLYPHS", "OBSTACLE", "SHELF",
    "AmrState", "Decision", "DispatchRequest", "InvalidDecision", "MapError", "Metrics", "Mission", "RouteBudgetError",
    "RouteTable",
    "SimConfig", "Simulation", "Solution", "TaskKind", "TaskSet", "TrafficRules", "WarehouseMap",
    "bfs_fields", "draw_starts", "fork_count", "generate_tasks", "load_map", "makespan_of",
    "mission_at", "parse_map", "replication_streams", "route_table", "solve", "work_bound",
]
