"""GridRoom: the tile-grid room (rewards, tasks, pushes, sensing errors, encodings, frames)."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import robolab  # noqa: F401  (registers robolab/GridRoom-v0)
from robolab.envs.grid_room import GridRoomEnv
from robolab.layouts import MOVES, get_layout, parse

UP, DOWN, LEFT, RIGHT = range(4)
MOVE, REVISIT, BUMP, COMPLETE = -0.05, -0.25, -0.5, 1.0
TERMS = ("reward_move", "reward_revisit", "reward_bump", "reward_complete")
ROBOT = (40, 40, 40)

# Free tiles (1,1) (1,2) (1,3) (2,1) (3,1); (2,2) is a wall, (2,3) a no-entry tile.
SMALL = parse(
    """
    #####
    #...#
    #.#X#
    #E###
    """,
    "small",
)
# The red push tile at (2,1) pushes right onto (2,2); the entrance (3,1) is below it.
WINDY = parse(
    """
    ####
    #..#
    #R.#
    #E##
    """,
    "windy",
)


def _run(env: GridRoomEnv, actions: list[int]) -> list[tuple]:
    """Step through ``actions``; every step's reward must equal the sum of its terms."""
    out = []
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        assert reward == sum(info[t] for t in TERMS)
        assert sum(info[t] != 0.0 for t in TERMS) == 1  # exactly one term a step
        out.append((obs, reward, terminated, truncated, info))
    return out


@pytest.mark.parametrize("observation", ["position", "neighbours", "visited"])
def test_env_checkers_pass(observation: str) -> None:
    kwargs = {"layout": "seed-room-wind", "observation": observation, "sensing_error": 0.1}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make("robolab/GridRoom-v0", render_mode="rgb_array", **kwargs)
        gym_check_env(env.unwrapped)
        sb3_check_env(gym.make("robolab/GridRoom-v0", **kwargs), warn=True)
    assert [str(w.message) for w in caught] == []


def test_scripted_episode_adds_up_to_the_scheme() -> None:
    env = GridRoomEnv(layout=SMALL)
    obs, info = env.reset(seed=0)
    assert info["tile"] == (3, 1) and info["cleaned"] == 1 and obs == 4
    actions = [DOWN, UP, RIGHT, UP, RIGHT, RIGHT, DOWN, LEFT, LEFT, DOWN, DOWN]
    steps = _run(env, actions)
    kinds = [next(t for t in TERMS if s[4][t] != 0.0) for s in steps]
    b, m, r, c = "reward_bump", "reward_move", "reward_revisit", "reward_complete"
    # map edge, new, wall, new, new, new, no-entry, cleaned x3, entrance with all cleaned
    assert kinds == [b, m, b, m, m, m, b, r, r, r, c]
    assert [s[4]["tile"] for s in steps] == [
        (3, 1), (2, 1), (2, 1), (1, 1), (1, 2), (1, 3), (1, 3), (1, 2), (1, 1), (2, 1), (3, 1),
    ]  # fmt: skip
    assert [s[2] for s in steps] == [False] * 10 + [True]
    total = sum(s[1] for s in steps)
    assert total == pytest.approx(4 * MOVE + 3 * BUMP + 3 * REVISIT + COMPLETE, abs=1e-12)
    assert total == pytest.approx(-1.45, abs=1e-12)
    last = steps[-1][4]
    assert (last["cleaned"], last["coverage"], last["moves"]) == (5, 1.0, 11)


def test_coverage_needs_every_tile_and_the_entrance() -> None:
    env = GridRoomEnv(layout=SMALL, reward_complete=5.0)
    env.reset(seed=0)
    # Back on the entrance with 2 of 5 tiles cleaned: a revisit, not the end.
    back = _run(env, [UP, DOWN])
    assert back[-1][1] == REVISIT and not back[-1][2] and back[-1][4]["coverage"] == 0.4
    # All five cleaned, robot on (1,3): still not the end.
    cleaned = _run(env, [UP, UP, RIGHT, RIGHT])
    assert cleaned[-1][4]["coverage"] == 1.0 and not any(s[2] for s in cleaned)
    done = _run(env, [LEFT, LEFT, DOWN, DOWN])
    assert [s[2] for s in done] == [False, False, False, True]
    assert done[-1][1] == 5.0 and done[-1][4]["reward_revisit"] == 0.0


def _shortest_path(layout_name: str) -> list[tuple[int, int]]:
    layout = get_layout(layout_name)
    dist = layout.distances_from(layout.entrance)
    path = [layout.exit]
    while path[-1] != layout.entrance:
        path.append(next(t for t in layout.neighbours(path[-1]) if dist[t] == dist[path[-1]] - 1))
    return path[::-1]


def test_goal_task_on_the_maze_ends_on_the_exit() -> None:
    path = _shortest_path("seed-maze")
    actions = [
        MOVES.index((b[0] - a[0], b[1] - a[1])) for a, b in zip(path, path[1:], strict=False)
    ]
    env = GridRoomEnv(layout="seed-maze", task="goal")
    env.reset(seed=1)
    steps = _run(env, actions)
    assert [s[2] for s in steps] == [False] * (len(actions) - 1) + [True]
    assert steps[-1][4]["tile"] == get_layout("seed-maze").exit
    assert all(s[1] == MOVE for s in steps[:-1]) and steps[-1][1] == COMPLETE
    n = len(actions)  # moves on the shortest path (BFS distance)
    assert n == len(path) - 1 and n > 10
    assert sum(s[1] for s in steps) == pytest.approx((n - 1) * MOVE + COMPLETE, abs=1e-12)
    with pytest.raises(ValueError, match="needs an exit tile 'O'"):
        GridRoomEnv(layout="seed-room-a", task="goal")


def test_push_tile_with_push_prob_one_moves_the_robot() -> None:
    env = GridRoomEnv(layout=WINDY, push_prob=1.0)
    env.reset(seed=0)
    (_, reward, _, _, info), *_ = _run(env, [UP])
    assert info["pushed"] and info["tile"] == (2, 2) and reward == MOVE
    mask = dict(zip(WINDY.free_tiles, env.cleaned_mask().tolist(), strict=True))
    assert mask == {(1, 1): False, (1, 2): False, (2, 1): False, (2, 2): True, (3, 1): True}
    # Pushed onto a tile already cleaned: the move costs a revisit (the end tile decides).
    *_, (_, reward, _, _, info) = _run(env, [UP, DOWN, LEFT])
    assert info["pushed"] and info["tile"] == (2, 2) and reward == REVISIT
    assert not env.cleaned_mask()[WINDY.index[(2, 1)]]


def test_push_needs_a_free_tile_and_push_prob_zero_never_pushes() -> None:
    # push_prob=0 on the wind room never pushes in 2000 random steps.
    env = GridRoomEnv(layout="seed-room-wind", push_prob=0.0)
    env.reset(seed=3)
    env.action_space.seed(3)
    on_push_tiles = 0
    for _ in range(2000):
        *_, terminated, _, info = env.step(env.action_space.sample())
        assert not info["pushed"]
        on_push_tiles += env.layout.push(info["tile"]) is not None
        if terminated:
            env.reset()
    assert on_push_tiles > 20
    # A push whose target is a wall does nothing, even with push_prob=1 (B at (1,1) pushes up).
    env = GridRoomEnv(layout=parse("###\n#B#\n#.#\n#E#"), push_prob=1.0)
    env.reset(seed=0)
    *_, info = env.step(UP)
    *_, info = env.step(UP)
    assert info["tile"] == (1, 1) and not info["pushed"] and info["cleaned"] == 3


def test_sensing_error_wastes_about_e_of_the_moves_by_a_wall() -> None:
    e, steps = 0.3, 4000
    env = GridRoomEnv(layout="empty-6x6", sensing_error=e)
    layout = env.layout
    env.reset(seed=11)
    env.action_space.seed(11)
    tile, eligible, wasted = layout.entrance, 0, 0
    for _ in range(steps):
        by_wall = len(layout.neighbours(tile)) < 4
        _, reward, terminated, _, info = env.step(env.action_space.sample())
        if info["wasted"]:
            assert by_wall and info["tile"] == tile and reward == BUMP and not info["pushed"]
        eligible += by_wall
        wasted += info["wasted"]
        tile = info["tile"]
        if terminated:
            tile = env.reset()[1]["tile"]
    assert 0 < eligible < steps  # some steps in the open, where nothing is wasted
    sd = math.sqrt(e * (1 - e) / eligible)
    assert abs(wasted / eligible - e) < 4 * sd
    env = GridRoomEnv(layout="empty-6x6")
    env.reset(seed=11)
    assert not any(env.step(i % 4)[4]["wasted"] for i in range(200))


def _rollout(seed: int) -> list:
    env = GridRoomEnv(layout="seed-room-wind", observation="visited", sensing_error=0.2)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(300):
        obs, reward, terminated, _, info = env.step(env.action_space.sample())
        out.append((obs, reward, info["pushed"], info["wasted"]))
        if terminated:
            out.append(env.reset()[0])
    return out


def test_same_seed_same_trajectory() -> None:
    assert _rollout(5) == _rollout(5)
    assert _rollout(5) != _rollout(6)


@pytest.mark.parametrize("observation", ["position", "neighbours", "visited"])
def test_encodings_round_trip_and_stay_in_the_space(observation: str) -> None:
    env = GridRoomEnv(layout="seed-room-wind", observation=observation)
    n = len(env.layout.free_tiles)
    assert (
        env.observation_space.n
        == {"position": n, "neighbours": n * 81, "visited": n << n}[observation]
    )
    obs, info = env.reset(seed=2)
    start = env.layout.index[env.layout.entrance]
    # Entrance: up is free and not cleaned, down (off the map), left and right are walls.
    assert obs == {"position": start, "neighbours": start * 81 + 27}.get(
        observation, start * 2**n + 2**start
    )
    env.action_space.seed(2)
    for _ in range(300):
        assert env.observation_space.contains(obs)
        state = env.decode_state(obs)
        assert state.tile == env.tile_of(obs) == env.position() == info["tile"]
        assert env.encode_state(env.position(), env.cleaned_mask()) == obs
        if observation == "visited":
            np.testing.assert_array_equal(state.cleaned, env.cleaned_mask())
        if observation == "neighbours":
            r, c = state.tile
            mask = dict(zip(env.layout.free_tiles, env.cleaned_mask().tolist(), strict=True))
            expect = tuple(
                0 if (r + dr, c + dc) not in mask else 2 if mask[(r + dr, c + dc)] else 1
                for dr, dc in MOVES
            )
            assert state.neighbours == expect
        obs, _, terminated, _, info = env.step(env.action_space.sample())
        if terminated:
            obs, info = env.reset()
    with pytest.raises(ValueError, match="outside"):
        env.decode_state(env.observation_space.n)


def test_visited_is_tile_times_two_to_the_n_plus_the_mask_by_hand() -> None:
    # SMALL's free tiles: 0 (1,1), 1 (1,2), 2 (1,3), 3 (2,1), 4 (3,1) = E; n = 5, so
    # s = p * 32 + mask (what training/tabular/dyna.py decodes).
    env = GridRoomEnv(layout=SMALL, observation="visited")
    obs, _ = env.reset(seed=0)
    assert obs == 4 * 32 + 0b10000
    walk = [(UP, 3 * 32 + 0b11000), (UP, 0 * 32 + 0b11001), (RIGHT, 1 * 32 + 0b11011)]
    walk += [(LEFT, 0 * 32 + 0b11011), (LEFT, 0 * 32 + 0b11011)]  # a revisit, a bump
    for action, expected in walk:
        assert env.step(action)[0] == expected


@pytest.mark.parametrize("observation", ["position", "neighbours", "visited"])
def test_every_valid_code_round_trips(observation: str) -> None:
    env = GridRoomEnv(layout=WINDY, observation=observation)
    valid = 0
    for s in range(env.observation_space.n):
        try:
            state = env.decode_state(s)
        except ValueError:
            continue
        valid += 1
        mask = state.cleaned
        if observation == "neighbours":  # a mask with just the neighbours marked cleaned
            mask = np.zeros(5, dtype=bool)
            for code, (dr, dc) in zip(state.neighbours, MOVES, strict=True):
                if code == 2:
                    mask[WINDY.index[(state.tile[0] + dr, state.tile[1] + dc)]] = True
        assert env.encode_state(state.tile, mask) == s
    # neighbours: each tile has 2**(free neighbours) codes; (1,1) (1,2) (2,1) (2,2) (3,1)
    # have 2, 2, 3, 2, 1 free neighbours.
    assert valid == {"position": 5, "neighbours": 4 + 4 + 8 + 4 + 2, "visited": 5 * 32}[observation]


def test_visited_refuses_large_rooms() -> None:
    with pytest.raises(ValueError, match="at most 40 free tiles.*seed-office.*has 130"):
        GridRoomEnv(layout="seed-office", observation="visited")
    GridRoomEnv(layout="seed-office", observation="neighbours")


def test_render_draws_the_robot_where_it_is() -> None:
    env = GridRoomEnv(render_mode="rgb_array")
    assert env.metadata["render_fps"] == 4 and env.dt == 0.25
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (8 * 32, 8 * 32, 3) and frame.dtype == np.uint8

    def centre(tile: tuple[int, int]) -> tuple[int, ...]:
        return tuple(frame[tile[0] * 32 + 16, tile[1] * 32 + 16].tolist())

    assert centre((7, 3)) == ROBOT and centre((6, 3)) == (200, 200, 200)  # floor, grey
    assert centre((0, 0)) == (0, 0, 0)  # wall, black
    robot_pixels = np.all(frame == ROBOT, axis=-1)
    assert robot_pixels[7 * 32 : 8 * 32, 3 * 32 : 4 * 32].sum() == robot_pixels.sum() > 100
    env.step(UP)
    frame = env.render()
    assert centre((6, 3)) == ROBOT and centre((7, 3)) == (170, 215, 240)  # cleaned, light blue
    assert tuple(frame[7 * 32, 3 * 32].tolist()) == (0, 150, 0)  # entrance border, green
    env.step(LEFT)
    frame = env.render()
    assert centre((6, 3)) == (170, 215, 240)  # a floor tile it has left: cleaned, light blue
    small = GridRoomEnv(layout="seed-room-b", render_mode="rgb_array", tile_pixels=8)
    small.reset(seed=0)
    frame = small.render()
    assert frame.shape == (64, 64, 3) and tuple(frame[2 * 8 + 4, 4 * 8 + 4].tolist()) == (
        255,
        140,
        0,
    )


def test_transition_model_matches_the_env() -> None:
    # Goal task, deterministic: value iteration gives the shortest path's return.
    env = GridRoomEnv(layout="seed-maze", task="goal")
    P, R, terminal = env.transition_model()
    np.testing.assert_allclose(P.sum(axis=2), 1.0)
    V = np.zeros(len(R))
    for _ in range(200):
        V = np.where(terminal, 0.0, (R + P @ V).max(axis=1))
    n = len(_shortest_path("seed-maze")) - 1
    assert V[env.layout.index[env.layout.entrance]] == pytest.approx((n - 1) * MOVE + COMPLETE)
    # Visited coverage with a push and sensing errors: P from the start, up, by formula and
    # by sampling.
    e, q = 0.2, 0.6
    env = GridRoomEnv(layout=WINDY, observation="visited", push_prob=q, sensing_error=e)
    P, R, terminal = env.transition_model()
    np.testing.assert_allclose(P.sum(axis=2), 1.0)
    s0 = env.reset(seed=0)[0]
    mask = env.cleaned_mask()
    pushed = env.encode_state((2, 2), mask | (np.arange(5) == WINDY.index[(2, 2)]))
    stayed = env.encode_state((2, 1), mask | (np.arange(5) == WINDY.index[(2, 1)]))
    expect = {s0: e, pushed: (1 - e) * q, stayed: (1 - e) * (1 - q)}
    assert {int(s): P[s0, UP, s] for s in np.flatnonzero(P[s0, UP])} == pytest.approx(expect)
    assert R[s0, UP] == pytest.approx(e * BUMP + (1 - e) * MOVE)
    counts = {s: 0 for s in expect}
    for seed in range(2000):
        env.reset(seed=seed)
        counts[env.step(UP)[0]] += 1
    for s, p in expect.items():
        assert abs(counts[s] / 2000 - p) < 4 * math.sqrt(p * (1 - p) / 2000)
    with pytest.raises(ValueError, match="transition_model needs"):
        GridRoomEnv(observation="neighbours").transition_model()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"task": "clean"}, "task must be one of"),
        ({"observation": "pixels"}, "observation must be one of"),
        ({"push_prob": 1.5}, r"push_prob must be a number in \[0, 1\], got 1.5"),
        ({"sensing_error": -0.1}, r"sensing_error must be a number in \[0, 1\]"),
        ({"push_prob": float("nan")}, "push_prob must be a number"),
        ({"reward_complete": 1 + 2j}, "reward_complete must be a finite number"),
        ({"reward_move": float("nan")}, "reward_move must be a finite number"),
        ({"reward_bump": "high"}, "reward_bump must be a finite number"),
        ({"render_mode": "human"}, "render_mode must be 'rgb_array' or None"),
        ({"tile_pixels": 2}, r"tile_pixels must be an integer in \[4, 4096\]"),
        ({"tile_pixels": 32.0}, "tile_pixels must be an integer"),
        ({"layout": "no-such-room"}, "no layout named 'no-such-room'"),
    ],
)
def test_bad_arguments_raise_clear_errors(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        GridRoomEnv(**kwargs)


def test_bad_actions_raise_clear_errors() -> None:
    env = GridRoomEnv()
    env.reset(seed=0)
    for action in [4, -1, 0.5, 1.0, "left", None, np.array([0, 1])]:
        with pytest.raises(ValueError, match=r"expected an integer action in \[0, 3\], got"):
            env.step(action)
    assert env.step(np.int64(0))[4]["tile"] == (6, 3)  # NumPy integers are fine
    assert env.position() == (6, 3) and env.step(UP)[4]["moves"] == 2


def _corridor(width: int) -> str:
    return "\n".join(("#" * width, "#" + "." * (width - 2) + "#", "#E" + "#" * (width - 2)))


def test_frames_of_large_maps_shrink_their_tiles_to_fit() -> None:
    env = GridRoomEnv(layout=_corridor(300), render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    # 4096 // 300 = 13 px a tile instead of 32: 3900 px wide, not 9600.
    assert frame.shape == (3 * 13, 300 * 13, 3)
    small = GridRoomEnv(layout=_corridor(10), render_mode="rgb_array", tile_pixels=40)
    small.reset(seed=0)
    assert small.render().shape == (3 * 40, 10 * 40, 3)  # small maps keep their tile size


def test_maps_too_large_to_draw_are_refused_before_any_frame() -> None:
    with pytest.raises(
        ValueError, match=r"1100 x 3 tiles: too large to draw .*at most 1024 tiles a side"
    ):
        GridRoomEnv(layout=_corridor(1100), render_mode="rgb_array")
    env = GridRoomEnv(layout=_corridor(1100))  # without frames, any size
    env.reset(seed=0)
    assert env.step(UP)[4]["tile"] == (1, 1)
