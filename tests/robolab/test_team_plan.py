"""planning.team_coverage: k closed walks of least makespan, on rooms counted by hand."""

from __future__ import annotations

import json
import time

import pytest

from robolab.cli import main
from robolab.layouts import get_layout, parse
from robolab.planning import PlanningError, TeamPlan, check_walk, covers, team_coverage

# A plus: the centre (3, 3) above the entrance (4, 3), three arms of two tiles each.
PLUS = """
#######
###.###
###.###
#.....#
###E###
"""


def _check(plan: TeamPlan, layout, k: int) -> None:
    lay = parse(layout, "plus") if isinstance(layout, str) else layout
    assert len(plan.walks) == plan.robots == k
    for walk in plan.walks:
        check_walk(lay, walk)  # free tiles, one move apart
        assert walk[0] == walk[-1] == lay.entrance
    assert covers(lay, [t for w in plan.walks for t in w])
    assert plan.makespan == max(len(w) - 1 for w in plan.walks)


@pytest.mark.parametrize(
    ("k", "makespan"),
    # One robot walks every arm out and back from the centre: 2 * (1 + 2 + 2 + 2) = 14.
    # Two: one of them must reach the ends of two arms: 2 * (1 + 2 + 2) = 10. Three: an arm
    # each, 2 * (1 + 2) = 6, which the farthest tile (3 moves away) bounds from below too.
    [(1, 14), (2, 10), (3, 6)],
)
def test_team_plan_on_a_plus_counted_by_hand(k, makespan):
    plan = team_coverage(parse(PLUS, "plus"), k, time_limit=60)
    _check(plan, PLUS, k)
    assert plan.makespan == plan.lower_bound == makespan
    assert plan.optimal and plan.gap == 0.0
    assert plan.certificate["single_robot_moves"] == 14


def test_a_fourth_robot_may_stay_home():
    plan = team_coverage(parse(PLUS, "plus"), 4, time_limit=60)
    _check(plan, PLUS, 4)
    assert plan.makespan == 6 and sorted(len(w) - 1 for w in plan.walks) == [0, 6, 6, 6]


def _check_bound(plan: TeamPlan, lay) -> None:
    """The plan's bound and gap agree: optimal exactly when the makespan meets the bound."""
    assert plan.lower_bound >= 2 * max(lay.distances_from(lay.entrance).values())
    assert plan.lower_bound <= plan.makespan
    assert plan.gap == pytest.approx((plan.makespan - plan.lower_bound) / plan.makespan)
    assert plan.optimal == (plan.gap == 0.0)


def test_team_plan_keeps_its_time_limit():
    # Proven optimal or not when the second is up (here the gap is still 0.27 after 10 s),
    # the plan is three covering walks with a valid bound, in about the limit (HiGHS may
    # overrun it a little).
    start = time.perf_counter()
    plan = team_coverage("seed-office", 3, time_limit=1.0)
    assert time.perf_counter() - start < 10.0
    lay = get_layout("seed-office")
    _check(plan, lay, 3)
    _check_bound(plan, lay)
    out = plan.to_dict()
    assert json.loads(json.dumps(out))["moves"] == [len(w) - 1 for w in plan.walks]


def test_team_plan_out_of_time_gives_the_split_tour_and_its_gap():
    # In 1 ms no machine proves the single-robot walk or starts the team MILP: the walks are
    # the split tour, above the bound (the farthest tile and the trivial bound over 3).
    lay = get_layout("seed-office")
    plan = team_coverage(lay, 3, time_limit=1e-3)
    _check(plan, lay, 3)
    _check_bound(plan, lay)
    assert plan.method == "split-tour" and plan.certificate["status"] == "time limit"
    assert not plan.optimal and 0.0 < plan.gap < 1.0
    assert not plan.certificate["single_robot_optimal"]


@pytest.mark.parametrize("robots", [0, 5, 1.5])
def test_bad_team_size_is_refused(robots):
    with pytest.raises(PlanningError, match="robots must be"):
        team_coverage(parse(PLUS, "plus"), robots)


def test_cli_plan_robots_json(tmp_path, capsys):
    room = tmp_path / "plus.txt"
    room.write_text(PLUS)
    assert main(["plan", "--layout", str(room), "--robots", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["robots"] == 2 and out["team"]["makespan"] == 10 and out["team"]["optimal"]
    assert out["single_robot_moves"] == 14 and out["speedup"] == pytest.approx(1.4)
    assert [w[0] for w in out["team"]["walks"]] == [[4, 3], [4, 3]]
    assert main(["plan", "--layout", str(room), "--robots", "3"]) == 0
    text = capsys.readouterr().out
    assert "makespan 6 moves" in text and "proven optimal" in text and "robot_2: 6 moves" in text
    assert main(["plan", "--layout", str(room), "--robots", "7"]) == 2
    assert "--robots must be 1 to 4" in capsys.readouterr().err


def _empty_room(side: int) -> str:
    return "\n".join(["#" * (side + 2)] + ["#" + "." * side + "#"] * side + ["#E" + "#" * side])


@pytest.mark.parametrize("robots", [2, 4])
def test_team_plan_on_a_200_by_200_room_keeps_its_time_limit(robots):
    # Splitting the ~40,000-move tour at every rotation took hours here; every stage (the
    # single-robot plan, the split, the MILP) stops at the limit with the best walks so far.
    lay = parse(_empty_room(200), "empty-200")
    limit = 3.0
    start = time.perf_counter()
    plan = team_coverage(lay, robots, time_limit=limit)
    elapsed = time.perf_counter() - start
    _check(plan, lay, robots)
    assert plan.lower_bound <= plan.makespan
    assert plan.gap == pytest.approx((plan.makespan - plan.lower_bound) / plan.makespan)
    assert plan.optimal == (plan.gap == 0.0)  # a fast machine may prove it: both are fine
    # The limit, plus reading the map and checking the walks (~1 s here, 3 s on a slower
    # machine), with room to spare; far below what a search that ignores the clock takes.
    assert elapsed < limit + 27.0
    assert plan.certificate["split_tour_rotations"] >= 1


def test_the_split_tries_rotations_until_its_deadline_and_the_first_always():
    from robolab.planning import _Deadline, _graph, _split_tour, exact_coverage

    lay = parse(_empty_room(12), "empty-12")
    tour = list(exact_coverage(lay, time_limit=60, best_effort=True).tiles)
    spent = _Deadline(0.0, "splitting the tour")  # already over: one rotation only
    walks, tried = _split_tour(lay, _graph(lay), tour, 3, spent)
    assert tried == {"rotations": 1, "of": len(tour) - 1}
    for walk in walks:
        check_walk(lay, walk)
        assert walk[0] == walk[-1] == lay.entrance
    assert covers(lay, [t for w in walks for t in w])
    # with time, rotations that cannot beat the best cost one pass each, and the result is at
    # least as good
    more, tried = _split_tour(lay, _graph(lay), tour, 3, _Deadline(60.0, "split"))
    assert tried["rotations"] >= 1
    assert max(map(len, more)) <= max(map(len, walks))


def test_a_milp_that_could_not_start_in_time_is_not_prepared(monkeypatch):
    # As if presolving cost a second a nonzero: no round fits in the limit, so neither the
    # single-robot cuts nor the team MILP are built, and the walks in hand are the answer.
    import robolab.planning as planning

    def never(*args, **kwargs):
        raise AssertionError("built a MILP that could not start in the time left")

    monkeypatch.setattr(planning, "MILP_SECONDS_PER_NONZERO", 1.0)
    monkeypatch.setattr(planning, "_initial_cuts", never)
    monkeypatch.setattr(planning, "coo_array", never)
    lay = get_layout("seed-office")
    walk = planning.exact_coverage(lay, time_limit=5, best_effort=True)
    assert walk.certificate["stage"] == "starting MILP round 1" and not walk.optimal
    check_walk(lay, walk.tiles)
    assert covers(lay, walk.tiles)
    plan = team_coverage(lay, 3, time_limit=5)
    _check(plan, lay, 3)
    assert plan.method == "split-tour" and plan.certificate["stage"] == "starting the team MILP"
