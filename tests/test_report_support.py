"""Shared pieces of the report and calibrate tests (no tests here): a tiny synthetic
KITTI set, a tiny untrained checkpoint, synthetic detections with known noise."""

import hashlib

import numpy as np
import pytest
import torch

from uncertain_objects import UncertainBoxes

torch.set_num_threads(1)

# Reported std of each parameter [x, y, log l, log w, sin 2phi, cos 2phi] of the oracle.
ORACLE_SD = np.array([0.25, 0.2, 0.06, 0.06, 0.08, 0.08])


def _key(points) -> str:
    return hashlib.sha1(np.ascontiguousarray(points[:50]).tobytes()).hexdigest()


class OracleDetector:
    """Labelled boxes plus N(0, sd^2) noise on the parameter vector, reporting the
    variance ``sd^2 * miscal`` (miscal 1: right), and ``fp`` extra far-off cars per frame
    (false positives). Frames are recognised by their points."""

    def __init__(self, ds, sd=ORACLE_SD, miscal=1.0, seed=0, fp=1):
        from detector.report.cache import frame_truth

        self.truth = {_key(fr.points): frame_truth(fr) for fr in ds}
        self.sd, self.miscal, self.fp = np.asarray(sd), float(miscal), int(fp)
        self.rng = np.random.default_rng(seed)
        self.spec = None
        self.config = None
        self.calls = 0

    def detect(self, points, T=15, mode=None):
        self.calls += 1
        boxes, labels, _ = self.truth[_key(points)]
        yaw = boxes[:, 4]
        y = np.column_stack([boxes[:, :2], np.log(boxes[:, 2:4]), np.sin(2 * yaw),
                             np.cos(2 * yaw)])
        y = y + self.rng.normal(size=y.shape) * self.sd
        labels = list(labels) + ["Car"] * self.fp
        y = np.vstack([y, np.tile([[90.0, 90.0, np.log(4.0), np.log(2.0), 0.0, 1.0]],
                                  (self.fp, 1))])
        n = len(y)
        var = np.tile(self.sd**2 * self.miscal, (n, 1))
        cp = np.tile([0.7, 0.1, 0.1, 0.1], (n, 1))
        return UncertainBoxes(y, var=var, labels=labels, scores=self.rng.uniform(0.3, 1.0, n),
                              class_probs=cp, var_epistemic=0.5 * var, var_aleatoric=0.5 * var)


def synthetic_boxes(n, seed, miscal=1.0, labels=None):
    """n boxes and true footprints drawn from each box's true distribution; the boxes
    report ``miscal`` times the true covariance."""
    from uncertain_objects import sample_footprints

    rng = np.random.default_rng(seed)
    x, y = rng.uniform(3, 45, n), rng.uniform(-20, 20, n)
    yaw = rng.uniform(-np.pi / 2, np.pi / 2, n)
    mean = np.column_stack([x, y, np.full(n, np.log(4.2)), np.full(n, np.log(1.8)),
                            np.sin(2 * yaw), np.cos(2 * yaw)])
    sd = ORACLE_SD * (1 + x[:, None] / 40)
    truth = UncertainBoxes(mean, var=sd**2)
    corners = sample_footprints(truth, 1, rng=rng)[:, 0]
    return UncertainBoxes(mean, var=sd**2 * miscal, labels=labels or ["Car"] * n), corners


@pytest.fixture(scope="session")
def tiny_kitti(tmp_path_factory):
    from detector.synth import generate_dataset

    root = tmp_path_factory.mktemp("report_synth")
    return generate_dataset(root, frames=8, seed=3, profile="mixed", fast=True, progress=False,
                            split_fractions=(0.25, 0.5, 0.25))


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory):
    from detector.checkpoint import save_checkpoint
    from detector.gridmap import GridSpec
    from detector.model import TwoStageDetector

    torch.manual_seed(0)
    model = TwoStageDetector("l1_dropout", 5, width=16, num_rois=20).eval()
    spec = GridSpec(x_range=(0.0, 20.48), y_range=(-10.24, 10.24))
    return save_checkpoint(tmp_path_factory.mktemp("report_ckpt") / "tiny.pt", model,
                           spec.to_dict())
