"""Joints from fitted part motions: type (revolute/prismatic), axis, pivot, range, dynamics."""

from structuregs.articulate.joints import (  # noqa: F401
    PRISMATIC_DYNAMICS,
    REVOLUTE_DYNAMICS,
    JointConfig,
    JointDynamics,
    JointEstimate,
    JointEstimationError,
    axis_angle_matrix,
    estimate_joint,
    estimate_joints,
    joint_motion,
    read_joint_config,
    read_joints,
    refine_joints,
    revolute_pivot,
    rotation_axis_angle,
    search_kind_scores,
    write_joints,
)
