"""The robots of :class:`robolab.envs.team_cleaner.TeamCleanerEnv`: their MuJoCo objects and
the counting of their contacts (walls, obstacles and each other)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

__all__ = ["MAX_ROBOTS", "ROBOT_COLORS", "ContactCounter", "TeamRobot"]

MAX_ROBOTS = 4
# Each robot's trail and lid colour (orange, green, magenta, cyan): apart on the floor's beige.
ROBOT_COLORS = ((1.0, 0.45, 0.1), (0.15, 0.75, 0.25), (0.85, 0.2, 0.75), (0.1, 0.7, 0.9))
# A contact counts when it begins after this long without one (Cleaner's rule), so a bumper
# rattling against a wall or a teammate counts once.
QUIET_SECONDS = 0.25
_NEVER = 10**9  # steps since the last contact, before the first


class TeamRobot:
    """One robot of the team model, by its prefix ``robot{i}/``: ids and addresses resolved once."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, i: int, rangefinders: int):
        p = f"robot{i}/"
        self.body = model.body(p + "robot").id
        self.bumper = model.geom(p + "body").id
        root = model.joint(p + "root").id
        self.qpos = int(model.jnt_qposadr[root])
        self.qvel = int(model.jnt_dofadr[root])
        self.ctrl = (model.actuator(p + "left_motor").id, model.actuator(p + "right_motor").id)
        sensors = [model.sensor(f"{p}range_{k}").id for k in range(rangefinders)]
        self.range_adr = np.array([model.sensor_adr[s] for s in sensors])
        self.range_sigma = np.array([model.sensor_noise[s] for s in sensors])
        self.xfrc = data.xfrc_applied[self.body]
        self.parking = (float(model.body_pos[self.body][0]), float(model.body_pos[self.body][1]))


class ContactCounter:
    """The team's bumper contacts, step by step: which bumpers touch anything now, which pairs
    of robots touch each other now, and the contacts begun so far per robot (all, and with
    teammates; a robot-robot contact is counted for both robots)."""

    def __init__(self, model: mujoco.MjModel, robots: list[TeamRobot], dt: float) -> None:
        self.k = len(robots)
        # geom -> robot index, for telling robot-robot contacts from wall contacts.
        self._geom_robot = np.full(model.ngeom, -1, dtype=np.intp)
        for i, robot in enumerate(robots):
            for g in range(model.ngeom):
                if model.body_rootid[model.geom_bodyid[g]] == robot.body:
                    self._geom_robot[g] = i
        self._bumper_robot = {robot.bumper: i for i, robot in enumerate(robots)}
        self._quiet = max(1, math.ceil(QUIET_SECONDS / dt - 1e-9))
        self.reset()

    def reset(self) -> None:
        k = self.k
        self.collisions = [0] * k
        self.robot_collisions = [0] * k
        self.mates: list[list[int]] = [[] for _ in range(k)]  # whom each bumper touches now
        self._free_steps = [_NEVER] * k
        self._pair_free: dict[tuple[int, int], int] = {}

    def update(self, data: mujoco.MjData) -> list[bool]:
        """Count this step's contacts; returns, per robot, whether its bumper touches anything."""
        k = self.k
        touching = [False] * k
        pairs = set()
        for c in range(data.ncon):
            g1, g2 = int(data.contact[c].geom1), int(data.contact[c].geom2)
            for g, other in ((g1, g2), (g2, g1)):
                i = self._bumper_robot.get(g)
                if i is None:
                    continue
                touching[i] = True
                j = int(self._geom_robot[other])
                if j >= 0 and j != i:
                    pairs.add((min(i, j), max(i, j)))
        quiet = self._quiet
        for i in range(k):
            if touching[i]:
                if self._free_steps[i] >= quiet:
                    self.collisions[i] += 1
                self._free_steps[i] = 0
            else:
                self._free_steps[i] += 1
        for i, j in [(a, b) for a in range(k) for b in range(a + 1, k)]:
            free = self._pair_free.get((i, j), _NEVER)
            if (i, j) in pairs:
                if free >= quiet:
                    self.robot_collisions[i] += 1
                    self.robot_collisions[j] += 1
                self._pair_free[(i, j)] = 0
            else:
                self._pair_free[(i, j)] = free + 1
        self.mates = [[j for j in range(k) if (min(i, j), max(i, j)) in pairs] for i in range(k)]
        return touching
