"""The validated ``pose`` input shared by controller, channel_sim and setpoint_bridge.

A pose is accepted when it is in the expected frame with a finite position
(:func:`.conversions.pose_from_msg`) and its stamp passes the node's
:class:`uavbc_ros.core.execution.pose_gate.PoseGate` (stale, future, out of order).  A
rejected pose is counted, its reason kept for the diagnostics, and logged (throttled); the
node keeps its last good pose.

The expected frame is the node's ``pose_frame_id`` parameter (:func:`declare_pose_frame_id`,
default ``map``), separate from the frame of the plan: ArduPilot's DDS client labels its
local ENU position ``base_link``, and accepting it must not relabel the plan.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import conversions as cv
from .log_throttle import bounded
from .node_params import declare_node_parameters
from ..core.config import ConfigError, Field
from ..core.execution.pose_gate import PoseGate

#: Shortest interval between two "ignored pose" warnings of one node [s].
REJECTION_LOG_PERIOD_S = 5.0
#: The ``pose_frame_id`` parameter of every node that reads ``pose``.
POSE_FRAME_FIELD = Field('str', cv.DEFAULT_FRAME_ID, 'frame_id of the accepted poses (ENU '
                         'axes, origin of the plan frame; ArduPilot DDS: base_link)', '')


def declare_pose_frame_id(node, plan_frame_id: str) -> str:
    """Declare the read-only ``pose_frame_id`` parameter on ``node``; return its value.

    Its default is the node's plan frame ``plan_frame_id`` (``map`` unless changed), so a node
    whose ``frame_id`` was set keeps accepting poses in that frame, as before.

    Raises
    ------
    ConfigError
        when it is not a non-empty string.

    """
    field = dataclasses.replace(POSE_FRAME_FIELD, default=plan_frame_id)
    frame = declare_node_parameters(node, {'pose_frame_id': field})['pose_frame_id']
    if not frame:
        raise ConfigError('pose_frame_id must be a non-empty frame name, got {!r}'.format(frame))
    return frame


class PoseInput:
    """Frame, finite-position and stamp checks of a node's ``pose`` subscription."""

    def __init__(self, logger, frame_id: str, max_age_s: float | None = None,
                 max_future_s: float | None = None):
        """Check poses against ``frame_id`` and a PoseGate(max_age_s, max_future_s)."""
        self._logger = logger
        self.frame_id = frame_id
        self.gate = PoseGate(max_age_s=max_age_s, max_future_s=max_future_s)
        self.rejections = 0
        self.last_rejection = ''

    def accept(self, msg, now_s: float) -> tuple[float, np.ndarray] | None:
        """Return (stamp [s], xyz [m]) of a good pose at ROS time ``now_s``, else None."""
        try:
            stamp_s, xyz = cv.pose_from_msg(msg, expected_frame=self.frame_id)
        except ValueError as err:
            self._reject(str(err))
            return None
        reason = self.gate.check(stamp_s, now_s)
        if reason is not None:
            self._reject(reason)
            return None
        return stamp_s, xyz

    def _reject(self, reason: str) -> None:
        reason = bounded(reason)
        self.rejections += 1
        self.last_rejection = reason
        self._logger.warning('ignored pose: {}'.format(reason),
                             throttle_duration_sec=REJECTION_LOG_PERIOD_S)


class PoseRejections:
    """Mixin of the nodes that check their poses with a :class:`PoseInput` in ``_pose_input``.

    Their pose rejections as properties (the tests and the diagnostics ``rejected_poses`` /
    ``last_pose_rejection`` read them).
    """

    _pose_input: PoseInput

    @property
    def pose_rejections(self) -> int:
        """Return the number of rejected poses (frame, NaN, and the node's stamp checks)."""
        return self._pose_input.rejections

    @property
    def last_pose_rejection(self) -> str:
        """Reason of the last rejected pose ('' if none)."""
        return self._pose_input.last_rejection
