"""The compiled kernel's array layout: the rows of its per-AMR, per-task, incident and scratch arrays, the
slots of its scalar array, its status codes and the state codes it compiles in (:mod:`.std_kernel` runs on them;
:mod:`.kernel` builds and reads them). Plain Python: importing it does not import numba."""

from __future__ import annotations

from warehouse_marl.core.config import CONTACT_MODES
from warehouse_marl.core.types import AmrState

# Rows of the per-AMR state array (int64, (AMR_ROWS, n)).
(CELL, STATE, TASK, IDX, HANDLE, HOLD, PARKED, MOVED, HELD, LENGTH, NEW_ROUTE, IDLE_BEFORE, BROKEN_UNTIL,
 RESUME) = range(14)
AMR_ROWS = 14
# Slots of the scalar array (int64): inputs, and outputs written back. The lifelong ones: P_REVEALED tasks known
# (ids below it), of P_TOTAL the replication can reveal; P_POOL: a delivery reveals the next task; P_HORIZON (-1:
# a batch) and P_MAX_VISIBLE (-1: all); P_FIRST_OPEN: no task below it is unassigned (STD's scan starts there);
# P_NEXT_INCIDENT of P_NUM_INCIDENTS in the incident schedule; P_RELEASE: on_breakdown="release"; P_BROKEN: AMRs
# stopped now; P_DENSE: the route table is dense (else the kernel searches routes: :func:`bfs`).
(P_SUBSTEP, P_BOUNDARY_DONE, P_SPEED, P_LOAD, P_UNLOAD, P_MAX_STEPS, P_HOLD_STEPS, P_HOLDERS_ALL, P_HANDLING_MODE,
 P_PARKED_MODE, P_UNIT_AMR, P_WIDTH, P_TRAFFIC, P_CONTACTS, P_DELIVERED, P_UNASSIGNED, P_QUEUE_LEN, P_DONE,
 P_TRUNCATED, P_STATUS, P_STOP, P_REVEALED, P_TOTAL, P_POOL, P_HORIZON, P_MAX_VISIBLE, P_FIRST_OPEN,
 P_NEXT_INCIDENT, P_NUM_INCIDENTS, P_RELEASE, P_DENSE, P_BROKEN) = range(32)
NUM_PARAMS = 32
# Rows of the scratch array of a map without a dense route table (int32, (SCRATCH_ROWS, num_cells + 1)): a
# breadth-first search's distances, the stamp of the search that labelled each cell (the last search's stamp in
# the extra column of this row), and its queue. Searches label afresh without clearing: a cell is labelled if its
# stamp is the last search's, so kernel states may share one scratch array (not at the same time).
S_DIST, S_SEEN, S_ORDER = range(3)
SCRATCH_ROWS = 3
# Rows of the per-task array (int64, (TASK_ROWS, M)).
T_PICKUP, T_DROPOFF, T_DELIVERY, T_DISPATCH, T_RELEASE = range(5)
TASK_ROWS = 5
# Rows of the incident schedule (int64, (INCIDENT_ROWS, K)), sorted by start then AMR (``streams.Disruptions``).
I_START, I_AMR, I_END, I_BREAKDOWN = range(4)
INCIDENT_ROWS = 4
MODES = CONTACT_MODES  # contact mode codes: their index
STATUS_DONE = 0  # the replication ended (delivered or truncated)
STATUS_FALLBACK = 1  # a goal outside the dense table, or unreachable: the caller runs the Python path instead
STATUS_REQUEST = 2  # stopped at a dispatch request (``P_STOP``): ``queue[0]`` asks, at boundary ``P_SUBSTEP / speed``

# AmrState values, as module constants (numba compiles globals in as constants)
_IDLE, _TO_PICKUP, _LOADING, _CARRYING, _UNLOADING, _PARKED, _BROKEN = (int(s) for s in (
    AmrState.IDLE, AmrState.TO_PICKUP, AmrState.LOADING, AmrState.CARRYING, AmrState.UNLOADING, AmrState.PARKED,
    AmrState.BROKEN))
