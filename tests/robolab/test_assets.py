from __future__ import annotations

import gymnasium as gym
import pytest

from robolab import assets


def test_shipped_models_are_found_and_compile() -> None:
    assert (assets.models_dir() / "cartpole.xml").is_file()
    model = assets.load_model("cartpole")
    assert model.nq == 2 and model.nu == 1 and model.nsensor == 4
    assert model.opt.timestep == pytest.approx(0.01)
    assert model.body("cart").mass[0] == pytest.approx(1.0)
    assert model.body("pole").mass[0] == pytest.approx(0.1)
    assert model.body("pole").ipos[2] == pytest.approx(0.5)  # half-length
    assert model.opt.gravity[2] == pytest.approx(-9.81)
    noise = {model.sensor(i).name: model.sensor_noise[i] for i in range(model.nsensor)}
    assert set(noise) == {"cart_position", "pole_angle", "cart_velocity", "pole_angular_velocity"}
    assert all(sigma > 0 for sigma in noise.values())


def test_home_keyframe_is_upright_at_rest() -> None:
    model = assets.load_model("cartpole")
    key = model.key("home")
    assert list(key.qpos) == [0.0, 0.0] and list(key.qvel) == [0.0, 0.0]


def test_unknown_name_lists_what_is_shipped() -> None:
    with pytest.raises(assets.ModelError, match="robolab ships cartpole"):
        assets.load_model("hexapod")


def test_a_file_in_the_working_directory_does_not_shadow_a_shipped_model(tmp_path, monkeypatch):
    (tmp_path / "cartpole.xml").write_text("<mujoco><worldbody/></mujoco>")
    monkeypatch.chdir(tmp_path)
    assert assets.model_path("cartpole") == assets.models_dir() / "cartpole.xml"
    assert assets.load_model("./cartpole.xml").nbody == 1  # a path means the file


def test_missing_file_names_the_file(tmp_path) -> None:
    with pytest.raises(assets.ModelError, match="does not exist"):
        assets.load_model(tmp_path / "nothere.xml")


def test_malformed_model_names_the_file_and_mujocos_message(tmp_path) -> None:
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><body><geom type='sphere'/></body></worldbody>")
    with pytest.raises(assets.ModelError, match="broken.xml") as err:
        assets.load_model(bad)
    assert "MuJoCo could not load" in str(err.value)


def test_env_with_a_model_missing_the_named_parts(tmp_path) -> None:
    other = tmp_path / "other.xml"
    other.write_text(
        "<mujoco><worldbody><body name='b'><joint name='j' type='slide'/>"
        "<geom name='g' size='.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match="no joint named 'slider'"):
        gym.make("robolab/CartPole-v0", model=str(other))
