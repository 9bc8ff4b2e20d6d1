"""Tile moves of the cleaner (``action_type="tiles"``): the closed-loop move controller, run
one control tick at a time, and its kinematic twin without physics.

One piece for the single cleaner (:class:`robolab.envs.cleaner.CleanerEnv`) and the team
(:class:`robolab.envs.team_tiles.TeamCleanerTilesEnv`, whose robots' controllers tick
together): :class:`TileMove` says what to command at each tick from the pose it is given;
the env runs the physics, tells it of a bumper contact towards the target
(:func:`bumper_blocked_towards`) and reads ``reached`` at the end. :func:`kinematic_move`
is the same move's outcome and duration without physics, from the clock constants measured
in MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco

from robolab.envs.room import RoomFrame
from robolab.geometry import wrap_angle
from robolab.layouts import Layout, Tile

__all__ = [
    "CARDINALS",
    "KINEMATIC_BUMP_S",
    "KINEMATIC_MOVE_S",
    "KINEMATIC_REFUSE_S",
    "PUSH_S",
    "TILE_MOVES",
    "KinematicMove",
    "TileMove",
    "bumper_blocked_towards",
    "clamp",
    "kinematic_move",
    "tile_target",
]

# Drive to a neighbour tile, named relative to the robot's heading.
TILE_MOVES = ("forward", "left", "right", "back")
CARDINALS = (0.0, math.pi / 2, math.pi, -math.pi / 2)  # east, north, west, south
# dynamics="kinematic": what a tile move takes in MuJoCo, measured with the tile-move controller
# on empty-10x10 (900 random moves; sd 0.02-0.09 s): straight on 1.26-1.30 s, a quarter turn
# and on 1.77 s, a half turn and on 2.27 s; into a wall 0.39 s ahead, 0.94 s after a turn.
# At the 10 ms physics steps (`python benchmarks/cleaner.py --only tile-clock
# --tile-clock-moves 600`, sd 0.02-0.1 s): 1.281, 1.768, 1.769, 2.263 s; into a wall 0.42 s
# ahead, 0.99-1.01 s after a quarter turn (no half turn into a wall drawn; kept at 1.45 s).
KINEMATIC_MOVE_S = {0: 1.28, 1: 1.77, 2: 1.77, 3: 2.27}
KINEMATIC_BUMP_S = {0: 0.4, 1: 1.0, 2: 1.0, 3: 1.45}
# Refused (off the map, out through the entrance): the turn to face it and 0.25 s standing,
# measured on seed-room-a's entrance: 0.30-0.35 s ahead, 1.2 s a quarter turn, 1.85 s a half
# (1.95 s at 10 ms; the other refusals were measured at 5 ms).
KINEMATIC_REFUSE_S = {0: 0.3, 1: 1.2, 2: 1.2, 3: 1.95}
# Push tiles (30 N), measured on seed-room-wind's four from every side: onto one 0.7 s
# (reached anywhere on it); off it with the push 0.35-0.5 s straight on, 0.6 s after a turn;
# across it 3.35-3.65 s straight on, 2.3 s after a turn; against it never (the 4 s time-out);
# into a wall 2.85-4.4 s.
PUSH_S: dict = {
    "onto": 0.7,
    ("along", "straight"): 0.45,
    ("along", "turn"): 0.6,
    ("across", "straight"): 3.5,
    ("across", "turn"): 2.3,
    "against": 4.0,
    "wall": 3.5,
}
_STEPS = ((0, 1), (-1, 0), (0, -1), (1, 0))  # (d_row, d_col) of each cardinal heading


def clamp(value: float, low: float, high: float) -> float:
    """``value`` limited to [low, high]: np.clip's result for a float, without its overhead
    (the controllers call it every control step)."""
    return low if value < low else high if value > high else value


def tile_target(tile: Tile, heading: int, move: int) -> tuple[Tile, int]:
    """The tile ``TILE_MOVES[move]`` leads to from ``tile`` for a robot whose moves are
    relative to cardinal ``heading`` (0 east, 1 north, 2 west, 3 south), and the heading it
    then faces."""
    heading = (heading + (0, 1, 3, 2)[move]) % 4
    dr, dc = _STEPS[heading]
    return (tile[0] + dr, tile[1] + dc), heading


class TileMove:
    """One tile move from ``tile`` to the centre of the neighbour ``target`` (cardinal
    ``heading``), as a controller ticked once per control step of ``dt`` seconds.

    Driving: turn in place while the target is more than 0.6 rad off, otherwise full speed
    with proportional steering (:class:`robolab.controllers.TileWalkFollower`'s law); done
    within 6 cm of the centre without braking (a push tile: anywhere on it); after 4 s in
    any case. :meth:`bump` (a bumper contact towards the target) turns it into reversing to
    ``tile``'s centre (at most 2 s). ``refuse=True`` (a target off the map, or one a
    teammate holds): turn in place to face ``heading`` (at most 2 s), then stand 0.25 s.

    :meth:`command` takes the pose the robot acts on and its yaw rate and returns the
    forward speed (m/s) and yaw rate (rad/s) to command for the next control step, or None
    when the move is over; ``reached`` then says whether it ended on ``target``.
    """

    __slots__ = (
        "_left",
        "_phase",
        "_push",
        "_rx",
        "_ry",
        "_tx",
        "_ty",
        "_yaw",
        "dt",
        "frame",
        "heading",
        "reached",
        "target",
        "tile",
    )

    def __init__(
        self,
        frame: RoomFrame,
        tile: Tile,
        target: Tile,
        heading: int,
        dt: float,
        *,
        refuse: bool = False,
    ) -> None:
        self.frame, self.tile, self.target, self.heading, self.dt = (
            frame,
            tile,
            target,
            heading,
            dt,
        )
        self.reached = False
        self._yaw = CARDINALS[heading]
        self._rx, self._ry = frame.center(tile)
        if refuse:
            self._phase, self._left = "turn", max(1, int(2.0 / dt))
            self._tx = self._ty = 0.0
            self._push = False
        else:
            self._phase, self._left = "drive", max(1, int(4.0 / dt))
            self._tx, self._ty = frame.center(target)
            # A push tile pushes the robot off its centre: arriving on it anywhere will do.
            self._push = frame.layout.push(target) is not None

    @property
    def driving(self) -> bool:
        """Whether the robot is driving towards the target (a bumper contact matters)."""
        return self._phase == "drive"

    @property
    def target_center(self) -> tuple[float, float]:
        return self._tx, self._ty

    def bump(self) -> None:
        """The way to the target is blocked: reverse to the centre of ``tile``."""
        self._phase, self._left = "return", max(1, int(2.0 / self.dt))

    def command(self, x: float, y: float, h: float, yaw_rate: float) -> tuple[float, float] | None:
        phase = self._phase
        if phase == "drive":
            if self._left == 0:
                self._phase = "done"  # the time-out: not on the target
                return None
            tx, ty = self._tx, self._ty
            distance = math.hypot(tx - x, ty - y)
            if distance < 0.06 or (self._push and self.frame.tile_at(x, y) == self.target):
                self._phase, self.reached = "done", True
                return None
            self._left -= 1
            error = wrap_angle(math.atan2(ty - y, tx - x) - h)
            if abs(error) > 0.6:
                return 0.0, clamp(4.0 * error, -3.0, 3.0)
            return 0.4 * math.cos(error), clamp(5.0 * error, -3.0, 3.0)
        if phase == "return":
            tx, ty = self._rx, self._ry
            if self._left == 0 or math.hypot(tx - x, ty - y) < 0.06:
                self._phase = "done"
                return None
            self._left -= 1
            # Reverse along the line to the centre: the robot faces away from it.
            error = wrap_angle(math.atan2(y - ty, x - tx) - h)
            v = -0.25 * max(0.0, math.cos(error))
            return v, clamp(5.0 * error, -3.0, 3.0)
        if phase == "turn":
            error = wrap_angle(self._yaw - h)
            if self._left == 0 or (abs(error) < 0.05 and abs(yaw_rate) < 0.3):
                self._phase, self._left = "stand", max(1, round(0.25 / self.dt))
            else:
                self._left -= 1
                return 0.0, clamp(4.0 * error, -3.0, 3.0)
            phase = "stand"
        if phase == "stand":
            if self._left == 0:
                self._phase = "done"
                return None
            self._left -= 1
            return 0.0, 0.0
        return None


def bumper_blocked_towards(
    data: mujoco.MjData, bumper: int, x: float, y: float, aim: float
) -> bool:
    """Whether the bumper geom of the robot at (x, y) touches something within 60 degrees
    of the direction ``aim`` (rad, world frame): the way to the target is blocked, not just
    grazed while turning or pushed."""
    for i in range(data.ncon):
        contact = data.contact[i]
        if bumper not in (contact.geom1, contact.geom2):
            continue
        px, py = contact.pos[0] - x, contact.pos[1] - y
        if abs(wrap_angle(math.atan2(py, px) - aim)) < math.pi / 3:
            return True
    return False


@dataclass(frozen=True)
class KinematicMove:
    """What a tile move does without physics: ``seconds`` it takes (as in MuJoCo), the
    tile it ends on, whether it reached its target, whether it was a collision (a wall or a
    no-entry tile), and the speed (m/s) it leaves the robot moving on at."""

    seconds: float
    tile: Tile
    reached: bool
    collision: bool
    speed: float


def kinematic_move(
    layout: Layout, tile: Tile, move: int, target: Tile, *, refused: bool = False
) -> KinematicMove:
    """``dynamics="kinematic"``: the tile move ``move`` from ``tile`` to the neighbour
    ``target`` without physics. A free target is reached (leaving the robot moving on at
    0.4 m/s, as the controller leaves it); a wall or no-entry tile is a collision (the
    robot turns to face it and stays); one off the map, or ``refused`` (a teammate's tile),
    is refused as in MuJoCo (no collision). Push tiles as measured in MuJoCo (``PUSH_S``):
    they take their own times, and the robot cannot leave one against its push."""
    on_map = 0 <= target[0] < layout.height and 0 <= target[1] < layout.width
    push = layout.push(tile)
    step = (target[0] - tile[0], target[1] - tile[1])
    turned = "turn" if move else "straight"
    if refused and on_map and layout.is_free(target):
        return KinematicMove(KINEMATIC_REFUSE_S[move], tile, False, False, 0.0)
    if push is not None and step == (-push[0], -push[1]):
        # Against a push tile's push the robot cannot leave it: the move times out.
        return KinematicMove(PUSH_S["against"], tile, False, False, 0.0)
    if push is not None and not layout.is_free(target):
        return KinematicMove(PUSH_S["wall"], tile, False, True, 0.0)  # pushed, then the bump
    if layout.is_free(target):
        if push is not None:  # off a push tile, with its push or across it
            seconds = PUSH_S[("along" if step == push else "across", turned)]
        elif layout.push(target) is not None:
            seconds = KINEMATIC_MOVE_S[move] + PUSH_S["onto"] - KINEMATIC_MOVE_S[0]
        else:
            seconds = KINEMATIC_MOVE_S[move]
        return KinematicMove(seconds, target, True, False, 0.4)
    if not on_map:
        return KinematicMove(KINEMATIC_REFUSE_S[move], tile, False, False, 0.0)
    # MuJoCo: about one control step touching.
    return KinematicMove(KINEMATIC_BUMP_S[move], tile, False, True, 0.0)
