"""The particle filters: resampling, the likelihood field, the cleaner's Monte Carlo
localisation (tracking, global localisation, kidnapping) and the cart-pole's check against
the Kalman filter."""

from __future__ import annotations

import math

import filterpy.monte_carlo.resampling as filterpy_resampling
import gymnasium as gym
import numpy as np
import pytest
import scipy.stats

import robolab  # noqa: F401  (registers the env ids)
from robolab.envs.cleaner import ROBOT_RADIUS
from robolab.estimation.compare import run_estimator
from robolab.estimation.filters import make_estimator
from robolab.estimation.likelihood_field import LikelihoodField, signed_distance
from robolab.estimation.localization import make_localizer, run_localization
from robolab.estimation.metrics import chi2_band, localisation_scores
from robolab.estimation.models import ENCODERS, CartPoleModels, simulate
from robolab.estimation.odometry import odometry_input, odometry_step, odometry_steps, read_sensors
from robolab.estimation.particle import (
    ParticleLocalization,
    PushSlide,
    mode_moments,
    particle_moments,
)
from robolab.estimation.placement import place_robot, random_free_pose, uninformed_prior
from robolab.estimation.rangefinder import RangeModel
from robolab.estimation.resampling import (
    effective_sample_size,
    kld_count,
    kld_size,
    normalise,
    systematic_resample,
)
from robolab.geometry import wrap_angle
from robolab.sensors import SensorModel


# -- resampling ------------------------------------------------------------------------------
def test_systematic_resample_is_filterpys_for_the_same_offset(monkeypatch) -> None:
    rng = np.random.default_rng(0)
    for n in (1, 7, 100, 1000):
        w = rng.random(n) ** 3
        w /= w.sum()
        u = float(rng.random())
        monkeypatch.setattr(filterpy_resampling, "random", lambda u=u: u)
        expected = filterpy_resampling.systematic_resample(w)
        assert np.array_equal(systematic_resample(w, offset=u), expected)
        # each particle drawn floor(n w) or ceil(n w) times: the low-variance property
        counts = np.bincount(systematic_resample(w, rng), minlength=n)
        assert np.all(counts >= np.floor(n * w) - 1e-9) and np.all(counts <= np.ceil(n * w))


def test_systematic_resample_draws_any_count_and_refuses_nonsense() -> None:
    w = np.array([0.5, 0.25, 0.25])
    assert systematic_resample(w, offset=0.0, n=8).tolist() == [0, 0, 0, 0, 1, 1, 2, 2]
    # rounding: cumulative sums just under 1 still index inside the array
    w = np.full(3, 0.3333333333)
    assert systematic_resample(w, offset=0.9999999).max() == 2
    with pytest.raises(ValueError, match="rng or an offset"):
        systematic_resample(w)
    with pytest.raises(ValueError, match="offset"):
        systematic_resample(w, offset=1.0)
    with pytest.raises(ValueError, match="non-empty"):
        systematic_resample([], offset=0.5)


def test_weights_and_effective_sample_size() -> None:
    w, log_sum = normalise(np.log([1.0, 1.0, 2.0]))
    assert w == pytest.approx([0.25, 0.25, 0.5]) and log_sum == pytest.approx(math.log(4))
    assert effective_sample_size(np.full(10, 0.1)) == pytest.approx(10)
    assert effective_sample_size(np.eye(10)[3]) == pytest.approx(1)
    w, log_sum = normalise(np.full(4, -np.inf))  # no particle fits: uniform, -inf evidence
    assert w == pytest.approx(0.25) and log_sum == -math.inf
    w, _ = normalise(np.array([-1e6, 0.0]))  # no underflow to NaN
    assert w.tolist() == [0.0, 1.0]


def test_kld_bound_and_count() -> None:
    k = np.arange(2, 400)
    exact = scipy.stats.chi2.ppf(0.99, k - 1) / (2 * 0.05)
    assert kld_size(k, 0.05, 0.01) == pytest.approx(exact, rel=0.02)  # Wilson-Hilferty
    assert kld_size(1) == 0
    # one bin: the least count; every sample its own bin: the most
    assert kld_count(np.zeros(1000, dtype=int), 50, 1000) == 50
    assert kld_count(np.arange(1000), 50, 1000) == 1000
    # k bins repeated: the count is the bound for k (and no more samples needed)
    bins = np.tile(np.arange(20), 100)
    assert kld_count(bins, 10, 2000, 0.05, 0.01) == int(kld_size(20, 0.05, 0.01))


# -- the likelihood field -------------------------------------------------------------------------
@pytest.mark.parametrize("layout", ["seed-room-b", "seed-office"])
def test_likelihood_field_matches_the_exact_signed_distance(layout: str) -> None:
    field = LikelihoodField(layout)
    rng = np.random.default_rng(1)
    x0, x1, y0, y1 = field.extent
    points = rng.uniform((x0, y0), (x1, y1), size=(5000, 2))
    exact = signed_distance(layout, points)
    got = field.distance(points[:, 0], points[:, 1])
    # exact at the nodes, bilinear between: off by at most half a step, at a kink
    assert np.abs(got - exact).max() <= 0.5 * field.resolution + 1e-6
    assert np.sqrt(np.mean((got - exact) ** 2)) < 1e-3
    # in front of a wall the distance is linear and its gradient the wall's normal
    model = RangeModel(layout)
    wall = model.boxes[0]  # a wall run; a point 20 cm below its bottom face
    px, py = 0.5 * (wall[0] + wall[1]), wall[2] - 0.2
    if signed_distance(layout, [[px, py]])[0] == pytest.approx(0.2, abs=1e-9):
        d, g = field.distance_and_gradient(np.array([px]), np.array([py]))
        assert d[0] == pytest.approx(0.2, abs=1e-4)
        assert g[0] == pytest.approx([0.0, -1.0], abs=1e-3)
    # inside a box the distance is negative; far outside it grows with the way out
    assert signed_distance(layout, [[wall[0] + 0.01, wall[2] + 0.01]])[0] < 0
    far = field.distance(np.array([x1 + 1.0]), np.array([y0 + 1.0]))[0]
    assert far == pytest.approx(signed_distance(layout, [[x1 + 1.0, y0 + 1.0]])[0], abs=0.02)


def test_free_poses_keep_the_robot_clear_of_every_box() -> None:
    field = LikelihoodField("seed-office")
    rng = np.random.default_rng(2)
    poses = field.sample_free(20_000, ROBOT_RADIUS, rng)
    clearance = signed_distance("seed-office", poses[:, :2])
    assert clearance.min() >= ROBOT_RADIUS - field.resolution
    assert poses[:, 2].min() >= -math.pi and poses[:, 2].max() < math.pi
    # uniform over the free area: each free tile holds its share (the tiles beside walls
    # have less room), and no tile of the map is left out
    layout = field.layout
    rows = (layout.height - poses[:, 1] / 0.5).astype(int)
    cols = (poses[:, 0] / 0.5).astype(int)
    assert {(r, c) for r, c in zip(rows, cols, strict=True)} == set(layout.free_tiles)
    assert field.free_area(ROBOT_RADIUS) == pytest.approx(len(layout.free_tiles) * 0.25, rel=0.4)


# -- the cleaner's particle filter --------------------------------------------------------------
def _pose(raw) -> np.ndarray:
    return np.array((*raw.robot_position(), raw.robot_heading()))


@pytest.fixture(scope="module")
def room():
    env = gym.make("robolab/Cleaner-v0", layout="seed-room-a", sensor_noise=0.0)
    env.reset(seed=0)
    yield env.unwrapped
    env.close()


def test_odometry_steps_is_odometry_step_for_many_poses() -> None:
    rng = np.random.default_rng(3)
    x = rng.uniform((-1, -1, -math.pi), (1, 1, math.pi), size=(50, 3))
    d_left, d_right, gyro_z = (
        rng.normal(0.5, 0.3, 50),
        rng.normal(0.5, 0.3, 50),
        rng.normal(0, 2, 50),
    )
    batch = odometry_steps(x, d_left, d_right, gyro_z, 0.05, 0.035, 0.23)
    for i in range(50):
        one = odometry_step(x[i], d_left[i], d_right[i], gyro_z[i], 0.05, 0.035, 0.23)
        assert batch[i] == pytest.approx(one, abs=1e-12)
    # a sideways slip moves the centre along the mid-heading's normal
    moved = odometry_steps(np.zeros((1, 3)), 0.0, 0.0, 0.0, 0.05, 0.035, 0.23, lateral=0.01)
    assert moved[0] == pytest.approx([0.0, 0.01, 0.0])


def test_the_likelihood_peaks_at_the_true_pose(room) -> None:
    model = RangeModel.from_env(room)
    field_pf = make_localizer("pf", room)
    cast_pf = make_localizer("pf", room, likelihood="raycast")
    truth = np.array([1.8, 2.2, 0.4])  # on tile (3, 3)
    z = model.ranges(truth)
    offsets = np.array(
        [[0, 0, 0], [0.02, 0, 0], [0, -0.02, 0], [0, 0, math.radians(2)], [0.3, 0.2, 1.0]]
    )
    for pf in (field_pf, cast_pf):
        ll = pf.log_likelihood(z, truth + offsets)
        assert np.argmax(ll) == 0
        assert np.all(ll[1:] < ll[0] - 5)  # two centimetres or degrees are many sigmas
    # at the truth both models give every ray its full density; a missing reading counts 0
    full = field_pf.log_likelihood(z, truth)[0]
    assert cast_pf.log_likelihood(z, truth)[0] == pytest.approx(full, abs=1e-6)
    z_missing = z.copy()
    z_missing[2] = np.nan
    assert field_pf.log_likelihood(z_missing, truth)[0] == pytest.approx(full * 7 / 8, rel=1e-3)
    # a reading no pose explains costs a bounded amount (the mixture's uniform part)
    z_bad = z.copy()
    z_bad[0] = 0.01
    drop = full - field_pf.log_likelihood(z_bad, truth)[0]
    assert 0 < drop < 12


def test_particle_filter_interface_and_moments(room) -> None:
    pf = make_localizer("pf", room, seed=4)
    with pytest.raises(RuntimeError, match="before reset"):
        pf.predict({"d_left": 0.0, "d_right": 0.0, "gyro_z": 0.0})
    x0 = np.array([1.75, 0.75, math.pi - 0.01])
    P0 = np.diag([1e-4, 1e-4, 1e-3])
    pf.reset(x0, P0)
    assert pf.n_particles == pf.min_particles
    # the heading's circular mean: particles either side of +-pi average near pi, not 0
    assert abs(wrap_angle(pf.x[2] - x0[2])) < 0.01
    assert np.allclose(pf.P, pf.P.T) and np.all(np.linalg.eigvalsh(pf.P) > 0)
    assert pf.P[2, 2] == pytest.approx(1e-3, rel=0.2)
    assert pf.weights.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="u must"):
        pf.predict([1.0, 2.0])
    with pytest.raises(ValueError, match="8 range readings"):
        pf.update(np.zeros(3))
    with pytest.raises(ValueError, match="inf"):
        pf.update(np.full(8, np.inf))
    with pytest.raises(ValueError, match="likelihood"):
        ParticleLocalization(RangeModel("seed-room-a"), likelihood="sonar")
    with pytest.raises(ValueError, match="RangeModel"):
        ParticleLocalization(None)
    with pytest.raises(ValueError, match="alpha_fast"):
        ParticleLocalization(RangeModel("seed-room-a"), alpha_slow=0.2, alpha_fast=0.1)
    # moments of hand-made particles
    parts = np.array([[0.0, 0.0, math.pi - 0.1], [2.0, 0.0, -math.pi + 0.1]])
    x, P = particle_moments(parts, np.array([0.5, 0.5]))
    assert x[:2] == pytest.approx([1.0, 0.0]) and abs(abs(x[2]) - math.pi) < 1e-9
    assert P[0, 0] == pytest.approx(1.0) and P[2, 2] == pytest.approx(0.01, rel=1e-6)
    # the global reset: uniform over the free floor, every heading, max_particles of them
    pf.reset_global()
    parts = pf.particles
    assert len(parts) == pf.max_particles
    assert signed_distance("seed-room-a", parts[:, :2]).min() > ROBOT_RADIUS - 0.011
    assert np.ptp(parts[:, 2]) > 6.2


def test_the_estimate_is_the_heaviest_mode() -> None:
    rng = np.random.default_rng(8)
    a = rng.normal([1.0, 1.0, math.pi - 0.01], [0.01, 0.01, 0.02], (700, 3))  # astride +-pi
    a[:, 2] = wrap_angle(a[:, 2])
    b = rng.normal([4.0, 3.0, -1.0], 0.01, (300, 3))
    parts, w = np.vstack([a, b]), np.full(1000, 1e-3)
    x, P = mode_moments(parts, w)
    mode, _ = particle_moments(a, np.full(700, 1 / 700))
    assert x[:2] == pytest.approx(mode[:2], abs=1e-9)
    assert abs(wrap_angle(x[2] - mode[2])) < 1e-9
    # the mean of both lies between the modes, where no particle is
    mean, _ = particle_moments(parts, w)
    assert np.hypot(*(mean[:2] - x[:2])) > 1.0
    # P: the second moment about x, the far mode's offset in it
    assert P[0, 0] == pytest.approx(0.3 * 3.0**2, rel=0.02)
    assert P[1, 1] == pytest.approx(0.3 * 2.0**2, rel=0.02)
    assert np.allclose(P, P.T) and np.all(np.linalg.eigvalsh(P) > 0)
    # one mode: its moments
    x1, P1 = mode_moments(a, np.full(700, 1 / 700))
    assert np.allclose(x1, mode) and np.allclose(P1, particle_moments(a, np.full(700, 1 / 700))[1])


def test_augmented_mcl_averages_start_once_the_belief_has_settled(room) -> None:
    # From the uniform belief the readings' likelihood is far below a right belief's; the
    # averages start with the first update that needs no annealing.
    rng = np.random.default_rng(9)
    z = read_sensors(room, rng)["ranges"]
    truth = _pose(room)
    pf = make_localizer("pf", room, seed=9)
    pf.reset_global()
    for _ in range(100):
        pf.update(z)
        if pf.sigma_eff == pf.range_sigma:
            break
        assert pf._w_slow is None and pf._w_fast is None
    assert pf.sigma_eff == pf.range_sigma and pf._w_slow is not None
    known = make_localizer("pf", room, seed=9)
    known.reset(truth, np.diag([1e-6, 1e-6, 1e-6]))
    known.update(z)
    assert known._w_slow is not None  # a Gaussian start averages from the first update
    assert pf._w_slow > 0.5 * known._w_slow


def test_a_particle_driven_into_a_wall_stops_against_it(room) -> None:
    pf = make_localizer("pf", room, seed=5, particles=50, motion_scale=0.0)
    # tile (6, 1): the wall of row 7 is 0.25 m south of its centre
    x0 = np.array([0.75, 0.75, -math.pi / 2])
    pf.reset(x0, np.diag([1e-8, 1e-8, 1e-8]))
    assert signed_distance("seed-room-a", [x0[:2]])[0] == pytest.approx(0.25)
    # the encoders count 15 cm towards the wall (the wheels slip against it): the bumper
    # stopped the robot somewhere along the step, its centre at least a radius from the face
    turns = 0.15 / pf.wheel_radius
    pf.predict({"d_left": turns, "d_right": turns, "gyro_z": 0.0})
    gaps = signed_distance("seed-room-a", pf.particles[:, :2])
    assert pf.pushed == 50
    assert gaps.min() > ROBOT_RADIUS - 1e-3 and gaps.max() < 0.25
    # a uniform share of the 15 cm: 7 of 15 cm end at the face, the rest short of it
    at_face = np.mean(gaps < ROBOT_RADIUS + 1e-3)
    assert 0.3 < at_face < 0.65 and np.ptp(gaps[gaps > ROBOT_RADIUS + 1e-3]) > 0.04
    assert pf.particles[:, 0] == pytest.approx(0.75, abs=1e-3)
    # a particle whose centre would lie inside the wall cannot be: it loses its weight
    pf.reset(x0, np.diag([1e-8, 1e-8, 1e-8]))
    parts = pf.particles
    parts[:25, 1] = 0.3  # 20 cm into the wall
    pf._set(parts)
    pf.predict({"d_left": 0.0, "d_right": 0.0, "gyro_z": 0.0})
    assert pf.infeasible == 25 and pf.weights[:25].sum() == 0.0
    assert pf.x[1] == pytest.approx(0.75, abs=1e-4)


def test_push_tiles_make_the_particles_slide() -> None:
    env = gym.make("robolab/Cleaner-v0", layout="seed-room-wind", sensor_noise=0.0)
    raw = env.unwrapped
    assert make_localizer("pf", raw).push == PushSlide.for_force(30.0)
    assert PushSlide.for_force(30.0).accel == pytest.approx(PushSlide().accel)  # measured there
    exact = PushSlide(spread=0.0, jitter=0.0)
    pf = make_localizer("pf", raw, seed=7, particles=2000, motion_scale=0.0, push=exact)
    rest = {"d_left": 0.0, "d_right": 0.0, "gyro_z": 0.0}
    dt, a, b = pf.dt, exact.accel * pf.dt**2, exact.brake * pf.dt**2  # m per step per step
    # tile (1, 4) of seed-room-wind is a yellow tile: it pushes south (-y)
    assert raw.layout.char((1, 4)) == "Y"
    x0 = np.array([*raw.frame.center((1, 4)), 0.0])
    pf.reset(x0, np.diag([1e-8, 1e-8, 1e-8]))
    steps = []
    for _ in range(3):  # on the tile the slide gains speed: the k-th step a (k - 1/2)
        before = pf.particles[:, 1]
        pf.predict(rest)
        steps.append(float((pf.particles[:, 1] - before).mean()))
    assert steps == pytest.approx([-0.5 * a, -1.5 * a, -2.5 * a], rel=1e-6)
    # put on a plain tile, they slide on, losing b a step, until they stop
    x1 = np.array([*raw.frame.center((2, 3)), 0.0])
    moved = pf.particles
    moved[:, :2] = x1[:2]
    pf._set(moved, slide=pf._slide)
    slides = []
    for _ in range(4):
        before = pf.particles[:, 1]
        pf.predict(rest)
        slides.append(float((pf.particles[:, 1] - before).mean()))
    assert slides == pytest.approx([-(3 * a - b), -(3 * a - 2 * b), 0.0, 0.0], abs=1e-9)
    # the spreads: each step's gain drawn with a relative spread, and a jitter while sliding
    pf = make_localizer("pf", raw, seed=7, particles=4000, motion_scale=0.0)
    pf.reset(x0, np.diag([1e-8, 1e-8, 1e-8]))
    pf.predict(rest)
    shift = pf.particles[:, :2] - x0[:2]
    m = pf.push
    assert shift[:, 1].mean() == pytest.approx(-0.5 * a, abs=3e-4)
    assert shift[:, 1].std() == pytest.approx(math.hypot(0.5 * a * m.spread, m.jitter), rel=0.1)
    assert shift[:, 0].std() == pytest.approx(m.jitter, rel=0.1)
    assert dt == pytest.approx(0.05)
    # a particle that never met a push tile does not move
    pf.reset(x1, np.diag([1e-8, 1e-8, 1e-8]))
    pf.predict(rest)
    assert np.abs(pf.particles[:, :2] - x1[:2]).max() < 1e-3
    # the push grows with the force beyond the wheels' grip; no force, no push model
    assert PushSlide.for_force(60.0).accel == pytest.approx(11.4)
    assert PushSlide.for_force(15.0).accel == 0.0
    calm = gym.make("robolab/Cleaner-v0", layout="seed-room-wind", push_force=0.0)
    assert make_localizer("pf", calm.unwrapped).push is None
    with pytest.raises(ValueError, match="PushSlide.accel"):
        PushSlide(accel=-1.0)
    with pytest.raises(ValueError, match="PushSlide or None"):
        ParticleLocalization(RangeModel("seed-room-wind"), push=(0.1, 0.0, 0.0))
    env.close()
    calm.close()


def test_a_robot_driving_along_a_push_is_tracked() -> None:
    # Driving up across seed-room-wind's blue tile (it pushes up too), the robot stays on it
    # for seven steps and leaves it sliding 8 to 10 cm a step beyond its odometry. Measured
    # (3 seeds): the PF's position error at most 4.8 to 6.4 cm, 1 cm or less at the end; a
    # fixed displacement per step on and after the tile (2.3 cm, then 3.4, 2.4, 1.4, 0.3)
    # lost the robot, 0.47 to 1.19 m off.
    env = gym.make("robolab/Cleaner-v0", layout="seed-room-wind", sensor_noise=0.0)
    obs, _ = env.reset(seed=0)
    raw = env.unwrapped
    assert raw.layout.char((4, 6)) == "B"
    for seed in range(3):
        x0 = np.array([*raw.frame.center((5, 6)), math.pi / 2])
        obs = place_robot(raw, x0, obs)
        rng = np.random.default_rng(seed)
        pf = make_localizer("pf", raw, seed=seed)
        pf.reset(x0, np.diag([1e-6, 1e-6, 1e-6]))
        reading = read_sensors(raw, rng)
        errors = []
        for _ in range(30):
            obs, *_ = env.step(np.array([1.0, 1.0]))
            new = read_sensors(raw, rng)
            x, _ = pf.step(odometry_input(reading, new), new["ranges"])
            reading = new
            errors.append(math.hypot(*(x[:2] - raw.robot_position())))
        assert raw.robot_position()[1] > 2.5  # it crossed the tile and slid on
        assert max(errors) < 0.08 and errors[-1] < 0.02
    env.close()


def test_particle_filter_tracks_as_well_as_the_ekf() -> None:
    # Measured (seed-room-a, the exact walk, 3 runs x 200 steps): position RMSE PF 3.0 mm,
    # EKF 3.2 mm; 20 runs x 400 steps: see the README.
    out = run_localization("seed-room-a", steps=200, runs=3, estimators=("ekf", "pf"))
    ekf, pf = out["estimators"]["ekf"], out["estimators"]["pf"]
    assert pf["rmse_position"] < 1.2 * ekf["rmse_position"]
    assert pf["rmse_heading"] < 1.5 * ekf["rmse_heading"]
    lo, hi = chi2_band(3, 3)
    assert lo < pf["anees"] < hi
    assert pf["localisation"] is None  # a known start: nothing to find


def test_localisation_scores() -> None:
    dt = 0.1
    e = np.zeros((3, 11, 3))
    e[0, :4, 0] = 1.0  # found at step 4, kept
    e[1, :, 2] = 0.1  # heading never within 3 degrees
    e[2, 7, 1] = 0.06  # lost again at step 7, found at step 8
    s = localisation_scores(e, dt, target_seconds=0.5)
    assert s["seconds"][1] is None
    assert s["seconds"][0] == pytest.approx(0.4) and s["seconds"][2] == pytest.approx(0.8)
    assert s["localised"] == 2 and s["within_target"] == 1
    assert s["median_seconds"] == pytest.approx(0.6) and s["max_seconds"] == pytest.approx(0.8)
    assert s["curve"].tolist()[-1] == pytest.approx(2 / 3)
    after = localisation_scores(e, dt, from_step=5)
    assert after["seconds"][0] == 0.0 and after["from_seconds"] == pytest.approx(0.5)


def test_placement_and_the_uninformed_prior(room) -> None:
    rng = np.random.default_rng(6)
    for _ in range(50):
        pose, tile = random_free_pose(room, rng, avoid=(6, 3))
        assert tile != (6, 3) and room.frame.tile_at(pose[0], pose[1]) == tile
        assert signed_distance("seed-room-a", [pose[:2]])[0] >= ROBOT_RADIUS
    x0, P0 = uninformed_prior(room)
    centres = np.array([room.frame.center(t) for t in room.layout.free_tiles])
    assert x0[:2] == pytest.approx(centres.mean(axis=0))
    assert P0[2, 2] == pytest.approx(math.pi**2 / 3)
    assert np.all(np.linalg.eigvalsh(P0) > 0)


@pytest.mark.slow
def test_global_localisation_finds_the_robot_and_the_ekf_does_not() -> None:
    # The robot is put at a random free pose of seed-office (four rooms off a corridor) and
    # bounces about; the particle filter starts from the uniform belief. Measured (seeds 0
    # and 1): localised for good after 0.45 s and 0.9 s.
    out = run_localization(
        "seed-office",
        steps=100,
        runs=2,
        estimators=("pf", "ekf"),
        policy="bounce",
        start="random",
    )
    pf, ekf = out["estimators"]["pf"]["localisation"], out["estimators"]["ekf"]["localisation"]
    assert pf["localised"] == 2 and pf["max_seconds"] < 3.0
    assert ekf["localised"] == 0
    err = out["true"][:, -1] - out["estimators"]["pf"]["x"][:, -1]
    assert np.hypot(err[:, 0], err[:, 1]).max() < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("seed", [23, 27])
def test_both_of_two_rooms_that_look_alike_are_kept(seed: int) -> None:
    # seed-office's two right-hand rooms are each other turned by 180 degrees but for their
    # doors: while the robot sees no door the readings fit both equally. Measured: with
    # 500 particles the right room's mode died out within 5 to 7 s and neither run was
    # localised in 60 s; kept by spread_particles, a ray through a door picks the right one
    # (localised after 4.7 and 7.2 s).
    out = run_localization(
        "seed-office", steps=200, seed=seed, estimators=("pf",), policy="bounce", start="random"
    )
    loc = out["estimators"]["pf"]["localisation"]
    assert loc["localised"] == 1 and loc["seconds"][0] < 10.0


@pytest.mark.slow
def test_a_kidnapped_robot_is_found_again() -> None:
    # Known start on seed-room-a, picked up after 2 s and put down on another tile: augmented
    # MCL injects random particles once the readings stop fitting. Measured: found again
    # after 1.4 s and 2.1 s; the EKF keeps believing the old place.
    out = run_localization(
        "seed-room-a",
        steps=240,
        runs=2,
        estimators=("pf", "ekf"),
        policy="bounce",
        kidnap_at=2.0,
    )
    pf, ekf = out["estimators"]["pf"]["localisation"], out["estimators"]["ekf"]["localisation"]
    assert pf["from_seconds"] == pytest.approx(2.0)
    assert pf["localised"] == 2 and pf["max_seconds"] < 8.0
    assert ekf["localised"] == 0


# -- the cart-pole: the particle filter against the Kalman filter -----------------------------
@pytest.mark.slow
def test_cartpole_particle_filter_approaches_the_kalman_filter() -> None:
    # On the linear-Gaussian model the Kalman filter is the exact MMSE estimator: the
    # particle filter's RMSE falls toward it as particles grow. Measured (4 runs x 250
    # steps, burn-in 100): the worst component's ratio 1.146 at 100, 1.012 at 1,000, 1.018
    # at 10,000; ANEES of the 10,000 3.73 (band 2.2 to 6.2).
    env = gym.make("robolab/CartPoleContinuous-v0")
    models = CartPoleModels(env)
    sensors = SensorModel(models.model, names=ENCODERS)
    traj = simulate(models, sensors, 4, 250, seed=11)
    x0, P0 = models.initial_belief()
    kf = run_estimator(make_estimator("kf", models, sensors), traj, x0, P0).rmse(100)
    worst = {}
    for n in (100, 1_000, 10_000):
        pf = make_estimator("pf", models, sensors, particles=n, seed=12)
        run = run_estimator(pf, traj, x0, P0)
        worst[n] = float(np.max(run.rmse(100) / kf))
        if n == 10_000:
            lo, hi = chi2_band(4, 4)
            assert lo < run.anees(100) < hi
    # a hundred particles are far off; from a thousand on the difference is Monte Carlo
    # noise of these few runs (the benchmark's 50 runs x 500 steps: 1.011 and 1.009)
    assert worst[100] > 1.1 > max(worst[1_000], worst[10_000])
    assert worst[10_000] < 1.05
    env.close()
