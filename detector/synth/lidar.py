"""A vectorised ray-casting lidar: HDL-64E-like geometry, occlusion, noise, drop-outs and
KITTI-like reflectance.

Frames and units: sensor frame (KITTI velodyne: x forward, y left, z up) [m], angles
[rad] unless a name ends in ``_deg``. Rays start at the sensor origin. Each scan draws
the sensor's imperfections afresh from the ranges in :class:`LidarConfig` (intensity
scale and per-beam gain, range noise and per-beam range bias, beam elevation jitter,
drop-out rates), so a model trained on many scans does not fit one simulator's quirks.

Casting: every ray is first intersected with the ground plane, then each primitive is
tested only against the rays of its azimuth sector and elevation band (bounding circle
culling), with slab tests for boxes and analytic quadrics for cylinders and
ellipsoids; the nearest hit wins. Transmissive primitives (glass, spokes, foliage) let
a share of rays pass.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from detector.synth.ground import Ground
from detector.synth.shapes import (
    BOX,
    CYLINDER,
    RETROREFLECTIVE,
    VEGETATION,
    Primitives,
)

__all__ = ["LidarConfig", "LidarSimulator", "ScanResult", "Ground", "intersect", "GROUND",
           "NO_RETURN", "MIXED"]

GROUND = -1
"""Owner code of ground returns (objects are 0..N-1, clutter ``shapes.CLUTTER``)."""
NO_RETURN = -3
MIXED = -4
"""Owner code of mixed-pixel returns: a beam split over a depth edge reports a range
between the two surfaces, a point on neither."""


def _range_pair(name: str, v) -> tuple[float, float]:
    lo, hi = (float(x) for x in v)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo <= hi):
        raise ValueError(f"LidarConfig.{name} must be a range 0 <= lo <= hi, got {v!r}")
    return lo, hi


@dataclass(frozen=True)
class LidarConfig:
    """Sensor geometry and the ranges its per-scan imperfections are drawn from.

    The default is HDL-64E-like (KITTI's sensor): 64 beams in two blocks, the upper from
    ``fov_up_deg`` to ``block_split_deg`` and the lower from ``block_gap_deg`` below that
    to ``fov_down_deg``; 0.1728 deg azimuth steps (2083 columns); 120 m maximum range.
    Tuples ``(lo, hi)`` are ranges drawn uniformly once per scan.

    Parameters
    ----------
    n_beams, fov_up_deg, fov_down_deg, block_split_deg, block_gap_deg : vertical layout.
    azimuth_step_deg : horizontal resolution [deg].
    max_range, min_range : returns outside [min_range, max_range] are dropped [m].
    range_noise_std : std of Gaussian range noise [m].
    range_bias_std : std of each beam's range offset in a scan [m].
    elevation_jitter_deg : std of each beam's elevation error in a scan [deg].
    dropout_rate : random drop-out probability (each beam scales it by a log-normal).
    intensity_scale : global gain on reflectance.
    beam_gain_std : std of each beam's relative intensity gain.
    intensity_noise : log-normal sigma of the per-return intensity.
    range_attenuation : reflectance lost at 45 m (grows with the fourth power of range;
        retroreflectors lose 30 % of it).
    zero_floor : returns weaker than this read 0 (as KITTI's many zero reflectances).
    grazing_dropout : drop-out probability at grazing incidence.
    far_range : range [m] where a return of reflectance 0.3 is lost half the time.
    mixed_pixel_prob : probability that a ray at a depth edge (range jump over 0.5 m to
        the previous column) returns a range between the two surfaces.

    Examples
    --------
    >>> LidarConfig().n_columns, LidarConfig.fast().n_beams
    (2083, 32)
    """

    n_beams: int = 64
    fov_up_deg: float = 2.0
    fov_down_deg: float = -24.9
    block_split_deg: float = -8.33
    block_gap_deg: float = 0.5
    azimuth_step_deg: float = 0.1728
    max_range: float = 120.0
    min_range: float = 2.0
    range_noise_std: tuple[float, float] = (0.01, 0.03)
    range_bias_std: float = 0.01
    elevation_jitter_deg: float = 0.04
    dropout_rate: tuple[float, float] = (0.01, 0.06)
    intensity_scale: tuple[float, float] = (0.8, 1.2)
    beam_gain_std: float = 0.1
    intensity_noise: float = 0.25
    range_attenuation: tuple[float, float] = (0.12, 0.3)
    zero_floor: tuple[float, float] = (0.04, 0.09)
    grazing_dropout: float = 0.3
    far_range: tuple[float, float] = (60.0, 80.0)
    mixed_pixel_prob: tuple[float, float] = (0.05, 0.3)
    _elev: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.n_beams, (int, np.integer)) and self.n_beams >= 1):
            raise ValueError(f"LidarConfig.n_beams must be a positive integer, got "
                             f"{self.n_beams!r}")
        if not (-90 < self.fov_down_deg < self.fov_up_deg < 90):
            raise ValueError("LidarConfig needs -90 < fov_down_deg < fov_up_deg < 90, got "
                             f"{self.fov_down_deg!r}, {self.fov_up_deg!r}")
        if not (self.fov_down_deg < self.block_split_deg - self.block_gap_deg
                and self.block_split_deg <= self.fov_up_deg and self.block_gap_deg >= 0):
            raise ValueError(f"LidarConfig.block_split_deg {self.block_split_deg!r} with gap "
                             f"{self.block_gap_deg!r} must lie inside the vertical field")
        if not (0.01 <= self.azimuth_step_deg <= 10):
            raise ValueError("LidarConfig.azimuth_step_deg must lie in [0.01, 10], got "
                             f"{self.azimuth_step_deg!r}")
        if not (0 <= self.min_range < self.max_range):
            raise ValueError("LidarConfig needs 0 <= min_range < max_range, got "
                             f"{self.min_range!r}, {self.max_range!r}")
        for name in ("range_noise_std", "dropout_rate", "intensity_scale",
                     "range_attenuation", "zero_floor", "far_range", "mixed_pixel_prob"):
            object.__setattr__(self, name, _range_pair(name, getattr(self, name)))
        if self.dropout_rate[1] >= 1:
            raise ValueError(f"LidarConfig.dropout_rate must stay below 1, got "
                             f"{self.dropout_rate!r}")
        for name in ("range_bias_std", "elevation_jitter_deg", "beam_gain_std",
                     "intensity_noise", "grazing_dropout"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"LidarConfig.{name} must be finite and >= 0, got {v!r}")
        n_up = self.n_beams // 2
        upper = np.linspace(self.fov_up_deg, self.block_split_deg, n_up)
        lower = np.linspace(self.block_split_deg - self.block_gap_deg, self.fov_down_deg,
                            self.n_beams - n_up)
        if self.n_beams == 1:
            lower = np.array([self.fov_up_deg])
        object.__setattr__(self, "_elev", np.concatenate([upper, lower]))

    @classmethod
    def fast(cls, **overrides) -> LidarConfig:
        """A coarser sensor for quick data and tests: 32 beams, 0.35 deg azimuth steps."""
        return cls(**{"n_beams": 32, "azimuth_step_deg": 0.35, **overrides})

    def ideal(self) -> LidarConfig:
        """The same geometry without noise, jitter, drop-outs or intensity randomisation."""
        return replace(self, range_noise_std=(0.0, 0.0), range_bias_std=0.0,
                       elevation_jitter_deg=0.0, dropout_rate=(0.0, 0.0),
                       intensity_scale=(1.0, 1.0), beam_gain_std=0.0, intensity_noise=0.0,
                       range_attenuation=(0.0, 0.0), zero_floor=(0.0, 0.0),
                       grazing_dropout=0.0, far_range=(1e6, 1e6),
                       mixed_pixel_prob=(0.0, 0.0))

    @property
    def n_columns(self) -> int:
        return int(round(360.0 / self.azimuth_step_deg))

    @property
    def elevations_deg(self) -> np.ndarray:
        """(n_beams,) nominal beam elevations [deg], top beam first."""
        return self._elev.copy()


@dataclass(frozen=True, eq=False)
class ScanResult:
    """One simulated scan.

    Parameters
    ----------
    points : (P, 4) float32 ``[x, y, z, reflectance]``, sensor frame, ordered by beam
        (top first) and then azimuth (counter-clockwise from +x), as KITTI's scans.
    owner : (P,) int64: labelled object index, ``GROUND``, ``shapes.CLUTTER`` or
        ``MIXED``.
    beam : (P,) int16 beam (ring) index, 0 the top beam.
    ray : (P,) int64 flat ray index ``beam * n_columns + column``.
    reach : (N,) rays whose path meets the object's shapes (any range, before drop-out).
    blocked : (N,) of those, rays stopped earlier by another object or clutter.
    n_points : (N,) returns on the object after drop-out.
    """

    points: np.ndarray
    owner: np.ndarray
    beam: np.ndarray
    ray: np.ndarray
    reach: np.ndarray
    blocked: np.ndarray
    n_points: np.ndarray


def _local(g: np.ndarray, d: np.ndarray):
    c, s = np.cos(g[6]), np.sin(g[6])
    o = np.array([-(c * g[0] + s * g[1]), -(-s * g[0] + c * g[1]), -g[2]])
    dl = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]])
    return o, dl


def intersect(kind: int, geom, dirs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray-primitive intersection for rays from the origin.

    Parameters
    ----------
    kind : ``BOX``, ``CYLINDER`` or ``ELLIPSOID`` (see :mod:`detector.synth.shapes`).
    geom : (7,) ``[cx, cy, cz, hx, hy, hz, yaw]`` [m], [rad].
    dirs : (K, 3) unit ray directions.

    Returns
    -------
    t_near, t_far : (K,) entry and exit distances [m]; ``inf`` where the ray misses
        (or starts inside the primitive).
    cos : (K,) |cosine| of the incidence angle at entry.
    """
    g = np.asarray(geom, dtype=np.float64)
    o, d = _local(g, np.asarray(dirs, dtype=np.float64))
    h = g[3:6]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if kind == BOX:
            inv = 1.0 / d
            t1 = (-h[:, None] - o[:, None]) * inv
            t2 = (h[:, None] - o[:, None]) * inv
            lo = np.minimum(t1, t2)
            hi = np.maximum(t1, t2)
            axis = np.argmax(lo, axis=0)
            tn = np.take_along_axis(lo, axis[None], 0)[0]
            tf = hi.min(axis=0)
            hit = (tn <= tf) & (tn > 0)
            cos = np.abs(np.take_along_axis(d, axis[None], 0)[0])
        else:
            dims = 2 if kind == CYLINDER else 3
            os_ = o[:dims, None] / h[:dims, None]
            ds = d[:dims] / h[:dims, None]
            a = (ds * ds).sum(0)
            b = 2.0 * (os_ * ds).sum(0)
            c = float((os_[:, 0] ** 2).sum()) - 1.0
            disc = b * b - 4.0 * a * c
            sq = np.sqrt(np.maximum(disc, 0.0))
            t_in = (-b - sq) / (2.0 * a)
            t_out = (-b + sq) / (2.0 * a)
            p = o[:, None] + t_in * d
            n = p / (h[:, None] ** 2)
            if kind == CYLINDER:
                n[2] = 0.0
                tz1 = (-h[2] - o[2]) / d[2]
                tz2 = (h[2] - o[2]) / d[2]
                zlo, zhi = np.minimum(tz1, tz2), np.maximum(tz1, tz2)
                cap = zlo > t_in
                tn = np.maximum(t_in, zlo)
                tf = np.minimum(t_out, zhi)
            else:
                cap = np.zeros(len(t_in), bool)
                tn, tf = t_in, t_out
            hit = (disc >= 0) & (tn <= tf) & (tn > 0)
            side = np.abs((n * d).sum(0)) / np.maximum(np.sqrt((n * n).sum(0)), 1e-12)
            cos = np.where(cap, np.abs(d[2]), side)
    tn = np.where(hit, tn, np.inf)
    tf = np.where(hit, tf, np.inf)
    return tn, tf, np.where(hit, cos, 0.0)


class LidarSimulator:
    """Casts a :class:`LidarConfig`'s rays into a scene.

    A scene is anything with ``primitives() -> Primitives``, ``ground -> Ground`` and
    ``n_objects`` (see :class:`detector.synth.scenes.Scene`).

    Notes
    -----
    Reflectance of a return at range r [m] with incidence cosine c on a surface of base
    reflectance rho: ``rho * scale * gain[beam] * (0.7 + 0.3 c) * LogNormal(0, sigma)
    - att * (r / 45)^4`` (a third of the loss for plates and lamps), read as 0 below a
    per-scan floor, clipped to [0, 1] and rounded to 0.01 as KITTI stores it. A return
    is dropped with probability ``rate[beam] + grazing * (1 - c)^8 + sigmoid((r -
    r50) / 5)``, r50 scaled by ``sqrt(rho / 0.3)`` within [0.75, 1.3]. Ranges get
    Gaussian noise plus a per-beam bias; mixed pixels at depth edges and ground
    undulation follow :class:`LidarConfig` and :class:`Ground`.

    Examples
    --------
    >>> import numpy as np
    >>> from detector.synth import LidarConfig, LidarSimulator, Scene
    >>> scene = Scene.from_boxes([[10.0, 0.0, -0.98, 3.9, 1.6, 1.5, 0.0]], ["Car"], rng=0)
    >>> pts, owner = LidarSimulator(LidarConfig.fast()).scan(scene, np.random.default_rng(0))
    >>> bool((owner == 0).sum() > 100)
    True
    """

    def __init__(self, config: LidarConfig | None = None) -> None:
        self.config = LidarConfig() if config is None else config
        if not isinstance(self.config, LidarConfig):
            raise ValueError(f"config must be a LidarConfig, got {type(config).__name__}")

    def scan(self, scene, rng) -> tuple[np.ndarray, np.ndarray]:
        """Simulate one scan: (P, 4) float32 ``[x, y, z, reflectance]`` and (P,) owner
        ids (object index, ``GROUND`` = -1, clutter = -2)."""
        res = self.cast(scene, rng)
        return res.points, res.owner

    def _rays(self, rng):
        cfg = self.config
        el = np.radians(cfg.elevations_deg + rng.normal(0, cfg.elevation_jitter_deg,
                                                        cfg.n_beams))
        step = np.radians(cfg.azimuth_step_deg)
        az0 = rng.uniform(0, step)
        az = az0 + step * np.arange(cfg.n_columns)
        ce = np.cos(el)[:, None]
        dirs = np.stack([np.broadcast_to(ce * np.cos(az), (cfg.n_beams, cfg.n_columns)),
                         np.broadcast_to(ce * np.sin(az), (cfg.n_beams, cfg.n_columns)),
                         np.broadcast_to(np.sin(el)[:, None], (cfg.n_beams, cfg.n_columns))],
                        axis=-1).reshape(-1, 3)
        return el, az0, step, dirs

    def cast(self, scene, rng) -> ScanResult:
        """Simulate one scan with per-object visibility counts (see :class:`ScanResult`)."""
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        cfg = self.config
        prims: Primitives = scene.primitives()
        ground = scene.ground
        n_obj = int(scene.n_objects)
        el, az0, step, dirs = self._rays(rng)
        n_b, n_c = cfg.n_beams, cfg.n_columns
        n_rays = n_b * n_c

        # ground plane
        sx, sy = ground.slope
        denom = dirs[:, 2] - sx * dirs[:, 0] - sy * dirs[:, 1]
        with np.errstate(divide="ignore"):
            t_g = np.where(denom < 0, ground.z0 / denom, np.inf)
        t_best = np.where(t_g <= cfg.max_range * 1.05, t_g, np.inf)
        if ground.roughness > 0:  # first-order move of the plane hit along the ray
            hit_g = np.flatnonzero(np.isfinite(t_best))
            tg = t_best[hit_g]
            bump = ground.bump(dirs[hit_g, 0] * tg, dirs[hit_g, 1] * tg)
            t_best[hit_g] = tg + np.clip(bump / denom[hit_g], -2.0, 2.0)
        owner = np.where(np.isfinite(t_best), GROUND, NO_RETURN).astype(np.int64)
        prim_best = np.full(n_rays, -1, np.int64)
        cos_best = np.abs(denom) / np.sqrt(1.0 + sx * sx + sy * sy)

        rec_o, rec_r, rec_t = [], [], []
        if len(prims):
            g = prims.geom
            d = np.hypot(g[:, 0], g[:, 1])
            rad = np.where(prims.kind == BOX, np.hypot(g[:, 3], g[:, 4]),
                           np.maximum(g[:, 3], g[:, 4]))
            inside = d <= rad + 1e-3
            half = np.where(inside, np.pi, np.arcsin(np.minimum(rad / np.maximum(d, 1e-9),
                                                                1.0)))
            azc = np.arctan2(g[:, 1], g[:, 0])
            dmin = np.maximum(d - rad, 0.01)
            dmax = d + rad
            zlo, zhi = g[:, 2] - g[:, 5], g[:, 2] + g[:, 5]
            el_hi = np.arctan2(zhi, np.where(zhi > 0, dmin, dmax))
            el_lo = np.arctan2(zlo, np.where(zlo < 0, dmin, dmax))
            tol = np.radians(0.01)
            c_lo = np.floor((azc - half - az0) / step).astype(np.int64) - 1
            c_hi = np.ceil((azc + half - az0) / step).astype(np.int64) + 1
            for m in np.flatnonzero(dmin <= cfg.max_range):
                rows = np.flatnonzero((el >= el_lo[m] - tol) & (el <= el_hi[m] + tol))
                if not len(rows):
                    continue
                if c_hi[m] - c_lo[m] + 1 >= n_c:
                    cols = np.arange(n_c)
                else:
                    cols = np.arange(c_lo[m], c_hi[m] + 1) % n_c
                idx = (rows[:, None] * n_c + cols[None, :]).ravel()
                tn, tf, cos = intersect(int(prims.kind[m]), g[m], dirs[idx])
                hit = np.flatnonzero(np.isfinite(tn))
                if not len(hit):
                    continue
                ridx, t, cs = idx[hit], tn[hit], cos[hit]
                o = int(prims.owner[m])
                if o >= 0:
                    rec_o.append(np.full(len(hit), o))
                    rec_r.append(ridx)
                    rec_t.append(t)
                tr = prims.transmit[m]
                if tr > 0:
                    keep = rng.random(len(hit)) >= tr
                    if prims.material[m] == VEGETATION:
                        t = t + rng.uniform(0, 0.5, len(hit)) * (tf[hit] - t)
                    ridx, t, cs = ridx[keep], t[keep], cs[keep]
                better = t < t_best[ridx]
                ridx = ridx[better]
                t_best[ridx] = t[better]
                owner[ridx] = o
                prim_best[ridx] = m
                cos_best[ridx] = cs[better]

        reach, blocked = self._visibility(n_obj, n_rays, rec_o, rec_r, rec_t, t_best, owner)
        p_mix = rng.uniform(*cfg.mixed_pixel_prob)
        if p_mix > 0:
            tg = t_best.reshape(n_b, n_c)
            left = np.roll(tg, 1, axis=1)
            with np.errstate(invalid="ignore"):
                edge = np.isfinite(tg) & np.isfinite(left) & (np.abs(tg - left) > 0.5)
            mix = np.flatnonzero(edge.ravel())
            mix = mix[rng.random(len(mix)) < p_mix]
            left = left.ravel()[mix]
            t_best[mix] += rng.uniform(0.1, 0.9, len(mix)) * (left - t_best[mix])
            owner[mix] = MIXED
        return self._returns(rng, prims, ground, el, dirs, t_best, owner, prim_best, cos_best,
                             reach, blocked, n_obj)

    @staticmethod
    def _visibility(n_obj, n_rays, rec_o, rec_r, rec_t, t_best, owner):
        reach = np.zeros(n_obj, np.int64)
        blocked = np.zeros(n_obj, np.int64)
        if not rec_o:
            return reach, blocked
        o = np.concatenate(rec_o)
        r = np.concatenate(rec_r)
        t = np.concatenate(rec_t)
        key = o * n_rays + r
        order = np.lexsort((t, key))
        key, o, r, t = key[order], o[order], r[order], t[order]
        first = np.r_[True, key[1:] != key[:-1]]
        o, r, t = o[first], r[first], t[first]
        np.add.at(reach, o, 1)
        other = owner[r]
        blk = (other != o) & (other != GROUND) & (t_best[r] < t - 1e-6)
        np.add.at(blocked, o[blk], 1)
        return reach, blocked

    def _returns(self, rng, prims, ground, el, dirs, t_best, owner, prim_best, cos_best,
                 reach, blocked, n_obj) -> ScanResult:
        cfg = self.config
        n_b, n_c = cfg.n_beams, cfg.n_columns
        ok = np.isfinite(t_best) & (owner != NO_RETURN)
        ok &= (t_best >= cfg.min_range) & (t_best <= cfg.max_range)
        idx = np.flatnonzero(ok)
        beam = (idx // n_c).astype(np.int16)
        t = t_best[idx]
        d = dirs[idx]
        own = owner[idx]
        pm = prim_best[idx]
        cos = np.clip(cos_best[idx], 0.0, 1.0)
        is_prim = pm >= 0
        pts = d * t[:, None]
        rho = np.empty(len(idx))
        rho[~is_prim] = ground.reflectance(pts[~is_prim, 0], pts[~is_prim, 1])
        retro = np.zeros(len(idx), bool)
        if len(prims):
            rho[is_prim] = prims.reflectance[pm[is_prim]]
            retro[is_prim] = np.isin(prims.material[pm[is_prim]], RETROREFLECTIVE)

        # per-scan sensor draws
        scale = rng.uniform(*cfg.intensity_scale)
        gain = np.exp(rng.normal(0, cfg.beam_gain_std, n_b))
        att = rng.uniform(*cfg.range_attenuation)
        noise_std = rng.uniform(*cfg.range_noise_std)
        bias = rng.normal(0, cfg.range_bias_std, n_b)
        drop_rate = rng.uniform(*cfg.dropout_rate) * np.exp(rng.normal(0, 0.5, n_b))
        r50 = rng.uniform(*cfg.far_range)
        floor = rng.uniform(*cfg.zero_floor)

        val = rho * scale * gain[beam] * (0.7 + 0.3 * cos)
        if cfg.intensity_noise > 0:
            val = val * np.exp(rng.normal(0, cfg.intensity_noise, len(val)))
        val = val - att * (t / 45.0) ** 4 * np.where(retro, 0.3, 1.0)
        refl = np.round(np.clip(np.where(val < floor, 0.0, val), 0.0, 1.0), 2)

        p_drop = np.minimum(drop_rate[beam], 0.9) + cfg.grazing_dropout * (1 - cos) ** 8
        far = r50 * np.clip(np.sqrt(np.maximum(rho, 0.02) / 0.3), 0.75, 1.3)
        with np.errstate(over="ignore"):
            p_drop = p_drop + 1.0 / (1.0 + np.exp(-(t - far) / 5.0))
        keep = rng.random(len(idx)) >= p_drop

        t_meas = t + bias[beam] + (rng.normal(0, noise_std, len(t)) if noise_std > 0 else 0.0)
        pts = d * t_meas[:, None]
        if ground.verge_noise > 0:
            verge = np.flatnonzero(own == GROUND)
            verge = verge[~ground.on_road(pts[verge, 0], pts[verge, 1])]
            pts[verge, 2] += rng.normal(0, ground.verge_noise, len(verge))
        points = np.c_[pts, refl].astype(np.float32)[keep]
        own = own[keep]
        n_points = np.bincount(own[own >= 0], minlength=n_obj)[:n_obj] if n_obj else \
            np.zeros(0, np.int64)
        return ScanResult(points=points, owner=own, beam=beam[keep], ray=idx[keep], reach=reach,
                          blocked=blocked, n_points=n_points)
