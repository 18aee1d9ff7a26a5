"""keyclone.kinematics: the joint table, inverse kinematics and joint trajectories."""

from .ik import FrameSolver, IKConfig, config_for, solve, solve_angles, to_trajectory  # noqa: F401
from .joints import JOINT_NAMES, angles_to_counts_float, clamp_counts  # noqa: F401
