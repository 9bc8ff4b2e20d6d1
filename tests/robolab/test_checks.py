"""robolab.checks: names that do not exist, and the keyword arguments a class takes."""

from __future__ import annotations

import pytest

from robolab.checks import accepted_arguments, check_kwargs, check_names, did_you_mean
from robolab.team import TEAM_ENVS, check_env_kwargs, env_arguments


def test_did_you_mean_names_the_nearest_or_nothing() -> None:
    assert did_you_mean("bin", ["low", "high", "bins"]) == " (did you mean 'bins'?)"
    assert did_you_mean("zzz", ["low", "high", "bins"]) == ""


def test_check_names_refuses_the_first_unknown_with_the_nearest_and_the_list() -> None:
    check_names({"low": 1, "bins": 2}, ["low", "high", "bins"], "bins")
    with pytest.raises(ValueError) as caught:
        check_names({"low": 1, "bin": 2}, ["low", "high", "bins"], "bins")
    assert str(caught.value) == (
        "bins has no key 'bin' (did you mean 'bins'?); it takes low, high, bins"
    )


class _Base:
    def __init__(self, a: int = 1, *, b: int = 2) -> None:
        pass


class _Forwards(_Base):
    def __init__(self, c: int = 3, **kwargs) -> None:
        super().__init__(**kwargs)


def _anything(**kwargs) -> None:
    pass


def test_accepted_arguments_follow_kwargs_up_the_bases() -> None:
    assert accepted_arguments(_Base) == ["a", "b"]
    assert accepted_arguments(_Forwards) == ["c", "a", "b"]
    assert accepted_arguments(_anything) is None  # takes any keyword: nothing to check
    check_kwargs(_anything, {"whatever": 1}, "x")
    check_kwargs(_Forwards, {"a": 1, "c": 2}, "x")
    with pytest.raises(ValueError, match="x has no argument 'd'; it takes c, b$"):
        check_kwargs(_Forwards, {"d": 1}, "x", supplied=["a"])
    with pytest.raises(ValueError, match="x must be a mapping of keyword arguments, got 3"):
        check_kwargs(_Forwards, 3, "x")


def test_env_kwargs_are_checked_against_each_envs_constructor() -> None:
    import robolab

    for env_id in [*robolab.ENV_IDS, *TEAM_ENVS]:
        names = env_arguments(env_id)
        assert names and "render_mode" in names, env_id
        check_env_kwargs(env_id, {"render_mode": None})
    # CleanerMaps-v0 forwards **kwargs to Cleaner-v0's constructor: both sets are taken.
    assert {"map_size", "frame_skip", "width"} <= set(env_arguments("robolab/CleanerMaps-v0"))
    with pytest.raises(
        ValueError,
        match=r"^train_env_kwargs: robolab/CleanerMaps-v0 has no argument "
        r"'map_sise' \(did you mean 'map_size'\?\); it takes layout,",
    ):
        check_env_kwargs("robolab/CleanerMaps-v0", {"map_sise": 8}, "train_env_kwargs")
    with pytest.raises(ValueError, match="TeamGrid-v0 has no argument 'robts'"):
        check_env_kwargs("TeamGrid-v0", {"robts": 2})
    # gymnasium.make's time limit, which the run's makers take for any env (a team's max_steps)
    for env_id in ("robolab/CleanerTiles-v0", "TeamCleanerTiles-v0"):
        check_env_kwargs(env_id, {"max_episode_steps": 300}, "train_env_kwargs")
