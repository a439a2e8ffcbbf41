"""Structure-of-arrays fleet state: one row per driver, the row index never changes.

A driver keeps its row for the whole run. Its SUMO vehicle may be removed after a crash and
re-inserted later under a new SUMO id; ``active`` says whether a vehicle is on the network now.
Missing values are NaN (or -1 for integer indices) with ``active``/``has_leader`` as masks.

Conventions (converted from SUMO's once, in :mod:`cosim.sumo_bridge`):
- ``pos``: lane position of the front bumper, m (SUMO's ``getLanePosition``);
- ``x``, ``y``: front-bumper position in the network's plane, m;
- ``heading``: radians, counter-clockwise from the +x axis (SUMO: degrees clockwise from north);
- ``gap``: net bumper-to-bumper gap to the leader, m (SUMO's ``getLeader`` gap plus the
  follower's minGap); ``inf`` where there is no leader within the look-ahead distance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class FleetState:
    """Per-step state of every driver row (n,)."""

    n: int
    active: np.ndarray = field(init=False)  # bool: the vehicle is on the network
    pending: np.ndarray = field(init=False)  # bool: added to SUMO, waiting for its insertion
    wrecked: np.ndarray = field(init=False)  # bool: crashed, blocking, waiting for removal
    lane: np.ndarray = field(init=False)  # int: index into the bridge's lane table, -1 inactive
    pos: np.ndarray = field(init=False)  # m, front bumper along the lane
    speed: np.ndarray = field(init=False)  # m/s
    accel: np.ndarray = field(init=False)  # m/s^2
    x: np.ndarray = field(init=False)  # m
    y: np.ndarray = field(init=False)  # m
    heading: np.ndarray = field(init=False)  # rad
    curvature: np.ndarray = field(init=False)  # 1/m, of the lane at the vehicle (left turn > 0)
    leader: np.ndarray = field(init=False)  # int row of the leader, -1 none
    gap: np.ndarray = field(init=False)  # m, net gap to the leader, inf none
    leader_speed: np.ndarray = field(init=False)  # m/s, NaN none
    odometer: np.ndarray = field(init=False)  # m driven since the start (all lives of the driver)
    last_lane_change: np.ndarray = field(init=False)  # s, time of the last lane change, -inf never

    def __post_init__(self) -> None:
        n = self.n
        self.active = np.zeros(n, bool)
        self.pending = np.zeros(n, bool)
        self.wrecked = np.zeros(n, bool)
        self.lane = np.full(n, -1, np.int64)
        self.pos = np.full(n, np.nan)
        self.speed = np.zeros(n)
        self.accel = np.zeros(n)
        self.x = np.full(n, np.nan)
        self.y = np.full(n, np.nan)
        self.heading = np.full(n, np.nan)
        self.curvature = np.zeros(n)
        self.leader = np.full(n, -1, np.int64)
        self.gap = np.full(n, np.inf)
        self.leader_speed = np.full(n, np.nan)
        self.odometer = np.zeros(n)
        self.last_lane_change = np.full(n, -np.inf)

    @property
    def has_leader(self) -> np.ndarray:
        return self.leader >= 0
