"""keyclone.kinematics: the joint table, inverse kinematics and joint trajectories."""

from .ik import (  # noqa: F401 - the package API
    DEFAULT_CONFIG,
    LIMITS_HIGH_DEG,
    LIMITS_LOW_DEG,
    FrameSolver,
    IKConfig,
    JointTrajectory,
    config_for,
    forward_arms,
    limit_excess_deg,
    solve,
    solve_angles,
    solve_frame,
    to_trajectory,
    torso_frames,
)
from .joints import (  # noqa: F401 - the package API
    CENTER_COUNT,
    DEG_PER_COUNT,
    JOINT_NAMES,
    JOINTS,
    N_JOINTS,
    angles_to_counts_float,
    clamp_counts,
    counts_to_angles,
    joint_index,
)
