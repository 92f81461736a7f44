"""diptych: factor-graph smoothing (Gauss-Newton, Levenberg-Marquardt,
Dogleg, iSAM2), certification after SE-Sync, FastSLAM (landmark and grid)
and EKF-SLAM side by side, on the same models and datasets.

Conventions: poses are ``world_from_body``; SE2 tangent ``[x, y, theta]``,
SE3 tangent ``[omega, v]``; perturbations on the right (``x * Exp(d)``);
cost ``0.5 * sum r^T Omega r`` (GTSAM's; g2o's chi2 is twice this); metres,
radians, seconds. Keys are strings: ``"x3"`` is pose 3, ``"l2"`` landmark 2
(``diptych.X(3)``, ``diptych.L(2)``).

>>> import diptych
>>> graph = diptych.datasets.load("m3500")
>>> result = diptych.optimize(graph, "lm")
>>> round(result.cost, 6)
68.957439
"""

from ._diptych import (
    CustomFactor,
    DatasetError,
    DiptychError,
    EstimatorError,
    Factor,
    Filter,
    Graph,
    GridFastSlam,
    Isam2,
    Noise,
    OptimizeResult,
    Pose2,
    Pose3,
    SolverError,
    Stream,
    Values,
    __version__,
    certify,
    compare,
    gridslam,
    key,
    optimize,
)
from . import datasets, metrics


def X(index: int) -> str:
    """The key of pose ``index``: ``"x<index>"``."""
    return key("x", index)


def L(index: int) -> str:
    """The key of landmark ``index``: ``"l<index>"``."""
    return key("l", index)


__all__ = [
    "CustomFactor",
    "DatasetError",
    "DiptychError",
    "EstimatorError",
    "Factor",
    "Filter",
    "Graph",
    "GridFastSlam",
    "Isam2",
    "L",
    "Noise",
    "OptimizeResult",
    "Pose2",
    "Pose3",
    "SolverError",
    "Stream",
    "Values",
    "X",
    "__version__",
    "certify",
    "compare",
    "datasets",
    "gridslam",
    "key",
    "metrics",
    "optimize",
]
