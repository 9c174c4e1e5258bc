"""uncertain_objects: uncertain lidar detections as confidence hulls for planners.

An uncertain object is a Gaussian over the paper's parameter vector
``[x, y, log l, log w, sin 2phi, cos 2phi]`` (sensor frame, metres, radians). This
package turns such objects into convex hulls that hold the true footprint with a
stated probability, checks hulls against ego footprints through FCL, and bounds the
collision probability of a plan. It depends on numpy, scipy, shapely and python-fcl
only. The frames, the parameter vector and the hull family are defined in
``docs/design.md``.

The planner's path: ``UncertainBoxes.from_poses`` (or a detector's output) ->
``confidence_hulls`` (a ``Hulls`` batch) -> ``CollisionChecker`` / ``risk_bound``, or
all at once ``check_trajectory``.
"""

from uncertain_objects.angles import wrap_angle
from uncertain_objects.boxes import UncertainBox, UncertainBoxes
from uncertain_objects.calibration import Calibrator, ClassCalibration, conformal_level
from uncertain_objects.collision import CollisionChecker, TrajectoryCollisions, collides, distance
from uncertain_objects.coverage import coverage_level
from uncertain_objects.hull import Hull, HullMethod, Hulls, confidence_hull, confidence_hulls
from uncertain_objects.matching import DEFAULT_RADIUS, MatchResult, match_boxes, match_detections
from uncertain_objects.metrics import entropy, multiplicative_std, total_variance
from uncertain_objects.polygons import Rings
from uncertain_objects.prediction import predict
from uncertain_objects.probability import (
    CollisionProbability,
    clopper_pearson,
    collision_probability,
    collision_probability_bound,
    collision_probability_bounds,
    risk_bound,
    risk_bounds,
    risk_terms,
)
from uncertain_objects.sampling import sample_footprints
from uncertain_objects.trajectory import TrajectoryCheck, check_trajectory, rectangle_footprint

__version__ = "0.1.0"

__all__ = [
    "DEFAULT_RADIUS",
    "Calibrator",
    "ClassCalibration",
    "MatchResult",
    "TrajectoryCollisions",
    "conformal_level",
    "match_boxes",
    "match_detections",
    "CollisionChecker",
    "CollisionProbability",
    "Hull",
    "HullMethod",
    "Hulls",
    "Rings",
    "TrajectoryCheck",
    "UncertainBox",
    "UncertainBoxes",
    "check_trajectory",
    "clopper_pearson",
    "collides",
    "collision_probability",
    "collision_probability_bound",
    "collision_probability_bounds",
    "confidence_hull",
    "confidence_hulls",
    "coverage_level",
    "distance",
    "entropy",
    "multiplicative_std",
    "predict",
    "rectangle_footprint",
    "risk_bound",
    "risk_bounds",
    "risk_terms",
    "sample_footprints",
    "total_variance",
    "wrap_angle",
]
