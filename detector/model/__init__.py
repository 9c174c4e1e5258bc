"""The two-stage MC-dropout detector network (torch)."""

from detector.model.configs import REGISTRY, DetectorConfig, Likelihood, MCMode, get_config
from detector.model.detector import GridBatch, GridGeometry, TwoStageDetector

__all__ = ["REGISTRY", "DetectorConfig", "GridBatch", "GridGeometry", "Likelihood", "MCMode",
           "TwoStageDetector", "get_config"]
