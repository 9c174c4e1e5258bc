"""One frame's detections as the detector's inference returns them (numpy, sensor frame).

The parameter vector is ``[x, y, log l, log w, sin 2phi, cos 2phi]`` (canonical l >= w);
:func:`params_to_boxes_np` turns it into ``[x, y, l, w, yaw]`` boxes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detector.model.anchors import CLASSES
from uncertain_objects.metrics import entropy

__all__ = ["Detections", "params_to_boxes_np"]


def params_to_boxes_np(y: np.ndarray) -> np.ndarray:
    """(N, 6) parameter vectors -> (N, 5) ``[x, y, l, w, yaw]``, yaw in (-pi/2, pi/2]."""
    y = np.asarray(y, dtype=np.float64).reshape(-1, 6)
    return np.stack([y[:, 0], y[:, 1], np.exp(y[:, 2]), np.exp(y[:, 3]),
                     0.5 * np.arctan2(y[:, 4], y[:, 5])], 1)


@dataclass
class Detections:
    """Detections of one frame (numpy, sensor frame).

    mean : (N, 6) ``[x, y, log l, log w, sin 2phi, cos 2phi]``, canonical l >= w.
    cov_epistemic, cov_aleatoric : (N, 6, 6); ``cov`` their sum.
    scores : (N,) max foreground class probability; labels : (N,) int (0 car,
    1 pedestrian, 2 cyclist); class_probs : (N, 4) mean softmax (background last);
    entropy : (N,) Shannon entropy of ``class_probs`` [nat].
    """

    mean: np.ndarray
    cov_epistemic: np.ndarray
    cov_aleatoric: np.ndarray
    scores: np.ndarray
    labels: np.ndarray
    class_probs: np.ndarray

    @property
    def cov(self) -> np.ndarray:
        return self.cov_epistemic + self.cov_aleatoric

    @property
    def entropy(self) -> np.ndarray:
        return entropy(self.class_probs)

    @property
    def boxes(self) -> np.ndarray:
        """(N, 5) ``[x, y, l, w, yaw]`` of the means."""
        return params_to_boxes_np(self.mean)

    @property
    def label_names(self) -> list[str]:
        return [CLASSES[int(i)] for i in self.labels]

    def __len__(self) -> int:
        return len(self.mean)

    @classmethod
    def empty(cls) -> Detections:
        z6 = np.zeros((0, 6))
        return cls(z6, np.zeros((0, 6, 6)), np.zeros((0, 6, 6)), np.zeros(0),
                   np.zeros(0, np.int64), np.zeros((0, 4)))

    def select(self, idx) -> Detections:
        return Detections(self.mean[idx], self.cov_epistemic[idx], self.cov_aleatoric[idx],
                          self.scores[idx], self.labels[idx], self.class_probs[idx])

    def to_uncertain_boxes(self):
        """The hand-over object, :class:`uncertain_objects.UncertainBoxes`."""
        from uncertain_objects import UncertainBoxes

        return UncertainBoxes(self.mean, cov=self.cov, labels=self.label_names,
                              scores=self.scores, class_probs=self.class_probs,
                              var_epistemic=np.diagonal(self.cov_epistemic, 0, 1, 2).copy(),
                              var_aleatoric=np.diagonal(self.cov_aleatoric, 0, 1, 2).copy())
