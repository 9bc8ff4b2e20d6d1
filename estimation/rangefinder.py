"""The cleaner's rangefinder model: expected distances by ray casting against the room's walls.

:class:`RangeModel` gives the expected rangefinder distances from a pose, by casting each ray
in 2-D against the axis-aligned wall and no-entry boxes that
:func:`robolab.envs.room.build_room` builds (:func:`layout_boxes`: wall runs, ``X`` runs and
the outer boundary), from each rangefinder's site on the rim; slab intersection vectorised
over poses x rays x boxes, and the analytic Jacobian of the hit face. :class:`RangeGate` is
the per-reading chi-square gate the localisers put in front of an update.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.stats

from robolab.checks import check_number
from robolab.envs.room import OBSTACLE_HEIGHT, WALL_HEIGHT
from robolab.estimation.odometry import CleanerGeometry, as_cleaner, nominal_geometry
from robolab.layouts import NO_ENTRY, WALL, Layout, get_layout

__all__ = ["RangeGate", "RangeModel", "RayHits", "check_ranges", "layout_boxes"]


def check_ranges(z: Any, n_rays: int | None) -> np.ndarray | None:
    """Range readings ``z`` (m) as a float array of ``n_rays`` entries (any 1-D size for
    None), or None for None; ValueError naming what is wrong (a wrong size, inf: a missing
    reading is NaN)."""
    if z is None:
        return None
    try:
        z = np.asarray(z, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"z must be an array of range readings, got {z!r}") from err
    if n_rays is None:
        if z.ndim != 1:
            raise ValueError(f"z must be a 1-D array of range readings, got shape {z.shape}")
        return z
    if z.shape != (n_rays,):
        raise ValueError(
            f"z must hold {n_rays} range readings (one per rangefinder), got shape {z.shape}"
        )
    if np.any(np.isinf(z)):
        raise ValueError("z holds inf; mark a missing reading with NaN")
    return z


def layout_boxes(
    layout: str | Layout, tile_size: float = 0.5, min_height: float = 0.0
) -> np.ndarray:
    """The solid boxes of a room as rows ``(x0, x1, y0, y1, height)``.

    Exactly what :func:`robolab.envs.room.build_room` builds: a box per run of ``#`` in a row
    (0.25 m high), a box per run of ``X`` (0.12 m), and the four boxes of the outer boundary
    (half a tile thick). Boxes lower than ``min_height`` are left out.
    """
    layout = get_layout(layout)
    s = float(tile_size)
    rows = layout.height
    boxes = []
    for r, row in enumerate(layout.rows):
        top, bottom = (rows - r) * s, (rows - r - 1) * s
        for char, height in ((WALL, WALL_HEIGHT), (NO_ENTRY, OBSTACLE_HEIGHT)):
            start = None
            for c, ch in enumerate(row + "\0"):
                if ch == char and start is None:
                    start = c
                elif ch != char and start is not None:
                    boxes.append((start * s, c * s, bottom, top, height))
                    start = None
    t = s / 2
    width, height = layout.width * s, rows * s
    boxes += [
        (-t, width + t, -t, 0.0, WALL_HEIGHT),
        (-t, width + t, height, height + t, WALL_HEIGHT),
        (-t, 0.0, 0.0, height, WALL_HEIGHT),
        (width, width + t, 0.0, height, WALL_HEIGHT),
    ]
    out = np.array(boxes, dtype=float)
    return out[out[:, 4] > min_height]


@dataclass(frozen=True)
class RayHits:
    """Where the rays of :meth:`RangeModel.cast` end, each array shaped like the ranges.

    ``ranges`` (m; NaN if the ray hits nothing), ``axis`` (0: the face hit is normal to x, 1:
    to y; -1 no hit), ``box`` (row of :attr:`RangeModel.boxes`; -1 no hit), ``edge`` (m, the
    distance from the hit point to the nearest end of the face hit: small near corners,
    where a slightly different ray can hit another face), ``hx``, ``hy`` (the hit point).
    """

    ranges: np.ndarray
    axis: np.ndarray
    box: np.ndarray
    edge: np.ndarray
    hx: np.ndarray
    hy: np.ndarray


class RangeModel:
    """Expected rangefinder distances from a pose, by 2-D ray casting against the room's boxes.

    Ray ``i`` starts at the rangefinder site, ``site_radius`` out on the rim at angle
    ``2 pi i / n_rays`` counter-clockwise from ahead, and points radially outwards, as in
    models/cleaner.xml and ``robolab.envs.room.set_rangefinders``. The rays lie
    ``ray_height`` above the floor, so only boxes taller than that are kept (all of them for
    the cleaner: walls 0.25 m, no-entry boxes 0.12 m). :meth:`from_env` reads the sites from
    the model instead.

    The distance along a ray to a box is the slab intersection ``t_near`` (the largest of
    the two axes' entry distances) where ``t_near <= t_far``; from inside a box, 0. The
    reading is the smallest over the boxes; vectorised over poses x rays x boxes.
    """

    def __init__(
        self,
        layout: str | Layout,
        tile_size: float = 0.5,
        n_rays: int = 8,
        site_radius: float | None = None,
        ray_height: float | None = None,
        *,
        sites: np.ndarray | None = None,
        directions: np.ndarray | None = None,
    ) -> None:
        n_rays = check_number("n_rays", n_rays, 1, integer=True)
        tile_size = check_number("tile_size", tile_size, 0, low_open=True)
        if site_radius is None or ray_height is None:
            nominal = nominal_geometry()
            site_radius = nominal.range_radius if site_radius is None else site_radius
            ray_height = nominal.range_height if ray_height is None else ray_height
        self.layout = get_layout(layout)
        self.tile_size = tile_size
        self.boxes = layout_boxes(self.layout, self.tile_size, min_height=ray_height)
        if sites is None:
            angles = 2.0 * math.pi * np.arange(n_rays) / n_rays
            directions = np.stack((np.cos(angles), np.sin(angles)), axis=1)
            sites = site_radius * directions
        else:
            sites = np.asarray(sites, dtype=float)
            directions = np.asarray(directions, dtype=float)
            if sites.ndim != 2 or sites.shape[1] != 2 or directions.shape != sites.shape:
                raise ValueError("sites and directions must be (n, 2) arrays of the same shape")
            directions = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        self.sites = sites  # (K, 2) in the body frame
        self.directions = directions  # (K, 2) unit vectors in the body frame
        self.n_rays = len(sites)
        self._x0, self._x1, self._y0, self._y1 = (self.boxes[:, i] for i in range(4))

    @classmethod
    def from_env(cls, env: Any) -> RangeModel:
        """The model of a cleaner env: its layout, tile size and rangefinder sites."""
        raw = as_cleaner(env)
        geometry = CleanerGeometry.from_env(raw)
        return cls(
            raw.layout,
            raw.frame.tile_size,
            ray_height=geometry.range_height,
            sites=geometry.range_sites,
            directions=geometry.range_directions,
        )

    # -- casting -----------------------------------------------------------------------------
    def _rays(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """Ray origins and directions in the map frame, each (N, K)."""
        c, s = np.cos(x[:, 2:3]), np.sin(x[:, 2:3])
        sx, sy = self.sites[:, 0], self.sites[:, 1]
        ux, uy = self.directions[:, 0], self.directions[:, 1]
        ox = x[:, 0:1] + c * sx - s * sy
        oy = x[:, 1:2] + s * sx + c * sy
        dx = c * ux - s * uy
        dy = s * ux + c * uy
        return ox, oy, dx, dy

    @staticmethod
    def _poses(x: Any) -> tuple[np.ndarray, bool]:
        x = np.asarray(x, dtype=float)
        single = x.ndim == 1
        x = np.atleast_2d(x)
        if x.ndim != 2 or x.shape[1] != 3:
            raise ValueError(
                f"poses must be (3,) or (N, 3) arrays [px, py, heading], got {x.shape}"
            )
        return x, single

    def _cast(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """The ray casting kernel for poses (N, 3): ranges (inf: no hit), the hit box, whether
        the face hit is normal to x, and the rays' origins and directions; each (N, K)."""
        ox, oy, dx, dy = self._rays(x)
        tiny = 1e-12
        ix = 1.0 / np.where(np.abs(dx) < tiny, np.copysign(tiny, dx), dx)[..., None]
        iy = 1.0 / np.where(np.abs(dy) < tiny, np.copysign(tiny, dy), dy)[..., None]
        tx0, tx1 = (self._x0 - ox[..., None]) * ix, (self._x1 - ox[..., None]) * ix
        ty0, ty1 = (self._y0 - oy[..., None]) * iy, (self._y1 - oy[..., None]) * iy
        txn, tyn = np.minimum(tx0, tx1), np.minimum(ty0, ty1)
        t_far = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
        t_near = np.maximum(txn, tyn)
        t = np.where((t_far >= 0.0) & (t_near <= t_far), np.maximum(t_near, 0.0), np.inf)
        n, k, b = t.shape
        flat = t.reshape(n * k, b)
        box = np.argmin(flat, axis=1)
        rows = np.arange(n * k)
        ranges = flat[rows, box].reshape(n, k)
        on_x = (txn.reshape(n * k, b)[rows, box] >= tyn.reshape(n * k, b)[rows, box]).reshape(n, k)
        return ranges, box.reshape(n, k), on_x, ox, oy, dx, dy

    def cast(self, x: Any) -> RayHits:
        """Cast every ray from pose(s) ``x`` ((3,) or (N, 3)); arrays (K,) or (N, K)."""
        x, single = self._poses(x)
        ranges, box, on_x, ox, oy, dx, dy = self._cast(x)
        found = np.isfinite(ranges)
        ranges = np.where(found, ranges, np.nan)
        hx, hy = ox + ranges * dx, oy + ranges * dy
        b = self.boxes[box]
        # Along an x-face the face runs in y, and the other way round.
        edge = np.where(
            on_x,
            np.minimum(hy - b[..., 2], b[..., 3] - hy),
            np.minimum(hx - b[..., 0], b[..., 1] - hx),
        )
        arrays = (
            ranges,
            np.where(found, np.where(on_x, 0, 1), -1),
            np.where(found, box, -1),
            np.where(found, edge, np.nan),
            hx,
            hy,
        )
        return RayHits(*(a[0] for a in arrays)) if single else RayHits(*arrays)

    def ranges(self, x: Any) -> np.ndarray:
        """The expected readings (m) from pose(s) ``x``: (K,) for (3,), (N, K) for (N, 3).
        NaN for a ray that hits nothing (not possible inside the outer boundary)."""
        x, single = self._poses(x)
        r = self._cast(x)[0]
        r[~np.isfinite(r)] = np.nan
        return r[0] if single else r

    def __call__(self, x: Any) -> np.ndarray:
        return self.ranges(x)

    def ranges_and_jacobian(self, x: Any) -> tuple[np.ndarray, np.ndarray]:
        """``h(x)`` (K,) and ``dh/dx`` (K, 3) at one pose, from one cast.

        A ray from ``o(x)`` along ``d(heading)`` that hits a face ``n . p = c`` of normal
        ``n`` (a unit axis) has ``r = (c - n.o) / (n.d)``, so ``dr/dp = -n / (n.d)`` and
        ``dr/dheading = -n.(do/dheading + r dd/dheading) / (n.d)``, with ``do/dheading``,
        ``dd/dheading`` the rotated site offset and direction turned by 90 degrees.
        Rays that hit nothing or start inside a box get zero rows.
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (3,):
            raise ValueError(f"the Jacobian takes one pose (3,), got shape {x.shape}")
        ranges, _, on_x, ox, oy, dx, dy = (a[0] for a in self._cast(x[None]))
        found = np.isfinite(ranges)
        r = np.where(found, ranges, 0.0)
        rx, ry = ox - x[0], oy - x[1]  # rotated site offsets
        ok = found & (r > 0)
        fx = ok & on_x & (np.abs(dx) > 1e-9)
        fy = ok & ~on_x & (np.abs(dy) > 1e-9)
        H = np.zeros((self.n_rays, 3))
        with np.errstate(divide="ignore", invalid="ignore"):
            H[:, 0] = np.where(fx, -1.0 / dx, 0.0)
            H[:, 1] = np.where(fy, -1.0 / dy, 0.0)
            H[:, 2] = np.where(fx, (ry + r * dy) / dx, np.where(fy, -(rx + r * dx) / dy, 0.0))
        return np.where(found, ranges, np.nan), H

    def jacobian(self, x: Any) -> np.ndarray:
        """``dh/dx`` (K, 3) at pose ``x``, analytic (see :meth:`ranges_and_jacobian`)."""
        return self.ranges_and_jacobian(x)[1]

    def smooth(
        self,
        x: Any,
        P: Any,
        spread: float = 3.0,
        max_incidence: float = math.radians(75.0),
    ) -> np.ndarray:
        """Which rays (K,) are smooth functions of the pose over the uncertainty ``P`` at ``x``.

        A ray is smooth if it hits the same face (the same axis and plane) from ``x`` and
        from each of the six poses ``x +- spread * (columns of chol(P))``, and meets it at
        less than ``max_incidence`` from the normal. Near a corner or a box's end the
        reading jumps between faces; at grazing incidence ``dr/dx ~ 1 / cos(incidence)``
        explodes and a degree of pitch changes the reading by centimetres. A Kalman update
        there trusts a linearisation (or, for the UKF, a Gaussian) that does not hold and
        collapses ``P`` along a direction the reading does not really inform: measured on
        seed-room-a, single grazing rays drove the NEES of an otherwise consistent EKF to
        3000. Such rays are left out of the update.
        """
        x = np.asarray(x, dtype=float)
        try:
            C = np.linalg.cholesky(np.asarray(P, dtype=float))
        except np.linalg.LinAlgError:
            return np.zeros(self.n_rays, dtype=bool)
        poses = np.concatenate((x[None], x + spread * C.T, x - spread * C.T))
        ranges, _, on_x, ox, oy, dx, dy = self._cast(poses)
        plane = np.where(on_x, ox + ranges * dx, oy + ranges * dy)
        hit = np.isfinite(ranges)
        same = hit & (on_x == on_x[0]) & (np.abs(plane - plane[0]) < 1e-6)
        cos_incidence = np.abs(np.where(on_x[0], dx[0], dy[0]))
        return same.all(axis=0) & (cos_incidence >= math.cos(max_incidence))

    def jacobian_fd(self, x: Any, eps: float = 1e-6) -> np.ndarray:
        """``dh/dx`` (K, 3) by central differences (a check on :meth:`jacobian`)."""
        x = np.asarray(x, dtype=float)
        steps = np.concatenate((x + eps * np.eye(3), x - eps * np.eye(3)))
        h = self.ranges(steps)
        return ((h[:3] - h[3:]) / (2 * eps)).T


@dataclass(frozen=True)
class RangeGate:
    """A chi-square gate on each range reading's innovation: keep ``nu_i^2 / S_ii <= g``.

    ``g`` is the chi-square quantile of 1 degree of freedom at ``probability`` (default
    0.999: g = 10.8, 3.3 sigma), so a consistent filter loses 1 reading in 1000. Why gate:
    the 2-D model is exact on a wall face, but a ray that grazes a corner or passes close
    to a box edge can hit a different surface than the model predicts from the estimate
    (the range jumps by up to metres for a tiny change of pose), a robot that pitches on
    braking (measured up to 1.3 degrees) tilts its rays, and in a real room a chair leg or a
    person reads short. Such readings are not Gaussian about ``h(x)``; one of them can drag
    the estimate by decimetres through a linearisation that does not hold. Measured with
    :func:`robolab.estimation.localization.run_localization` on seed-room-a (5 runs x 400 steps, 5 %
    of the readings replaced by short returns from unmapped obstacles): gated, the EKF's
    position RMSE is 3.4 mm; ungated, 0.67 m (it diverges), and the UKF alike. Per ray, not
    on the stacked vector, so one bad ray does not throw away the seven good ones. (Corners
    and grazing rays are caught before the gate, by :meth:`RangeModel.smooth`: their
    innovation variance from a bad linearisation is itself wrong, so the gate alone lets
    them in.)
    """

    probability: float = 0.999

    def __post_init__(self) -> None:
        p = check_number("gate probability", self.probability, 0, 1, low_open=True)
        threshold = math.inf if p >= 1.0 else float(scipy.stats.chi2.ppf(p, 1))
        object.__setattr__(self, "_threshold", threshold)

    @property
    def threshold(self) -> float:
        """The gate on ``nu^2 / S`` (inf for probability 1: no gate)."""
        return self._threshold

    def accept(self, innovation: np.ndarray, variance: np.ndarray) -> np.ndarray:
        return innovation**2 <= self._threshold * variance
