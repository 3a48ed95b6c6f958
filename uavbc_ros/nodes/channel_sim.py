"""``channel_sim`` node: a SIMULATED radio channel for the UB (no real radio involved).

From ``pose`` (geometry_msgs/PoseStamped, QoS ``pose_qos``) and ``backscatter/command``
(uavbc_interfaces/BackscatterCommand) it publishes, at ``rate_hz`` on ROS time and at once
when the command changes (in lockstep: once per ``/clock`` step, when the pose and the
command of that step are in), uavbc_interfaces/Float64Stamped stamped with the ROS time
they refer to, reliable volatile depth 10:

* ``harvested_power_w``: DC power the UB harvests while in harvest mode at its position
  (LEH eq. 7a or sigmoid NLEH eq. 7b per ``harvest.model``).  It is published in both
  modes; the controller credits it only during harvest phases;
* ``rate_bps``: backscatter rate at the destination while the command is backscatter with
  the commanded eta, else 0;
* ``uplink_rate_bps``: source -> UB rate.

``channel.fading: none`` gives exactly the Lemma 1 rates and mean-power harvest the planner
assumes; ``rician`` draws |h|^2 of both hops per update (``channel.rician_k_db``, seeded by
``channel.seed``) and reports instantaneous values (:mod:`uavbc_ros.core.model.channel`).  The
altitude is the pose's z when ``use_pose_altitude`` is true and z > 0, else
``scenario.altitude_m``.  Nothing is published before the first pose; poses in another
frame, with a NaN position or stamped before the last accepted one are ignored (logged,
diagnostics ``rejected_poses``) and the last good position is kept.  The radio
parameters may be changed at run time (validated as a whole; a rejected set changes
nothing); a new ``channel.seed`` restarts the generator.
"""

from __future__ import annotations

import collections
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.node import Node
from uavbc_interfaces.msg import BackscatterCommand, Float64Stamped

from . import conversions as cv
from .lockstep import LOCKSTEP_FIELD, LockstepStepper
from .log_throttle import bounded
from .node_main import run_node
from .node_params import declare_node_parameters, now_s
from .pose_input import declare_pose_frame_id, PoseInput, PoseRejections
from .qos import (diagnostic_name, diagnostics_qos, DIAGNOSTICS_TOPIC, POSE_QOS_CHOICES,
                  pose_subscription_qos, stream_qos)
from .ros_params import config_from_node, declare_config_parameters, install_config_validator
from ..core.config import Config, Field
from ..core.execution.stamped import STAMP_EPS_S
from ..core.model import Scenario
from ..core.model.channel import ChannelSample, sample_channel

NODE_NAME = 'channel_sim'
NODE_PARAMETERS = {
    'rate_hz': Field('float', 50.0, 'publication rate of the channel values', 'Hz', low=0.0,
                     low_open=True, high=10000.0),
    'pose_qos': Field('str', 'sensor_data', 'QoS of the pose subscription', '',
                      choices=POSE_QOS_CHOICES),
    'use_pose_altitude': Field('bool', True, 'take the altitude from the pose z (> 0) '
                               'instead of scenario.altitude_m', ''),
    'frame_id': Field('str', cv.DEFAULT_FRAME_ID, 'expected frame of the pose', ''),
    'diagnostics_period_s': Field('float', 1.0, 'period of the diagnostics message', 's',
                                  low=0.0, low_open=True, high=3600.0),
    'lockstep': LOCKSTEP_FIELD,
}


class ChannelSim(PoseRejections, Node):
    """SIMULATED channel: pose + command -> harvested power and rates (module docstring)."""

    def __init__(self, **kwargs):
        """Declare parameters, topics and the ROS-time timer; raises ConfigError if invalid."""
        super().__init__(NODE_NAME, **kwargs)
        declare_config_parameters(self)
        self._p = declare_node_parameters(self, NODE_PARAMETERS)
        self._apply_config(config_from_node(self), reseed=True)
        install_config_validator(self, self._on_config)
        self._xyz: np.ndarray | None = None
        # A simulated channel at the last good position: only the ordering is checked.
        pose_frame_id = declare_pose_frame_id(self, self._p['frame_id'])
        self._pose_input = PoseInput(self.get_logger(), pose_frame_id)
        self._mode = cv.Mode.HARVEST
        self._eta = 0.0
        self._last: ChannelSample | None = None
        self._updates = 0
        self._non_finite = 0
        self._pose_stamp_s: float | None = None
        self._command_stamp_s: float | None = None
        # lockstep: poses (stamp, xyz) and commands (stamp, mode, eta) not yet stepped past
        self._step_poses: collections.deque = collections.deque()
        self._step_commands: collections.deque = collections.deque()
        self._pub_harvest = self.create_publisher(Float64Stamped, 'harvested_power_w',
                                                  stream_qos())
        self._pub_rate = self.create_publisher(Float64Stamped, 'rate_bps', stream_qos())
        self._pub_uplink = self.create_publisher(Float64Stamped, 'uplink_rate_bps',
                                                 stream_qos())
        self._pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               diagnostics_qos())
        self.create_subscription(PoseStamped, 'pose', self._on_pose,
                                 pose_subscription_qos(self._p['pose_qos']))
        self.create_subscription(BackscatterCommand, 'backscatter/command', self._on_command,
                                 stream_qos())
        self.lockstep: LockstepStepper | None = None
        if self._p['lockstep']:
            self.lockstep = LockstepStepper(self, NODE_NAME, self._lockstep_step)
        else:
            self.create_timer(1.0 / self._p['rate_hz'], self._update)
        self.create_timer(self._p['diagnostics_period_s'], self._publish_diagnostics)
        self.get_logger().info('SIMULATED channel: fading {}, harvest model {}, {:g} Hz'.format(
            self._cfg.channel.fading, self._cfg.harvest.model, self._p['rate_hz']))

    def _apply_config(self, cfg: Config, reseed: bool) -> None:
        self._cfg = cfg
        self._sc = Scenario.from_config(cfg)
        if reseed:
            self._rng = np.random.default_rng(int(cfg.channel.seed))

    def _on_config(self, cfg: Config, changed: list[str]) -> None:
        self._apply_config(cfg, reseed='channel.seed' in changed)
        self.get_logger().info('SIMULATED channel reconfigured: {}'.format(', '.join(changed)))

    @property
    def last_sample(self) -> ChannelSample | None:
        """Return the last published channel sample (None before the first pose)."""
        return self._last

    def _on_pose(self, msg: PoseStamped) -> None:
        accepted = self._pose_input.accept(msg, now_s(self))
        if accepted is not None:
            if self.lockstep is not None:
                self._step_poses.append(accepted)
                self.lockstep.poll()
            else:
                self._pose_stamp_s, self._xyz = accepted

    def _on_command(self, msg: BackscatterCommand) -> None:
        try:
            command = cv.command_from_msg(msg)
        except ValueError as err:
            self.get_logger().warning('ignored command: {}'.format(bounded(err)),
                                      throttle_duration_sec=5.0)
            return
        if self._command_stamp_s is not None and command.stamp_s < self._command_stamp_s:
            self.get_logger().warning('ignored command stamped {:.3f} s, before the last one '
                                      '({:.3f} s)'.format(command.stamp_s,
                                                          self._command_stamp_s),
                                      throttle_duration_sec=5.0)
            return
        if self.lockstep is not None:
            self._command_stamp_s = command.stamp_s
            self._step_commands.append((command.stamp_s, command.mode, command.eta))
            self.lockstep.poll()
            return
        changed = command.mode != self._mode or command.eta != self._eta
        self._mode, self._eta = command.mode, command.eta
        self._command_stamp_s = command.stamp_s
        if changed:
            self._update()

    def _lockstep_step(self, t_s: float) -> bool:
        """One lockstep tick at t_s: needs the pose and the controller's command of t_s.

        The inputs are kept by stamp: the vehicle and the controller may already have sent
        those of the next step (the runner publishes it before this node reports t_s), and
        the tick uses the latest pose and command stamped at or before t_s.
        """
        pose = _take_until(self._step_poses, t_s)
        command = _take_until(self._step_commands, t_s)
        if pose is None or command is None:
            return False
        self._pose_stamp_s, self._xyz = pose
        _, self._mode, self._eta = command
        self._update(t_s)
        return True

    def _scenario_at_pose(self) -> Scenario:
        z = float(self._xyz[2])
        if self._p['use_pose_altitude'] and z > 0.0 and z != self._sc.altitude_m:
            return self._sc.replace(altitude_m=z)
        return self._sc

    def _update(self, stamp_s: float | None = None) -> None:
        if self._xyz is None:
            return
        cfg = self._cfg
        sample = sample_channel(self._scenario_at_pose(), self._xyz[:2],
                                self._mode == cv.Mode.BACKSCATTER, self._eta,
                                cfg.channel.fading, cfg.channel.rician_k_db, self._rng)
        values = (sample.harvested_power_w, sample.rate_bps, sample.uplink_rate_bps)
        if not all(math.isfinite(v) for v in values):
            # a degenerate pose (e.g. an altitude of 1e-160 m): nothing non-finite goes out
            # (issue 20 D14); the consumers' samples go stale instead
            self._non_finite += 1
            self.get_logger().warning(
                'channel at pose {} is not finite ({}): not published'.format(
                    [float(v) for v in self._xyz], [float(v) for v in values]),
                throttle_duration_sec=5.0)
            return
        self._last = sample
        self._updates += 1
        # the values at the pose and command of this instant
        stamp = now_s(self) if stamp_s is None else stamp_s
        for pub, value in ((self._pub_harvest, sample.harvested_power_w),
                           (self._pub_rate, sample.rate_bps),
                           (self._pub_uplink, sample.uplink_rate_bps)):
            if self.lockstep is not None and stamp_s is not None:
                self.lockstep.publish(pub, cv.stamped_msg(value, stamp))
            else:
                pub.publish(cv.stamped_msg(value, stamp))

    def _publish_diagnostics(self) -> None:
        cfg, last = self._cfg, self._last
        values = {
            'simulated': True,
            'fading': cfg.channel.fading,
            'rician_k_db': cfg.channel.rician_k_db,
            'seed': cfg.channel.seed,
            'harvest_model': cfg.harvest.model,
            'mode': 'backscatter' if self._mode == cv.Mode.BACKSCATTER else 'harvest',
            'eta': self._eta,
            'updates': self._updates,
            'non_finite_samples': self._non_finite,
            'rejected_poses': self.pose_rejections,
            'last_pose_rejection': self.last_pose_rejection,
        }
        if last is not None:
            values.update({'harvested_power_w': last.harvested_power_w,
                           'rate_bps': last.rate_bps,
                           'uplink_rate_bps': last.uplink_rate_bps,
                           'gain_su': last.gain_su, 'gain_ud': last.gain_ud})
            level, message = DiagnosticStatus.OK, 'SIMULATED channel running'
        else:
            level, message = DiagnosticStatus.WARN, 'SIMULATED channel waiting for a pose'
        status = cv.diagnostic_status(diagnostic_name(self), level, message, values,
                                      hardware_id='simulated')
        self._pub_diag.publish(cv.diagnostic_array(now_s(self), [status]))


def _take_until(queue: collections.deque, t_s: float):
    """Latest entry of ``queue`` (stamp first, in stamp order) stamped at or before t_s.

    Returns None while no entry is stamped at t_s or later (the input of t_s has not
    arrived yet); otherwise drops the entries before the one returned, which stays first
    (the earliest entry if all are later than t_s).
    """
    if not queue or queue[-1][0] < t_s - STAMP_EPS_S:
        return None
    while len(queue) > 1 and queue[1][0] <= t_s + STAMP_EPS_S:
        queue.popleft()
    return queue[0]


def main(args=None) -> int:
    """Run the node (console script ``channel_sim``); status 2 on an invalid configuration."""
    return run_node('channel_sim', ChannelSim, args)


if __name__ == '__main__':
    raise SystemExit(main())
