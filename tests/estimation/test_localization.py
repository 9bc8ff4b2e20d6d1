"""Localisation of the cleaner: odometry, the rangefinder model, dead reckoning, EKF and UKF.

Figures measured when these tests were written (seed-room-a, the exact covering walk,
sensor noise at the MJCF sigmas), measured on the 10 ms physics (5 steps of 10 ms
a control step, sphere wheels):

* straight drive at full speed, 60 steps (1.17 m): dead-reckoning error +2.3 cm along the
  path (the encoders overstate travel by 1.9 %: the wheels' effective rolling radius is a
  little under 0.035 m), 0.7 mm across, 0.2 mrad of heading; NEES 4.9 (seed 3).
* spin in place at 0.6 of full wheel speed, 40 steps (4.0 rad): heading error 0.6 mrad
  with the gyro, 0.20 rad from the encoders alone (the wheels scrub; the effective track
  is 0.24 m, not 0.23 m); the centre drifts 3 mm.
* the ray-cast range model agrees with MuJoCo's rangefinders to 1e-14 m on every ray from
  300 random poses per layout.
* 3 runs x 300 steps: position RMSE dead reckoning 93 mm, EKF 3.2 mm, UKF 3.1 mm; heading
  RMSE 0.048 / 0.0053 / 0.0055 rad; ANEES DR 2.16, EKF 2.32, UKF 2.30 (95 % band for 3 runs:
  0.90 to 6.34), 97 / 90 / 90 % of the steps inside the band; NIS per reading 0.97.
"""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import scipy.stats

import robolab  # noqa: F401  (registers the env ids)
from robolab.envs.cartpole import wrap_angle
from robolab.estimation.localization import (
    DeadReckoning,
    EKFLocalization,
    UKFLocalization,
    make_localizer,
    run_localization,
    scaled_noise,
)
from robolab.estimation.metrics import chi2_band
from robolab.estimation.odometry import (
    CleanerGeometry,
    OdometryNoise,
    odometry_input,
    odometry_jacobians,
    odometry_step,
    process_noise,
    read_sensors,
    residual_x,
    state_mean,
)
from robolab.estimation.rangefinder import RangeModel, layout_boxes

CHI2_999_3 = float(scipy.stats.chi2.ppf(0.999, 3))  # 16.27


def _env(layout: str = "seed-room-a", seed: int = 0):
    env = gym.make("robolab/Cleaner-v0", layout=layout, sensor_noise=0.0)
    env.reset(seed=seed)
    return env, env.unwrapped


def _pose(raw) -> np.ndarray:
    return np.array((*raw.robot_position(), raw.robot_heading()))


# -- angles and the motion model -----------------------------------------------------------------
def test_wrap_angle_is_half_open() -> None:
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    a = wrap_angle(np.linspace(-20, 20, 1001))
    assert np.all(a >= -math.pi) and np.all(a < math.pi)
    assert np.allclose(np.sin(a), np.sin(np.linspace(-20, 20, 1001)))


@pytest.mark.parametrize("use_gyro", [True, False])
def test_odometry_jacobians_match_finite_differences(use_gyro: bool) -> None:
    args = (0.5, 0.62, 1.3, 0.05, 0.035, 0.23)
    for x in (np.array([1.0, 2.0, 0.3]), np.array([0.4, -1.0, 3.1])):
        F, L = odometry_jacobians(x, *args, use_gyro=use_gyro)
        eps = 1e-6
        F_fd = np.empty((3, 3))
        for i in range(3):
            dx = eps * np.eye(3)[i]
            F_fd[:, i] = residual_x(
                odometry_step(x + dx, *args, use_gyro=use_gyro),
                odometry_step(x - dx, *args, use_gyro=use_gyro),
            ) / (2 * eps)
        assert np.allclose(F, F_fd, atol=1e-7)
        L_fd = np.empty((3, 3))
        for i in range(3):
            du = np.array(args[:3])
            du[i] += eps
            up = odometry_step(x, *du, *args[3:], use_gyro=use_gyro)
            du[i] -= 2 * eps
            down = odometry_step(x, *du, *args[3:], use_gyro=use_gyro)
            L_fd[:, i] = residual_x(up, down) / (2 * eps)
        assert np.allclose(L[:, :3], L_fd, atol=1e-7)
        # The fourth noise input is sideways slip: a unit vector normal to the mid-heading.
        assert np.hypot(*L[:2, 3]) == pytest.approx(1.0) and L[2, 3] == 0.0


def test_odometry_step_straight_and_arc() -> None:
    r, track, dt = 0.035, 0.23, 0.05
    x = odometry_step([1.0, 1.0, 0.0], 1.0, 1.0, 0.0, dt, r, track)
    assert np.allclose(x, [1.035, 1.0, 0.0])
    # A quarter circle in one step: the chord of an arc of radius R = ds / dtheta.
    ds, dtheta = 0.1, math.pi / 2
    d = ds / r
    x = odometry_step([0.0, 0.0, 0.0], d, d, dtheta / dt, dt, r, track)
    R = ds / dtheta
    assert np.allclose(x, [R, R, math.pi / 2])
    # From the encoders only, the same turn from a wheel speed difference.
    dl, dr = (ds - dtheta * track / 2) / r, (ds + dtheta * track / 2) / r
    assert np.allclose(
        odometry_step([0, 0, 0], dl, dr, 0.0, dt, r, track, False), [R, R, math.pi / 2]
    )


def test_process_noise_is_a_covariance_that_grows_with_motion() -> None:
    x = np.array([1.0, 1.0, 0.4])
    still = process_noise(x, 0.0, 0.0, 0.0, 0.05, 0.035, 0.23)
    moving = process_noise(x, 0.5, 0.5, 0.0, 0.05, 0.035, 0.23)
    spinning = process_noise(x, -0.5, 0.5, 3.0, 0.05, 0.035, 0.23)
    for Q in (still, moving, spinning):
        assert np.allclose(Q, Q.T) and np.all(np.linalg.eigvalsh(Q) >= -1e-18)
    assert np.trace(moving[:2, :2]) > 10 * np.trace(still[:2, :2])
    assert spinning[2, 2] > 10 * moving[2, 2]
    with pytest.raises(ValueError, match="wheel_slip"):
        OdometryNoise(wheel_slip=-1.0)


def test_a_skid_widens_the_process_noise() -> None:
    # Encoders and gyro that disagree on the turn (the wheels skid, the 10 ms
    # physics) widen Q by the skid terms; without the track (or agreeing) they add nothing.
    noise = OdometryNoise(wheel_skid=50.0, gyro_skid=0.5)
    r, track, dt = 0.035, 0.23, 0.05
    agree = noise.covariance(-0.5, 0.5, r * 1.0 / track / dt, dt, r, track)
    assert np.allclose(agree, noise.covariance(-0.5, 0.5, r * 1.0 / track / dt, dt, r))
    skid = noise.covariance(-0.5, 0.5, 0.0, dt, r, track)  # the wheels turn, the gyro does not
    k2 = (r * 1.0 / track) ** 2
    base = noise.covariance(-0.5, 0.5, 0.0, dt, r)
    assert skid[0, 0] - base[0, 0] == pytest.approx(50.0 * k2)
    assert skid[2, 2] - base[2, 2] == pytest.approx(0.5 * k2 / dt**2)
    x = np.array([1.0, 1.0, 0.4])
    Q_skid = process_noise(x, -0.5, 0.5, 0.0, dt, r, track, noise)
    Q_agree = process_noise(x, -0.5, 0.5, r * 1.0 / track / dt, dt, r, track, noise)
    assert Q_skid[2, 2] > 10 * Q_agree[2, 2]


def test_the_odometry_fit_recovers_finite_slip_terms() -> None:
    # The fit behind OdometryNoise's defaults, on a short walk: every term finite and >= 0,
    # the per-step errors of the order the docstring quotes (2.8 mm, 5.7 mrad over 3 x 1000).
    from robolab.estimation.odometry_fit import fit_odometry_noise

    fit = fit_odometry_noise(steps=150, runs=1, windows=(1, 5))
    for name, values in fit.per_window.items():
        assert len(values) == 2 and all(np.isfinite(v) and v >= 0 for v in values), name
    assert fit.dt == pytest.approx(0.05)
    assert 5e-4 < fit.rms["travel"] < 1e-2
    assert 1e-3 < fit.rms["heading"] < 3e-2
    assert fit.recommended["wheel_skid"] > 0


def _dead_reckon(action, steps, pose, seed, use_gyro=True):
    env, raw = _env("empty-10x10", seed)
    raw.set_pose(*pose)
    rng = np.random.default_rng(seed)
    dr = DeadReckoning(dt=raw.dt, wheel_radius=raw.wheel_radius, track=raw.track, use_gyro=use_gyro)
    start = _pose(raw)
    dr.reset(start, np.eye(3) * 1e-10)
    reading = read_sensors(raw, rng)
    for _ in range(steps):
        env.step(np.asarray(action, dtype=np.float32))
        new = read_sensors(raw, rng)
        dr.step(odometry_input(reading, new))
        reading = new
    truth = _pose(raw)
    err = dr.x - truth
    err[2] = wrap_angle(err[2])
    return err, float(err @ np.linalg.solve(dr.P, err)), truth - start


def test_odometry_reproduces_a_straight_drive() -> None:
    # 60 steps at full speed from rest, east along an empty room: 1.18 m.
    err, nees, moved = _dead_reckon((1.0, 1.0), 60, (1.0, 2.75, 0.0), seed=3)
    assert moved[0] == pytest.approx(1.18, abs=0.02)
    # Measured +2.3 cm along the path (encoders overstate travel by 1.9 %), 0.7 mm across.
    assert 0.0 < err[0] < 0.03
    assert abs(err[1]) < 0.005 and abs(err[2]) < 0.01
    assert nees < CHI2_999_3  # within what the odometry's own covariance expects


def test_odometry_reproduces_a_spin_in_place() -> None:
    # 40 steps of (-0.6, 0.6): a counter-clockwise spin of about 4 rad.
    err_gyro, nees_gyro, moved = _dead_reckon((-0.6, 0.6), 40, (2.75, 2.75, 0.3), seed=1)
    err_enc, nees_enc, _ = _dead_reckon((-0.6, 0.6), 40, (2.75, 2.75, 0.3), 1, use_gyro=False)
    assert np.hypot(*moved[:2]) < 0.01
    assert wrap_angle(moved[2]) == pytest.approx(wrap_angle(4.04), abs=0.1)
    assert np.hypot(*err_gyro[:2]) < 0.005
    # Measured: 0.6 mrad with the gyro, 0.20 rad from the scrubbing wheels alone.
    assert abs(err_gyro[2]) < 0.03
    assert abs(err_enc[2]) > 2 * abs(err_gyro[2])
    assert nees_gyro < CHI2_999_3 and nees_enc < CHI2_999_3


# -- sensors ---------------------------------------------------------------------------------
def test_read_sensors_noise_and_no_return() -> None:
    env, raw = _env()
    env.step(np.array([1.0, 0.6], dtype=np.float32))
    clean = read_sensors(raw, np.random.default_rng(0), noise_scale=0.0)
    # refresh: the readings belong to the current state (qpos), not the last physics step's start.
    wheel = raw.model.joint("left_wheel").qposadr[0]
    assert clean["left_encoder"] == pytest.approx(raw.data.qpos[wheel], abs=1e-12)
    assert np.allclose(clean["ranges"], raw.data.sensordata[raw.range_addresses])
    rng = np.random.default_rng(1)
    reads = [read_sensors(raw, rng, noise_scale=2.0, refresh=False) for _ in range(3000)]
    enc = np.array([r["left_encoder"] for r in reads]) - clean["left_encoder"]
    gyro = np.array([r["gyro_z"] for r in reads]) - clean["gyro_z"]
    ranges = np.array([r["ranges"] for r in reads]) - clean["ranges"]
    assert enc.std() == pytest.approx(2 * 0.002, rel=0.1)
    assert gyro.std() == pytest.approx(2 * 0.005, rel=0.1)
    assert ranges.std(axis=0) == pytest.approx(np.full(8, 2 * 0.01), rel=0.1)
    # Outside the room, facing away from it, the rays see nothing: MuJoCo's -1 reads NaN.
    raw.set_pose(-20.0, -20.0, math.radians(-135))
    out = read_sensors(raw, np.random.default_rng(2))
    assert np.isnan(out["ranges"][0]) and not np.isnan(out["ranges"]).all()
    with pytest.raises(ValueError, match="noise_scale"):
        read_sensors(raw, rng, noise_scale=-1.0)
    u = odometry_input(clean, {**clean, "left_encoder": clean["left_encoder"] + 0.1})
    assert u == pytest.approx({"d_left": 0.1, "d_right": 0.0, "gyro_z": clean["gyro_z"]})


# -- the range model ---------------------------------------------------------------------------------
@pytest.mark.parametrize("layout", ["seed-room-a", "seed-room-b"])
def test_layout_boxes_are_the_room_geoms(layout: str) -> None:
    _, raw = _env(layout)
    m = raw.model
    geoms = []
    for i in range(m.ngeom):
        name = m.geom(i).name
        if name.startswith(("wall_", "obstacle_", "boundary_")):
            (px, py, _), (sx, sy, sz) = m.geom_pos[i], m.geom_size[i]
            geoms.append((px - sx, px + sx, py - sy, py + sy, 2 * sz))
    boxes = layout_boxes(layout, raw.frame.tile_size)
    assert len(boxes) == len(geoms)
    assert np.allclose(np.array(sorted(map(tuple, boxes))), np.array(sorted(geoms)))
    if layout == "seed-room-b":
        assert np.any(np.isclose(boxes[:, 4], 0.12))  # the no-entry boxes are there


@pytest.mark.parametrize("layout", ["seed-room-a", "seed-room-b"])
def test_range_model_matches_mujoco_rangefinders(layout: str) -> None:
    _, raw = _env(layout)
    from_env = RangeModel.from_env(raw)
    nominal = RangeModel(layout)  # sites from the nominal geometry: 0.171 m, every 45 deg
    rng = np.random.default_rng(7)
    free = raw.layout.free_tiles
    errors, nominal_errors, edges = [], [], []
    while len(errors) < 300:
        cx, cy = raw.frame.center(free[rng.integers(len(free))])
        x = np.array([cx + rng.uniform(-0.25, 0.25), cy + rng.uniform(-0.25, 0.25), 0.0])
        x[2] = rng.uniform(-math.pi, math.pi)
        b = from_env.boxes  # keep the robot clear of every box (it would not fit there)
        gap_x = np.maximum(np.maximum(b[:, 0] - x[0], x[0] - b[:, 1]), 0.0)
        gap_y = np.maximum(np.maximum(b[:, 2] - x[1], x[1] - b[:, 3]), 0.0)
        if np.hypot(gap_x, gap_y).min() < 0.18:
            continue
        raw.set_pose(*x)
        real = raw.data.sensordata[raw.range_addresses].copy()
        hits = from_env.cast(x)
        errors.append(hits.ranges - real)
        nominal_errors.append(nominal.ranges(x) - real)
        edges.append(hits.edge)
    errors, nominal_errors, edges = map(np.array, (errors, nominal_errors, edges))
    face = edges > 0.002  # the ray hits a face, not within 2 mm of its end
    assert face.mean() > 0.95
    assert np.abs(errors[face]).max() < 1e-3
    assert np.abs(nominal_errors[face]).max() < 1e-3
    # Measured: every ray agrees, corners included, to rounding.
    assert np.abs(errors).max() < 1e-6


def test_range_jacobian_matches_finite_differences() -> None:
    model = RangeModel("seed-room-b")
    rng = np.random.default_rng(3)
    checked = poses = 0
    while poses < 200:
        x = np.array([rng.uniform(0.7, 3.3), rng.uniform(0.7, 3.3), rng.uniform(-3, 3)])
        hits = model.cast(x)
        if np.any(hits.ranges <= 0):
            continue  # a ray starting inside a box
        poses += 1
        ok = hits.edge > 1e-4  # away from the jumps at the ends of faces
        h, H = model.ranges_and_jacobian(x)
        assert np.array_equal(h, hits.ranges)
        assert np.allclose(H[ok], model.jacobian_fd(x, 1e-7)[ok], atol=1e-4)
        checked += int(ok.sum())
    assert checked > 1500


def test_range_model_batches_and_smoothness() -> None:
    model = RangeModel("seed-room-a")
    poses = np.array([[1.25, 1.25, 0.1], [2.0, 3.2, -2.0], [0.8, 0.8, 1.5]])
    batch = model.ranges(poses)
    assert batch.shape == (3, 8)
    assert np.array_equal(batch[1], model.ranges(poses[1]))
    # Near the middle of a tile every ray is smooth for a small P; with a P of a tile, none.
    x = np.array([0.75, 0.8, 0.05])
    assert model.smooth(x, np.eye(3) * 1e-6).all()
    assert not model.smooth(x, np.eye(3) * 0.04).any()
    with pytest.raises(ValueError, match="poses"):
        model.ranges(np.zeros((2, 2)))


# -- the estimators ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def driven() -> dict:
    return run_localization("seed-room-a", steps=300, seed=0, runs=3)


def test_filters_beat_dead_reckoning(driven: dict) -> None:
    est = driven["estimators"]
    assert driven["true"].shape == (3, 301, 3)
    dr = est["dr"]["rmse_position"]
    # Measured: DR 93 mm, EKF 3.2 mm and UKF 3.1 mm over 3 runs x 300 steps.
    assert dr > 0.02
    for name in ("ekf", "ukf"):
        assert est[name]["rmse_position"] < 0.01
        assert est[name]["rmse_position"] < dr / 10
        assert est[name]["rmse_heading"] < est["dr"]["rmse_heading"] / 4
        assert est[name]["updates"] == 3 * 300
        assert np.all(np.isfinite(est[name]["x"]))
    # Dead reckoning's covariance grows (det F = 1 and Q >= 0, so det P never falls); the
    # filters' stays bounded.
    det = np.linalg.det(est["dr"]["P"])
    assert np.all(np.diff(det, axis=1) >= -1e-12 * det[:, 1:])
    P_dr = est["dr"]["P"][:, :, 0, 0] + est["dr"]["P"][:, :, 1, 1]
    assert P_dr[:, -1].min() > 50 * P_dr[:, 0].max()
    P_ekf = est["ekf"]["P"][:, 1:, 0, 0] + est["ekf"]["P"][:, 1:, 1, 1]
    assert P_ekf.max() < 1e-4


def test_anees_is_of_the_right_order(driven: dict) -> None:
    lo, hi = driven["estimators"]["ekf"]["anees_band"]
    assert (lo, hi) == pytest.approx(chi2_band(3, 3))
    assert (lo, hi) == pytest.approx((0.90, 6.34), abs=0.01)
    for name, e in driven["estimators"].items():
        # Measured: DR 2.16, EKF 2.32, UKF 2.30 (3 for a consistent estimator); the time average
        # of a consistent filter sits well inside the per-step band.
        assert lo < e["anees"] < hi, name
        assert e["anees_in_band"] > 0.7, name
        assert e["us_per_step"] > 0
    for name in ("ekf", "ukf"):
        e = driven["estimators"][name]
        assert 0.7 < e["anis_per_dof"] < 1.3
        assert np.all(e["nis_dof"] >= 1)


def test_filters_with_dropped_and_outlying_readings() -> None:
    res = run_localization(
        "seed-room-b",
        steps=200,
        seed=5,
        runs=1,
        estimators=("ekf", "ukf"),
        dropout=0.3,
        outliers=0.05,
    )
    for name, e in res["estimators"].items():
        readings = 200 * 8
        assert e["dropped"] == pytest.approx(0.3 * readings, rel=0.15), name
        assert e["gated"] >= 0.5 * 0.05 * readings, name  # most outliers are caught
        assert e["skipped"] == e["dropped"] + e["gated"] + e["unstable"]
        assert e["rmse_position"] < 0.01, name
    # Without the gate the same outliers wreck the estimate.
    ungated = run_localization(
        "seed-room-b",
        steps=200,
        seed=5,
        runs=1,
        estimators=("ekf",),
        dropout=0.3,
        outliers=0.05,
        estimator_kwargs={"ekf": {"gate": None}},
    )
    assert (
        ungated["estimators"]["ekf"]["rmse_position"]
        > 5 * res["estimators"]["ekf"]["rmse_position"]
    )


@pytest.fixture(params=["dr", "ekf", "ukf"])
def estimator(request: pytest.FixtureRequest):
    _, raw = _env()
    return make_localizer(request.param, raw)


X0 = np.array([0.75, 0.75, math.pi / 2])
P0 = np.diag([1e-4, 1e-4, 1e-4])
STILL = {"d_left": 0.0, "d_right": 0.0, "gyro_z": 0.0}


def test_dropped_readings_are_skipped_and_counted(estimator) -> None:
    estimator.reset(X0, P0)
    z = estimator.range_model.ranges(X0)
    z[[1, 4]] = np.nan
    z[6] = -1.0  # MuJoCo's no-return
    x, P = estimator.step(STILL, z)
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(P))
    if estimator.name == "dr":
        assert estimator.skipped == 0 and estimator.nis is None
        return
    assert estimator.dropped == 3 and estimator.skipped >= 3
    assert estimator.updates == 1 and estimator.nis_dof == 5 - estimator.unstable
    assert estimator.nis is not None and estimator.nis >= 0
    # No readings at all: no update, the prediction stands and P grows.
    P_before = estimator.P.copy()
    estimator.step(STILL, np.full(8, np.nan))
    assert estimator.dropped == 11 and estimator.updates == 1 and estimator.nis is None
    estimator.step(STILL, None)
    assert estimator.dropped == 11 and estimator.updates == 1 and estimator.steps == 3
    assert np.trace(estimator.P) >= np.trace(P_before)
    # One wild reading is gated; the estimate does not move towards it.
    z = estimator.range_model.ranges(estimator.x)
    z[2] += 0.5
    x_before = estimator.x.copy()
    x, _ = estimator.step(STILL, z)
    assert estimator.gated == 1
    assert np.hypot(*(x - x_before)[:2]) < 0.005


def test_bad_inputs_raise(estimator) -> None:
    with pytest.raises(RuntimeError, match="reset"):
        estimator.step(STILL, None)
    with pytest.raises(ValueError, match="not symmetric"):
        estimator.reset(X0, np.array([[1e-4, 1e-5, 0], [0, 1e-4, 0], [0, 0, 1e-4]]))
    with pytest.raises(ValueError, match="not positive definite"):
        estimator.reset(X0, np.diag([1e-4, -1e-4, 1e-4]))
    with pytest.raises(ValueError, match="3 x 3"):
        estimator.reset(X0, np.eye(2))
    with pytest.raises(ValueError, match="NaN or inf"):
        estimator.reset(X0, np.diag([np.nan, 1.0, 1.0]))
    with pytest.raises(ValueError, match="x0"):
        estimator.reset([1.0, 2.0], P0)
    with pytest.raises(ValueError, match="x0"):
        estimator.reset([1.0, np.nan, 0.0], P0)
    estimator.reset(X0, P0)
    with pytest.raises(ValueError, match="8 range readings"):
        estimator.step(STILL, np.ones(7))
    with pytest.raises(ValueError, match="inf"):
        estimator.step(STILL, np.full(8, np.inf))
    with pytest.raises(ValueError, match="missing"):
        estimator.step({"d_left": 0.0, "d_right": 0.0}, None)
    with pytest.raises(ValueError, match="finite"):
        estimator.step([0.0, np.nan, 0.0], None)
    with pytest.raises(ValueError, match="3 values"):
        estimator.step([0.0, 0.0], None)
    # The failed calls changed nothing.
    assert np.array_equal(estimator.x, X0) and estimator.steps == 0


def test_filters_need_a_range_model_and_valid_settings() -> None:
    for cls in (EKFLocalization, UKFLocalization):
        with pytest.raises(ValueError, match="RangeModel"):
            cls(None)
    model = RangeModel("seed-room-a")
    with pytest.raises(ValueError, match="range_sigma"):
        EKFLocalization(model, range_sigma=0.0)
    with pytest.raises(ValueError, match="gate probability"):
        EKFLocalization(model, gate=1.5)
    with pytest.raises(ValueError, match="track"):
        UKFLocalization(model, track=-1.0)
    with pytest.raises(ValueError, match="unknown estimator"):
        run_localization(steps=2, estimators=("pf",))


def test_ukf_handles_the_heading_across_pi() -> None:
    # Sigma points either side of +-pi average to +-pi, not to 0.
    sigmas = np.array([[0.0, 0.0, math.pi - 0.1], [0.0, 0.0, -math.pi + 0.1]])
    mean = state_mean(sigmas, np.array([0.5, 0.5]))
    assert abs(wrap_angle(mean[2] - math.pi)) < 1e-12
    model = RangeModel("seed-room-a")
    truth = np.array([1.25, 1.75, math.pi - 0.002])  # tile (4, 2), facing west
    rng = np.random.default_rng(0)
    for cls in (UKFLocalization, EKFLocalization):
        est = cls(model)
        est.reset([1.27, 1.74, -math.pi + 0.03], np.diag([4e-4, 4e-4, 2.5e-3]))
        for _ in range(10):
            z = model.ranges(truth) + 0.01 * rng.standard_normal(8)
            x, P = est.step(STILL, z)
        assert -math.pi <= x[2] < math.pi
        assert abs(wrap_angle(x[2] - truth[2])) < 0.01, cls.__name__
        assert np.hypot(*(x - truth)[:2]) < 0.005, cls.__name__
        assert np.all(np.linalg.eigvalsh(P) > 0) and est.updates >= 5


def test_runner_uses_synchronised_sensors() -> None:
    # The runner's true pose and the readings it feeds belong to the same instant: with
    # the noise off the EKF tracks to a fraction of the 4 mm a one-physics-step (10 ms) lag
    # would cost at speed (measured 0.51 mm; without OdometryNoise's skid terms 4.6 mm, the
    # filter gating the ranges after a skid at a turn's start).
    res = run_localization("seed-room-a", steps=60, seed=2, estimators=("ekf",), noise_scale=0.0)
    assert res["estimators"]["ekf"]["rmse_position"] < 1e-3
    env, raw = _env("seed-room-a", 2)
    for _ in range(8):  # to full speed, past the pitch of the start (1.5 degrees)
        env.step(np.array([1.0, 1.0], dtype=np.float32))
    # The env refreshes its rangefinders after a step (they would lag 10 ms, 4 mm at
    # speed): what it leaves in sensordata already matches a full mj_forward.
    after_step = raw.data.sensordata[raw.range_addresses].copy()
    mujoco.mj_forward(raw.model, raw.data)
    fresh = raw.data.sensordata[raw.range_addresses]
    model = RangeModel.from_env(raw)
    # Measured: 4.8e-5 m against the refreshed readings.
    assert np.abs(model.ranges(_pose(raw)) - fresh).max() < 1e-4
    np.testing.assert_allclose(after_step, fresh, atol=1e-12)


def test_absurd_inputs_never_give_a_nan_estimate(estimator) -> None:
    estimator.reset(X0, P0)
    # Readings of 1e308 m: gated, or (ungated) an overflowing update that is refused.
    x, P = estimator.step(STILL, np.full(8, 1e308))
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(P))
    ungated = type(estimator)(estimator.range_model, gate=None, smooth_spread=None)
    ungated.reset(X0, P0)
    x, P = ungated.step(STILL, np.full(8, 1e308))
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(P))
    if ungated.name != "dr":
        assert ungated.rejected == 1 and ungated.updates == 0
    # Wheel increments whose covariance overflows: ValueError, the state as it was.
    before = estimator.x.copy()
    with pytest.raises(ValueError, match="non-finite prediction"):
        estimator.step({"d_left": 1e308, "d_right": 1e308, "gyro_z": 0.0}, None)
    assert np.array_equal(estimator.x, before) and np.all(np.isfinite(estimator.P))


def test_dead_reckoning_has_its_own_noise_terms() -> None:
    # Dead reckoning integrates the odometry for hundreds of steps: its terms are the long
    # windows' (smaller skid and turn terms), the filters keep the short windows'.
    _, raw = _env()
    dr, ekf = make_localizer("dr", raw), make_localizer("ekf", raw)
    assert dr.noise == OdometryNoise.dead_reckoning()
    assert ekf.noise == OdometryNoise()
    assert dr.noise.wheel_skid < ekf.noise.wheel_skid
    assert dr.noise.gyro_skid < ekf.noise.gyro_skid
    assert OdometryNoise.dead_reckoning(wheel_skid=1.0).wheel_skid == 1.0
    # run_localization scales only the sensor sigmas, each estimator's own terms kept.
    kw = scaled_noise("dr", CleanerGeometry.from_env(raw), 2.0)
    assert kw["noise"].wheel_skid == OdometryNoise.dead_reckoning().wheel_skid
    assert kw["noise"].encoder_sigma == pytest.approx(
        2 * CleanerGeometry.from_env(raw).encoder_sigma
    )
    with pytest.raises(ValueError, match="unknown estimator"):
        scaled_noise("pf", CleanerGeometry.from_env(raw), 1.0)
