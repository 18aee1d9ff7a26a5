"""keyclone.keypose: key-pose detectors, the equation-4 error and the optimal DP. Pure: nothing here reads
files, prints or talks to a robot."""

from .error import keypose_error_deg, per_joint_error_deg, reconstruct  # noqa: F401
from .optimal import optimal_error_deg, optimal_indices, optimal_many  # noqa: F401
from .registry import ALGORITHMS, DEFAULT_ALGORITHM, Detector, detect, get_detector, run_stream  # noqa: F401
from .types import KeyPoses, StreamingDetector  # noqa: F401
