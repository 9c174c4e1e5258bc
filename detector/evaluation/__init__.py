"""Evaluation of detections on the KITTI bird's-eye-view benchmark.

>>> from detector.evaluation import evaluate, evaluate_folder, format_table
"""

from detector.evaluation.kitti_ap import (
    camera_bev_boxes,
    evaluate,
    evaluate_folder,
    format_table,
    interpolated_ap,
    recall_thresholds,
)

__all__ = ["evaluate", "evaluate_folder", "format_table", "camera_bev_boxes",
           "recall_thresholds", "interpolated_ap"]
