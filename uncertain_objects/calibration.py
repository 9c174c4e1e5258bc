"""Calibrated confidence hulls: variance scales and a conformal level, fitted on held-out data.

A joint hull holds the true footprint with probability >= p only as far as the
detector's covariances are right. :class:`Calibrator` fits, on held-out *matched*
detections (detection, true footprint; pairs made by
:func:`uncertain_objects.matching.match_detections`), two corrections and applies
both at run time. "Calibrated hull" always means both steps.

1. **Variance scales.** Per class and per parameter group (position ``[x, y]``, extent
   ``[log l, log w]``, heading ``[sin 2phi, cos 2phi]``) one factor ``s`` with
   ``cov_group -> s * cov_group``, fitted by maximum likelihood of the true
   parameters under each detection's Gaussian (:func:`fit_variance_scales`); for the
   heading, of the true *angle* under the projected normal that the (sin 2phi,
   cos 2phi) Gaussian implies, since a true heading is a point on the unit circle
   and carries no radial information. With ``per_axis`` the position gets one scale
   per axis (x, y) instead, for errors that differ by axis.
   :func:`scale_covariances` applies them to the full 6x6 covariance, cross-group
   blocks scaled by ``sqrt(s_i s_j)`` (``D C D`` with ``D`` diagonal, so the matrix
   stays positive semi-definite).
2. **Conformal level.** The score of a calibration object is
   :func:`~uncertain_objects.coverage.coverage_level` of its *scaled* box: the smallest
   p whose joint hull holds its true footprint. With n scores, the calibrated level for
   nominal p is the ``ceil((n + 1) p)``-th smallest score (:func:`conformal_level`);
   the joint hull at that level then holds the true footprint of a fresh detection with
   probability >= p (split conformal prediction; Vovk et al. 2005, Lei et al. 2018),
   whether or not step 1 left the variances right. Step 1 makes the hulls' *shape*
   right (which group to widen), step 2 makes the *level* exact. The sorted scores
   are kept, so any p can be asked at run time. With ``distance_bins`` the level is
   fitted per class and distance bin (Mondrian conformal prediction): the guarantee
   then holds within each bin, where one level per class holds only on average over
   the calibration set's mix of distances (a detector whose variances are too small
   far away and too large near by would get near hulls that over-cover and far ones
   that under-cover).

Assumptions
-----------
- *Exchangeability*: calibration and run-time detections come from the same
  distribution (same detector, sensor, class mix, distance range, weather). The
  guarantee is marginal over such detections, not conditional on one object; with
  per-class levels it holds per class (given the label used at fit and run time).
- It covers *matched* detections only. Objects the detector misses and detections
  with no object are separate rates (reported by the evaluation), not part of p.
- Calibration data must not be data the detector trained on.

Classes with fewer than ``min_samples`` matched detections, or too few for the highest
requested level (n < p / (1 - p)), and labels never seen at fit time, use the pooled
fit over all classes; :meth:`Calibrator.summary` records which and why.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uncertain_objects._validate import check_probability
from uncertain_objects.boxes import UncertainBox, UncertainBoxes, as_batch
from uncertain_objects.conformal import conformal_level, min_calibration_size
from uncertain_objects.coverage import coverage_level
from uncertain_objects.hull import Hull, Hulls, confidence_hulls
from uncertain_objects.variance_scales import (
    AXIS_GROUPS,
    GROUPS,
    SCALE_BOUNDS,
    ScaleFit,
    expand_scales,
    fit_variance_scales,
    scale_covariances,
    true_parameters,
)

FORMAT_NAME = "uncertain_objects.Calibrator"
FORMAT_VERSION = 3  # 2 added distance bins, 3 per-axis position scales
READABLE_VERSIONS = (1, 2, 3)
DEFAULT_P_LEVELS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99)
DEFAULT_MIN_SAMPLES = 50

MIN_LEVEL = 1e-12
"""The smallest level returned: a score of 0 means even this joint hull held it."""


__all__ = [
    "AXIS_GROUPS",
    "DEFAULT_P_LEVELS",
    "GROUPS",
    "SCALE_BOUNDS",
    "Calibrator",
    "ClassCalibration",
    "ScaleFit",
    "conformal_level",
    "fit_variance_scales",
    "min_calibration_size",
    "scale_covariances",
    "true_parameters",
]


# --------------------------------------------------------------------------- Calibrator


@dataclass(frozen=True)
class ClassCalibration:
    """Both calibration steps for one class (or the pooled fit over all classes).

    Attributes
    ----------
    label : str, the class ("*" for the pooled fit).
    n : int, matched detections it was fitted on.
    scales, scale_se, n_used : as in :class:`ScaleFit` (3 groups, or 4 per axis).
    scores : tuple of n float, sorted conformal scores of the scaled boxes.
    bin_scores : per distance bin of the calibrator, the sorted scores of the boxes in
        that bin, or None where the bin held too few (it then uses ``scores``); empty
        without distance bins.
    """

    label: str
    n: int
    scales: tuple[float, ...]
    scale_se: tuple[float, ...]
    n_used: tuple[int, ...]
    scores: tuple[float, ...]
    bin_scores: tuple[tuple[float, ...] | None, ...] = ()

    def level(self, p: float, bin_index: int | None = None) -> float:
        """Calibrated joint-hull level for nominal p (see :func:`conformal_level`), in
        distance bin ``bin_index`` when given and the bin has its own scores."""
        return conformal_level(self._scores(bin_index), p)

    def _scores(self, bin_index: int | None) -> tuple[float, ...]:
        if bin_index is None or not self.bin_scores or self.bin_scores[bin_index] is None:
            return self.scores
        return self.bin_scores[bin_index]


POOLED = "*"


def _as_boxes(boxes) -> UncertainBoxes:
    return as_batch(boxes)[0]


def _fit_one(label: str, boxes: UncertainBoxes, truth: np.ndarray, corners: np.ndarray,
             bins: np.ndarray, need: int, per_axis: bool = False) -> ClassCalibration:
    fit = fit_variance_scales(boxes.mean, boxes.cov, truth, per_axis)
    scaled = UncertainBoxes(boxes.mean, cov=scale_covariances(boxes.cov, fit.scales),
                            labels=boxes.labels, scores=boxes.scores)
    scores = np.asarray(coverage_level(scaled, corners), dtype=np.float64)
    per_bin: list[tuple[float, ...] | None] = []
    if len(bins):
        which = np.searchsorted(np.asarray(bins, dtype=np.float64), boxes.distances(),
                                side="right")
        for b in range(len(bins) + 1):
            sel = scores[which == b]
            per_bin.append(tuple(np.sort(sel).tolist()) if sel.size >= need else None)
    return ClassCalibration(label, len(boxes), fit.scales, fit.scale_se, fit.n_used,
                            tuple(np.sort(scores).tolist()), tuple(per_bin))


def distance_bin(mean: np.ndarray, bins) -> np.ndarray:
    """Index (N,) of the distance bin of each box centre ``hypot(x, y)`` (sensor frame):
    bin b holds distances in ``[bins[b-1], bins[b])``, bin 0 those below ``bins[0]``."""
    mean = np.asarray(mean, dtype=np.float64).reshape(-1, 6)
    return np.searchsorted(np.asarray(bins, dtype=np.float64),
                           np.hypot(mean[:, 0], mean[:, 1]), side="right")


def _check_bins(distance_bins) -> tuple[float, ...]:
    bins = tuple(float(b) for b in (distance_bins or ()))
    if not all(math.isfinite(b) and b > 0 for b in bins) or \
            any(b >= c for b, c in zip(bins, bins[1:])):
        raise ValueError(f"distance_bins must be positive, finite and increasing [m], "
                         f"got {distance_bins!r}")
    return bins


def _check_p_levels(p_levels) -> tuple[float, ...]:
    if isinstance(p_levels, (int, float)):
        p_levels = (p_levels,)
    levels = tuple(sorted({check_probability("p_levels", p) for p in p_levels}))
    if not levels:
        raise ValueError("p_levels must hold at least one level, got none")
    return levels


@dataclass(frozen=True)
class Calibrator:
    """Fitted calibration: per-class variance scales and conformal levels.

    Build it with :meth:`fit` (or :meth:`load`); it is immutable. See the module
    docstring for the method and its assumptions.

    Attributes
    ----------
    pooled : ClassCalibration, the fit over all classes (label "*"); used for classes
        that fell back and for labels not seen at fit time.
    classes : tuple of ClassCalibration, classes with their own fit.
    fallback : tuple of (label, n, reason), classes that use the pooled fit.
    p_levels : tuple of float, the nominal levels checked at fit time (every one is
        available for every class); others may be asked if n allows.
    min_samples : int, the smallest class size given its own fit.
    distance_bins : inner edges [m] of the distance bins (empty: none). With bins the
        conformal level is fitted per class *and* distance bin (Mondrian conformal
        prediction), so coverage holds at each distance, not only on average over the
        calibration set's distances; the variance scales stay per class. A bin with too
        few detections for max(p_levels) uses its class's level.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> mean = np.tile([0.0, 0.0, np.log(4.0), np.log(2.0), 0.0, 1.0], (60, 1))
    >>> cov = np.tile(np.diag([0.04, 0.04, 0.01, 0.01, 0.01, 0.01]), (60, 1, 1))
    >>> truth = mean + rng.normal(size=(60, 6)) * np.sqrt(np.diag(cov[0])) * 2
    >>> cal = Calibrator.fit(UncertainBoxes(mean, cov=cov), truth, p_levels=(0.9,))
    >>> 2.0 < cal.scales("Car")[0] < 6.0
    True
    """

    pooled: ClassCalibration
    classes: tuple[ClassCalibration, ...] = ()
    fallback: tuple[tuple[str, int, str], ...] = ()
    p_levels: tuple[float, ...] = DEFAULT_P_LEVELS
    min_samples: int = DEFAULT_MIN_SAMPLES
    distance_bins: tuple[float, ...] = ()

    # ---- fitting

    @classmethod
    def fit(cls, boxes, true_corners, labels: Sequence[str] | None = None,
            p_levels: Sequence[float] = DEFAULT_P_LEVELS,
            min_samples: int = DEFAULT_MIN_SAMPLES,
            distance_bins: Sequence[float] = (), per_axis: bool = False) -> Calibrator:
        """Fit both steps on held-out matched detections.

        Parameters
        ----------
        boxes : UncertainBoxes or list of UncertainBox, K matched detections with the
            detector's (uncalibrated) covariances, sensor frame.
        true_corners : array_like (K, 4, 2) true footprint corners [m] or (K, 6) true
            parameter vectors, row k the object matched to detection k.
        labels : sequence of K str, optional: classes to fit by (default the boxes'
            labels; pass the true classes to calibrate by those). At run time
            :meth:`apply` and :meth:`hull` look up each box's own label.
        p_levels : nominal levels that must be available for every class; a class too
            small for the highest one falls back to the pooled fit.
        min_samples : int, classes with fewer matched detections fall back too.
        distance_bins : inner bin edges [m] of the box centres' distance from the
            sensor, e.g. ``(20, 40)``; empty (default) for one level per class.
        per_axis : one variance scale for x and one for y instead of one for the
            position (:data:`AXIS_GROUPS`; :func:`fit_variance_scales`).

        Returns
        -------
        Calibrator

        Raises
        ------
        ValueError
            On mismatched lengths, bad corners, or when even the pooled n is too small
            for max(p_levels).
        """
        bx = _as_boxes(boxes)
        params, corners = true_parameters(true_corners)
        k = len(bx)
        if params.shape[0] != k:
            raise ValueError(f"true_corners must have {k} rows (one per box), "
                             f"got {params.shape[0]}")
        if labels is None:
            labels = bx.labels
        elif (isinstance(labels, str) or len(labels) != k
              or not all(isinstance(lab, str) for lab in labels)):
            raise ValueError(f"labels must be a sequence of {k} str, got {labels!r}")
        labels = np.array(list(labels), dtype=object)
        levels = _check_p_levels(p_levels)
        if isinstance(min_samples, bool) or not isinstance(min_samples, (int, np.integer)) \
                or min_samples < 1:
            raise ValueError(f"min_samples must be a positive int, got {min_samples!r}")
        bins = _check_bins(distance_bins)
        need = max(int(min_samples), min_calibration_size(levels[-1]))
        if k < min_calibration_size(levels[-1]):
            raise ValueError(f"n={k} matched detections are too few for p={levels[-1]}: "
                             f"need n >= {min_calibration_size(levels[-1])}")

        edges = np.asarray(bins)
        pooled = _fit_one(POOLED, bx, params, corners, edges, need, bool(per_axis))
        own, fallback = [], []
        names = sorted(set(labels))
        for name in names:
            idx = np.flatnonzero(labels == name)
            if idx.size >= need and len(names) == 1:  # the pooled fit is this class's fit
                own.append(ClassCalibration(name, pooled.n, pooled.scales, pooled.scale_se,
                                            pooled.n_used, pooled.scores, pooled.bin_scores))
            elif idx.size >= need:
                own.append(_fit_one(name, bx[idx], params[idx], corners[idx], edges, need,
                                    bool(per_axis)))
            else:
                fallback.append((name, int(idx.size),
                                 f"n={idx.size} < {need} (min_samples={min_samples}, "
                                 f"p={levels[-1]} needs {min_calibration_size(levels[-1])})"))
        return cls(pooled, tuple(own), tuple(fallback), levels, int(min_samples), bins)

    # ---- run time

    def for_label(self, label: str) -> ClassCalibration:
        """The calibration used for ``label`` (its own, else the pooled one)."""
        for c in self.classes:
            if c.label == label:
                return c
        return self.pooled

    def scales(self, label: str) -> tuple[float, ...]:
        """Variance scales used for ``label``, one per group of :attr:`groups`."""
        return self.for_label(label).scales

    @property
    def groups(self) -> tuple[str, ...]:
        """The scales' groups: :data:`GROUPS`, or :data:`AXIS_GROUPS` when fitted per
        axis."""
        return AXIS_GROUPS if len(self.pooled.scales) == len(AXIS_GROUPS) else GROUPS

    def level(self, p: float, label: str = "Car", distance: float | None = None) -> float:
        """Calibrated joint-hull level for nominal p and class ``label``.

        With distance bins and ``distance`` [m] (the box centre's distance from the
        sensor) the level of that bin; without, the class's level over all distances.
        A level below :data:`MIN_LEVEL` (scores of 0) is returned as ``MIN_LEVEL``.
        Raises ValueError when the class's calibration set is too small for p, or when
        the level would be 1 (some calibration footprint lies outside every joint hull,
        e.g. a detection with zero variance that missed its object).
        """
        b = None
        if distance is not None and self.distance_bins:
            b = int(np.searchsorted(np.asarray(self.distance_bins), float(distance),
                                    side="right"))
        q = self.for_label(label).level(p, b)
        if q < MIN_LEVEL:  # footprints held by the smallest hull coverage_level tries
            return MIN_LEVEL
        if not q < 1.0:
            raise ValueError(f"calibrated level for p={p}, label={label!r} is {q}: no joint "
                             f"hull level below 1 held enough calibration footprints")
        return q

    def levels(self, boxes, p: float) -> np.ndarray:
        """Calibrated level (K,) for each box: by its label and, with distance bins,
        the distance of its centre from the sensor origin the boxes carry
        (:meth:`UncertainBoxes.distances`, so boxes moved to a road frame keep their
        bins). ValueError as in :meth:`level`."""
        p = check_probability("p", p)
        bx = _as_boxes(boxes)
        d = bx.distances()
        which = (np.searchsorted(np.asarray(self.distance_bins), d, side="right")
                 if self.distance_bins else np.zeros(len(bx), dtype=np.int64))
        out = np.empty(len(bx))
        labels = np.array(bx.labels, dtype=object)
        for key in sorted({(str(lab), int(b)) for lab, b in zip(labels, which)}):
            sel = (labels == key[0]) & (which == key[1])
            dist = float(d[sel][0]) if self.distance_bins else None
            out[sel] = self.level(p, key[0], dist)
        return out

    def apply(self, boxes):
        """Boxes with calibrated (scaled) covariances.

        Parameters
        ----------
        boxes : UncertainBox, UncertainBoxes or list of UncertainBox, as the detector
            reports them.

        Returns
        -------
        UncertainBox for one box, else UncertainBoxes: each box's covariance (and the
        epistemic/aleatoric variance parts) scaled by its class's group scales; means,
        labels and scores unchanged.
        """
        if isinstance(boxes, UncertainBox):
            s = expand_scales(self.scales(boxes.label))
            return UncertainBox(
                boxes.mean, cov=scale_covariances(boxes.cov, self.scales(boxes.label)),
                label=boxes.label, score=boxes.score, class_probs=boxes.class_probs,
                heading=boxes.heading, velocity=boxes.velocity, velocity_cov=boxes.velocity_cov,
                var_epistemic=None if boxes.var_epistemic is None else boxes.var_epistemic * s,
                var_aleatoric=None if boxes.var_aleatoric is None else boxes.var_aleatoric * s)
        boxes = _as_boxes(boxes)
        sc = np.array([self.scales(lab) for lab in boxes.labels], dtype=np.float64)
        sc = sc.reshape(len(boxes), len(self.groups))
        s6 = expand_scales(sc)
        return boxes.replace_arrays(
            cov=scale_covariances(boxes.cov, sc),
            var_epistemic=None if boxes.var_epistemic is None else boxes.var_epistemic * s6,
            var_aleatoric=None if boxes.var_aleatoric is None else boxes.var_aleatoric * s6)

    def hull(self, box: UncertainBox, p: float = 0.95) -> Hull:
        """The calibrated joint hull of a detector box: scale, then the conformal level.

        Parameters
        ----------
        box : UncertainBox with the detector's (uncalibrated) covariance.
        p : nominal coverage in (0, 1).

        Returns
        -------
        Hull : the vertices of ``confidence_hull(apply(box), level(p, box.label),
        method="joint")``, with ``.p`` the nominal p (the coverage calibration claims)
        and ``.level`` the calibrated joint-family level.
        """
        if not isinstance(box, UncertainBox):
            raise ValueError(f"box must be an UncertainBox, got {type(box).__name__}")
        return self.hulls(UncertainBoxes.from_list([box]), p)[0]

    def hulls(self, boxes, p: float = 0.95) -> Hulls:
        """:meth:`hull` for a batch (UncertainBoxes or list of UncertainBox), in order:
        ``confidence_hulls(boxes, p, method="calibrated", calibrator=self)``, one
        vectorised joint-hull call per calibrated level (class and distance bin)."""
        return confidence_hulls(_as_boxes(boxes), p, method="calibrated", calibrator=self)

    # ---- reporting and persistence

    def summary(self) -> dict:
        """Plain-dict overview: per class n, source, scales with standard errors and
        the calibrated levels at :attr:`p_levels`."""
        def entry(c: ClassCalibration, source: str) -> dict:
            levels = {}
            for p in self.p_levels:
                try:
                    levels[str(p)] = self.for_label(c.label).level(p)
                except ValueError:
                    levels[str(p)] = None
            e = {"n": c.n, "source": source,
                 "scales": dict(zip(self.groups, c.scales)),
                 "scale_se": dict(zip(self.groups, c.scale_se)),
                 "n_used": dict(zip(self.groups, c.n_used)),
                 "levels": levels}
            if self.distance_bins:
                edges = (0.0, *self.distance_bins, math.inf)
                e["distance_levels"] = {}
                for b, scores in enumerate(c.bin_scores):
                    name = f"{edges[b]:g}-{edges[b + 1]:g} m"
                    if scores is None:
                        e["distance_levels"][name] = "class level (too few)"
                        continue
                    e["distance_levels"][name] = {
                        str(p): (c.level(p, b) if len(scores) >= min_calibration_size(p)
                                 else None) for p in self.p_levels}
            return e

        out = {"format": FORMAT_NAME, "version": FORMAT_VERSION,
               "p_levels": list(self.p_levels), "min_samples": self.min_samples,
               "distance_bins": list(self.distance_bins),
               "pooled": entry(self.pooled, "pooled"), "classes": {}}
        for c in self.classes:
            out["classes"][c.label] = entry(c, "own")
        for label, n, reason in self.fallback:
            e = entry(self.pooled, "pooled")
            e["n"] = n
            e["reason"] = reason
            out["classes"][label] = e
        return out

    def to_json(self) -> str:
        """Versioned JSON text; :meth:`from_json` restores an equal Calibrator."""
        def cc(c: ClassCalibration) -> dict:
            return {"label": c.label, "n": c.n, "scales": list(c.scales),
                    "scale_se": [_enc(v) for v in c.scale_se], "n_used": list(c.n_used),
                    "scores": list(c.scores),
                    "bin_scores": [None if b is None else list(b) for b in c.bin_scores]}

        return json.dumps({
            "format": FORMAT_NAME, "version": FORMAT_VERSION,
            "p_levels": list(self.p_levels), "min_samples": self.min_samples,
            "distance_bins": list(self.distance_bins),
            "pooled": cc(self.pooled), "classes": [cc(c) for c in self.classes],
            "fallback": [list(f) for f in self.fallback]})

    @classmethod
    def from_json(cls, text: str) -> Calibrator:
        """Parse :meth:`to_json` output (format versions 1 to 3; version 1 has no
        distance bins, versions before 3 no per-axis scales); refuses other formats and
        unknown versions."""
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"calibration file is not valid JSON: {e}") from None
        if not isinstance(d, Mapping) or d.get("format") != FORMAT_NAME:
            got = d.get("format") if isinstance(d, Mapping) else type(d).__name__
            raise ValueError(f"format must be {FORMAT_NAME!r}, got {got!r}")
        if d.get("version") not in READABLE_VERSIONS:
            raise ValueError(f"version {d.get('version')!r} of {FORMAT_NAME} is not "
                             f"supported (this library reads versions "
                             f"{', '.join(map(str, READABLE_VERSIONS))})")
        try:
            def cc(e: Mapping) -> ClassCalibration:
                return ClassCalibration(
                    str(e["label"]), int(e["n"]), tuple(float(v) for v in e["scales"]),
                    tuple(_dec(v) for v in e["scale_se"]), tuple(int(v) for v in e["n_used"]),
                    tuple(float(v) for v in e["scores"]),
                    tuple(None if b is None else tuple(float(v) for v in b)
                          for b in e.get("bin_scores", ())))

            cal = cls(cc(d["pooled"]), tuple(cc(e) for e in d["classes"]),
                      tuple((str(a), int(b), str(c)) for a, b, c in d["fallback"]),
                      tuple(float(p) for p in d["p_levels"]), int(d["min_samples"]),
                      _check_bins(d.get("distance_bins", ())))
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"calibration file is malformed: {e!r}") from None
        return check_loaded_calibration(cal)

    def save(self, path: str | Path) -> None:
        """Write :meth:`to_json` to ``path``."""
        Path(path).write_text(self.to_json())

    @classmethod
    def load(cls, path: str | Path) -> Calibrator:
        """Read a file written by :meth:`save`; ValueError naming the file and the bad
        field for anything :func:`check_loaded_calibration` refuses."""
        try:
            return cls.from_json(Path(path).read_text())
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None


def check_loaded_calibration(cal: Calibrator) -> Calibrator:
    """Refuse a read calibration that no fit could have produced: per class (and
    pooled) three variance scales (four per axis, the same count in every class), each
    finite and > 0, as many standard errors and counts, n >= 0, finite sorted scores,
    one score list (or null) per distance bin; ``p_levels`` in (0, 1); ``min_samples``
    >= 1. Returns ``cal``; ValueError naming the class and field otherwise."""
    _check_p_levels(cal.p_levels)
    if cal.min_samples < 1:
        raise ValueError(f"min_samples must be >= 1, got {cal.min_samples}")
    groups = cal.groups
    for c in (cal.pooled, *cal.classes):
        where = f"class {c.label!r}"
        if len(c.scales) != len(groups) or not all(math.isfinite(v) and v > 0
                                                   for v in c.scales):
            raise ValueError(f"{where}: scales must be {len(groups)} finite numbers > 0 "
                             f"({', '.join(groups)}), got {list(c.scales)}")
        if len(c.scale_se) != len(groups) or len(c.n_used) != len(groups):
            raise ValueError(f"{where}: scale_se and n_used must hold {len(groups)} values "
                             f"each, got {list(c.scale_se)} and {list(c.n_used)}")
        if c.n < 0:
            raise ValueError(f"{where}: n must be >= 0, got {c.n}")
        for name, sc in [("scores", c.scores), *(("bin_scores", b) for b in c.bin_scores
                                                 if b is not None)]:
            a = np.asarray(sc, dtype=np.float64)
            if not np.all(np.isfinite(a)) or np.any(np.diff(a) < 0):
                raise ValueError(f"{where}: {name} must be finite and sorted")
        if c.bin_scores and len(c.bin_scores) != len(cal.distance_bins) + 1:
            raise ValueError(f"{where}: bin_scores must hold one entry per distance bin "
                             f"({len(cal.distance_bins) + 1}), got {len(c.bin_scores)}")
    return cal


def _enc(v: float):
    return v if math.isfinite(v) else "inf"


def _dec(v) -> float:
    return math.inf if v == "inf" else float(v)
