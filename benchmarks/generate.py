"""The room generator: speed, rejections, and what the training rooms look like.

Prints one JSON object per measurement (JSON lines), all measured in this one process:

* ``rate``: rooms per second of ``generate_layout(seed)`` with the default parameters over
  ``--rooms`` seeds (the held-out test rooms' check and the Layout's own validation included),
  the fraction of whole-room draws rejected (and of those, how many for matching a built-in
  test room), and the fraction of obstacle / no-entry / push placements undone because they
  broke reachability or the dead-end cap;
* ``room``: per room, its name, interior size, free tiles, features (corridor, inner wall
  tiles, no-entry and push tiles, dead ends), the boustrophedon walk's moves and, for the
  first ``--exact-rooms`` seeds (a smaller sample of the same distribution: the MILP takes
  seconds to a minute a room), the exact minimum covering walk (moves, proof, seconds; push
  tiles planned as floor as ``robolab plan`` does; a room whose ``--time-limit`` runs out is
  counted, not hidden);
* ``distribution``: min / median / mean / max of sizes, free tiles and walk lengths, the share
  of rooms with each feature, and the walks' moves per free tile;
* ``reset``: what a reset into a new generated room costs ``robolab/Cleaner-v0`` with
  ``layout="random"`` (``--reset-rooms`` resets, CPU and wall ms, median and mean), and its
  two big parts timed apart on rooms drawn the same way: generating the room
  (``LayoutSource.sample``) and building its MuJoCo model (``build_room``); against the CPU
  of the same env's random-action steps, as a share of a 3000-step episode.

Run: ``python benchmarks/generate.py`` (or ``make bench``); ``--rooms 50`` for a quick look;
``--only reset`` for the reset cost alone.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np
from _record import add_arguments, record

import robolab  # noqa: F401  (registers the ids)
from robolab import planning
from robolab.envs.room import build_room
from robolab.generate import GenerationStats, LayoutSource, generate_layout
from robolab.layouts import NO_ENTRY, PUSH, WALL, Layout


def _summary(values: list[float]) -> dict[str, float]:
    return {
        "min": min(values),
        "median": statistics.median(values),
        "mean": round(statistics.fmean(values), 3),
        "max": max(values),
    }


def _count(layout: Layout, chars: set[str]) -> int:
    return sum(ch in chars for row in layout.rows[1:-1] for ch in row[1:-1])


def bench_rate(rooms: int) -> list[tuple[Layout, GenerationStats]]:
    generate_layout(0)  # builds the held-out set once, outside the timing
    out, total = [], GenerationStats()
    start = time.perf_counter()
    for seed in range(rooms):
        stats = GenerationStats()
        out.append((generate_layout(seed, stats=stats), stats))
    seconds = time.perf_counter() - start
    for _, s in out:
        total.draws += s.draws
        total.held_out += s.held_out
        total.placements += s.placements
        total.undone += s.undone
    record(
        "generate",
        measurement="rate",
        rooms=rooms,
        seconds=round(seconds, 3),
        rooms_per_second=round(rooms / seconds, 1),
        draws=total.draws,
        draws_rejected_fraction=round((total.draws - rooms) / total.draws, 4),
        rejected_as_test_room=total.held_out,
        placements=total.placements,
        placements_undone_fraction=round(total.undone / max(total.placements, 1), 4),
    )
    return out


def bench_rooms(
    rooms: list[tuple[Layout, GenerationStats]], exact_rooms: int, limit: float
) -> None:
    records: list[dict[str, Any]] = []
    for i, (layout, stats) in enumerate(rooms):
        calm = layout.without_push_tiles()
        rec: dict[str, Any] = {
            "layout": layout.name,
            "width": layout.width - 2,
            "height": layout.height - 2,
            "free_tiles": len(layout.free_tiles),
            "corridor": stats.corridor,
            "inner_wall_tiles": _count(layout, {WALL}),
            "no_entry_tiles": _count(layout, {NO_ENTRY}),
            "push_tiles": _count(layout, set(PUSH)),
            "dead_ends": sum(
                len(layout.neighbours(t)) <= 1 for t in layout.free_tiles if t != layout.entrance
            ),
            "boustrophedon_moves": planning.boustrophedon(calm).moves,
        }
        if i < exact_rooms:
            try:
                walk = planning.exact_coverage(calm, time_limit=limit)
                rec.update(
                    exact_moves=walk.moves,
                    optimal=walk.optimal,
                    exact_seconds=round(walk.seconds, 3),
                )
            except planning.PlanningError as err:  # the time limit ran out
                rec.update(exact_moves=None, optimal=False, exact_error=str(err))
        records.append(rec)
        record("generate", measurement="room", **rec)

    def column(key: str) -> list[float]:
        return [r[key] for r in records if r.get(key) is not None]

    dist: dict[str, Any] = {
        key: _summary(column(key))
        for key in ("width", "height", "free_tiles", "inner_wall_tiles", "boustrophedon_moves")
    }
    n = len(records)
    for key in ("corridor", "no_entry_tiles", "push_tiles", "dead_ends"):
        dist[f"share_with_{key}"] = round(sum(bool(r[key]) for r in records) / n, 3)
    if exact_rooms > 0:
        tried = [r for r in records if "optimal" in r]
        solved = [r for r in records if r.get("exact_moves") is not None]
        dist["exact_moves"] = _summary(column("exact_moves"))
        dist["exact_seconds"] = _summary(column("exact_seconds"))
        dist["exact_tried"] = len(tried)
        dist["exact_solved"] = len(solved)
        dist["exact_proven_optimal"] = sum(r["optimal"] for r in solved)
        dist["exact_moves_per_free_tile"] = _summary(
            [round(r["exact_moves"] / r["free_tiles"], 3) for r in solved]
        )
        dist["boustrophedon_over_exact"] = _summary(
            [round(r["boustrophedon_moves"] / r["exact_moves"], 3) for r in solved]
        )
    record("generate", measurement="distribution", rooms=n, **dist)


def _ms(values: list[float]) -> dict[str, float]:
    return {
        "median": round(1000 * statistics.median(values), 2),
        "mean": round(1000 * statistics.fmean(values), 2),
    }


def bench_reset(resets: int, seed: int = 0, steps: int = 1000) -> None:
    env = gym.make("robolab/Cleaner-v0", layout="random")
    env.reset(seed=seed)  # the first build (model files, held-out set) outside the timing
    cpu, wall = [], []
    for _ in range(resets):
        t, c = time.perf_counter(), time.process_time()
        env.reset()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    # The same draws as the env's, apart: generating the room, then building its model.
    source, rng = LayoutSource.from_spec("random"), np.random.default_rng(seed)
    tile_size = env.unwrapped.frame.tile_size
    room_cpu, model_cpu = [], []
    for _ in range(resets):
        c = time.process_time()
        layout = source.sample(rng)
        room_cpu.append(time.process_time() - c)
        c = time.process_time()
        build_room(layout, tile_size)
        model_cpu.append(time.process_time() - c)
    # A step's CPU in the same env (random wheel speeds), for the share of an episode.
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    c = time.process_time()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    step_cpu = (time.process_time() - c) / steps
    env.close()
    record(
        "generate",
        measurement="reset",
        env="robolab/Cleaner-v0",
        layout="random",
        resets=resets,
        reset_cpu_ms=_ms(cpu),
        reset_wall_ms=_ms(wall),
        room_cpu_ms=_ms(room_cpu),
        model_cpu_ms=_ms(model_cpu),
        step_cpu_us=round(1e6 * step_cpu, 1),
        reset_over_3000_steps=round(statistics.fmean(cpu) / (3000 * step_cpu), 4),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rooms", type=int, default=200, help="rooms (seeds 0..rooms-1)")
    parser.add_argument(
        "--exact-rooms", type=int, default=30, help="rooms (the first seeds) given exact walks"
    )
    parser.add_argument("--time-limit", type=float, default=60.0, help="seconds per exact walk")
    parser.add_argument("--reset-rooms", type=int, default=50, help="resets timed by 'reset'")
    parser.add_argument(
        "--only", choices=("rooms", "reset"), help="rooms: rate, rooms and distribution"
    )
    add_arguments(parser)
    args = parser.parse_args()
    if args.only in (None, "rooms"):
        rooms = bench_rate(args.rooms)
        bench_rooms(rooms, args.exact_rooms, args.time_limit)
    if args.only in (None, "reset"):
        bench_reset(args.reset_rooms)


if __name__ == "__main__":
    main()
