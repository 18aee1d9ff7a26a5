"""keyclone.keypose: key-pose detectors, the equation-4 error and the optimal DP.

    from keyclone.keypose import detect, get_detector, ALGORITHMS
    kp = detect(counts, times_s, algorithm="keyclone", budget=0.4)   # -> KeyPoses

Pure cores: nothing here reads files, prints or talks to a robot.
"""

from .error import keypose_error_deg, per_joint_error_deg, reconstruct
from .optimal import optimal_error_deg, optimal_indices, optimal_many
from .registry import ALGORITHMS, DEFAULT_ALGORITHM, Detector, detect, get_detector, run_stream
from .types import KeyPoses, StreamingDetector

__all__ = [
    "ALGORITHMS",
    "DEFAULT_ALGORITHM",
    "Detector",
    "KeyPoses",
    "StreamingDetector",
    "detect",
    "get_detector",
    "keypose_error_deg",
    "optimal_error_deg",
    "optimal_indices",
    "optimal_many",
    "per_joint_error_deg",
    "reconstruct",
    "run_stream",
]
