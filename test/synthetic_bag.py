"""A mission bag written independently of the project: rosbags' Writer and Jazzy types only.

:func:`write_mission_bag` writes a small mission (N = 4 slots of 0.5 s, one replan) into a
rosbag2/MCAP bag with the standard ROS2_JAZZY typestore of ``rosbags`` (no rclpy, none of
the project's code) and returns the numbers a correct report must find, constructed by hand.

``layout='legacy'`` (the default) writes the topic types of the first releases: the
positional std_msgs/Float64MultiArray ``schedule`` and ``backscatter/command`` and unstamped
std_msgs/Float64 telemetry, with the Path stamped with the mission start.  ``layout='current'``
writes uavbc_interfaces/Schedule, BackscatterCommand and Float64Stamped (their definitions
read from the ``.msg`` files of ``interfaces/uavbc_interfaces``) and stamps each Path and its
schedule with one plan stamp.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

START_S = 100.0
SLOT_S = 0.5
PLAN_A = np.array([[0.0, 10.0], [5.0, 5.0], [10.0, 0.0], [15.0, 5.0], [20.0, 10.0]])
PLAN_B = np.array([[0.0, 10.0], [5.0, 5.0], [10.0, 0.0], [14.0, 6.0], [20.0, 10.0]])
ALTITUDE_M = 10.0
TAU_A, ETA_A = [0.5] * 5, [0.5] * 5
TAU_B, ETA_B = [0.5, 0.5, 0.8, 0.8, 0.2], [0.5, 0.5, 0.4, 0.4, 0.3]
SOURCE_XY, DESTINATION_XY = (4.0, 1.0), (16.0, -1.0)


def _ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


def expected_planned_bits(source_xy, destination_xy) -> float:
    """B sum tau dt log2(1 + Theta eta P_s / (d_su^a d_ud^a)) with the default radio.

    Defaults (config/default.yaml): B = 1 MHz, P_s = 5 W, omega_0 = -30 dB, sigma^2 =
    -90 dBW, alpha = 2; Theta = exp(-E) omega_0^2 / sigma^2 (Lemma 1).
    """
    theta = math.exp(-0.5772156649015329) * (1e-3) ** 2 / 1e-9
    total = 0.0
    for (x, y), tau, eta in zip(PLAN_B, TAU_B, ETA_B):
        d2s = ALTITUDE_M ** 2 + (x - source_xy[0]) ** 2 + (y - source_xy[1]) ** 2
        d2d = ALTITUDE_M ** 2 + (x - destination_xy[0]) ** 2 + (y - destination_xy[1]) ** 2
        total += tau * SLOT_S * 1e6 * math.log2(1.0 + theta * eta * 5.0 / (d2s * d2d))
    return total


MSG_DIR = Path(__file__).resolve().parents[1] / 'interfaces' / 'uavbc_interfaces' / 'msg'


def write_mission_bag(path: Path, with_positions: bool = True, namespace: str = '/ub1',
                      hostile: dict | None = None, layout: str = 'legacy') -> dict:
    """Write the synthetic mission bag at ``path``; return the expected summary values.

    ``hostile`` replaces parts of the replan (the second plan and schedules) to build bad
    bags: ``plan_b`` (positions (5, 2) or (5, 3)), ``tau_b``, ``eta_b``, ``slot_s_b`` (the
    schedule's slot length), ``config_text`` (the stored configuration),
    ``stale_plan_at_s`` (plan 0 recorded again at this bag time); the expected values are
    then those of the unchanged bag.
    """
    hostile = dict(hostile or {})
    assert layout in ('legacy', 'current'), layout
    current = layout == 'current'
    ts = get_typestore(Stores.ROS2_JAZZY)
    if current:
        own: dict = {}
        for msg_file in sorted(MSG_DIR.glob('*.msg')):
            own.update(get_types_from_msg(msg_file.read_text(),
                                          'uavbc_interfaces/msg/' + msg_file.stem))
        ts.register(own)
    types = ts.types
    Time = types['builtin_interfaces/msg/Time']
    Header = types['std_msgs/msg/Header']
    Point, Quaternion = types['geometry_msgs/msg/Point'], types['geometry_msgs/msg/Quaternion']
    Pose, PoseStamped = types['geometry_msgs/msg/Pose'], types['geometry_msgs/msg/PoseStamped']
    PathMsg, Float64 = types['nav_msgs/msg/Path'], types['std_msgs/msg/Float64']
    Array, Layout = types['std_msgs/msg/Float64MultiArray'], types['std_msgs/msg/MultiArrayLayout']
    Dim = types['std_msgs/msg/MultiArrayDimension']
    DiagArray = types['diagnostic_msgs/msg/DiagnosticArray']
    DiagStatus, KeyValue = types['diagnostic_msgs/msg/DiagnosticStatus'], types[
        'diagnostic_msgs/msg/KeyValue']
    String = types['std_msgs/msg/String']

    def header(t_s: float) -> object:
        ns = _ns(t_s)
        return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id='map')

    def pose(t_s: float, xyz) -> object:
        return PoseStamped(header=header(t_s), pose=Pose(
            position=Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)))

    def plan(q, stamp_s: float) -> object:
        q = np.asarray(q, dtype=float)
        if q.shape[1] == 2:
            q = np.column_stack([q, np.full(q.shape[0], ALTITUDE_M)])
        return PathMsg(header=header(stamp_s if current else START_S), poses=[
            pose(START_S + n * SLOT_S, xyz) for n, xyz in enumerate(q)])

    def schedule(plan_id: int, tau, eta, slot_s: float = SLOT_S, stamp_s: float = START_S
                 ) -> object:
        if current:
            return types['uavbc_interfaces/msg/Schedule'](
                header=header(stamp_s), plan_id=plan_id, start_time=header(START_S).stamp,
                slot_s=slot_s, tau=np.array(tau, dtype=float), eta=np.array(eta, dtype=float))
        n1 = len(tau)
        return Array(layout=Layout(dim=[Dim(label='tau_eta', size=2, stride=2 * n1),
                                        Dim(label='slot', size=n1, stride=n1)],
                                   data_offset=3),
                     data=np.array([START_S, slot_s, float(plan_id)] + list(tau) + list(eta)))

    def command(mode: int, eta: float, slot: int, t_s: float) -> object:
        if current:
            return types['uavbc_interfaces/msg/BackscatterCommand'](
                header=header(t_s), mode=mode, eta=eta, slot=slot, plan_id=0)
        return Array(layout=Layout(dim=[Dim(label='mode_eta_slot', size=3, stride=3)],
                                   data_offset=0),
                     data=np.array([float(mode), eta, float(slot)]))

    def scalar(value: float, t_s: float) -> object:
        if current:
            return types['uavbc_interfaces/msg/Float64Stamped'](header=header(t_s), data=value)
        return Float64(data=value)

    schedule_type = ('uavbc_interfaces/msg/Schedule' if current
                     else 'std_msgs/msg/Float64MultiArray')
    command_type = ('uavbc_interfaces/msg/BackscatterCommand' if current
                    else 'std_msgs/msg/Float64MultiArray')
    scalar_type = 'uavbc_interfaces/msg/Float64Stamped' if current else 'std_msgs/msg/Float64'
    msgs: list[tuple[str, str, float, object]] = []
    pre = namespace.rstrip('/') + '/'
    # plan stamps (layout 'current'): 99.9 s for plan 0, 101.0 s for the replan
    msgs.append((pre + 'plan', 'nav_msgs/msg/Path', 99.9, plan(PLAN_A, 99.9)))
    msgs.append((pre + 'schedule', schedule_type, 99.9, schedule(0, TAU_A, ETA_A,
                                                                 stamp_s=99.9)))
    msgs.append((pre + 'plan', 'nav_msgs/msg/Path', 101.05,
                 plan(hostile.get('plan_b', PLAN_B), 101.0)))
    replan = (1, hostile.get('tau_b', TAU_B), hostile.get('eta_b', ETA_B),
              hostile.get('slot_s_b', SLOT_S), 101.0)
    msgs.append((pre + 'schedule', schedule_type, 101.05, schedule(*replan)))
    msgs.append((pre + 'schedule', schedule_type, 101.5, schedule(*replan)))
    if 'stale_plan_at_s' in hostile:
        # plan 0 again, after the final schedule (a stale re-offer by another writer)
        msgs.append((pre + 'plan', 'nav_msgs/msg/Path', hostile['stale_plan_at_s'],
                     plan(PLAN_A, 99.9)))
    # Poses: the plan in force (A before its replacement at 101.05 s, then B) at the stamp
    # plus a known offset in y; one pose before the mission start and one after its end with
    # large offsets, which the report must leave out.
    offsets = []
    for k in range(11):
        stamp = START_S + 0.25 * k
        q = PLAN_A if stamp + 0.01 < 101.05 else PLAN_B
        times = START_S + SLOT_S * np.arange(q.shape[0])
        x, y = np.interp(stamp, times, q[:, 0]), np.interp(stamp, times, q[:, 1])
        dy = 0.1 * (k % 4)
        offsets.append(dy)
        msgs.append((pre + 'pose', 'geometry_msgs/msg/PoseStamped', stamp + 0.01,
                     pose(stamp, (x, y + dy, ALTITUDE_M))))
    msgs.append((pre + 'pose', 'geometry_msgs/msg/PoseStamped', 99.95,
                 pose(99.8, (0.0, 17.0, ALTITUDE_M))))
    msgs.append((pre + 'pose', 'geometry_msgs/msg/PoseStamped', 103.01,
                 pose(103.0, (20.0, 15.0, ALTITUDE_M))))
    energy = [0.0, 1e-6, 3e-6, 2e-6, 4e-6]
    for k, value in enumerate(energy):
        msgs.append((pre + 'energy_j', scalar_type, START_S + 0.5 * k,
                     scalar(value, START_S + 0.5 * k)))
    delivered = [0.0, 1000.0, 5000.0, 12000.0]
    for k, value in enumerate(delivered):
        msgs.append((pre + 'delivered_bits', scalar_type, START_S + 0.5 * (k + 1),
                     scalar(value, START_S + 0.5 * (k + 1))))
    for t_s, mode, slot in ((100.0, 0, 0), (100.25, 1, 0), (100.5, 0, 1), (100.75, 1, 1),
                            (101.0, 0, 2)):
        msgs.append((pre + 'backscatter/command', command_type, t_s,
                     command(mode, 0.5 if mode else 0.0, slot, t_s)))
    values = [KeyValue(key='objective_bits', value='12345.5')]
    if with_positions:
        values += [KeyValue(key='scenario.source_xy_m', value='[4.0, 1.0]'),
                   KeyValue(key='scenario.destination_xy_m', value='[16.0, -1.0]')]
    msgs.append((pre + 'diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 100.0,
                 DiagArray(header=header(100.0), status=[DiagStatus(
                     level=0, name='planner', message='ok', hardware_id='uavbc',
                     values=values)])))
    msgs.append(('/chatter', 'std_msgs/msg/String', 100.2, String(data='not a mission topic')))

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        if 'config_text' in hostile:
            writer.set_custom_data('uavbc_ros.config', hostile['config_text'])
        conns = {}
        for topic, msgtype, _t, _m in msgs:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
        for topic, msgtype, t_s, msg in sorted(msgs, key=lambda m: m[2]):
            writer.write(conns[topic], _ns(t_s), ts.serialize_cdr(msg, msgtype))
    source = SOURCE_XY if with_positions else (5.0, 0.0)
    destination = DESTINATION_XY if with_positions else (15.0, 0.0)
    return {
        'planned_bits': expected_planned_bits(source, destination),
        'planned_bits_planner': 12345.5,
        'delivered_bits': 12000.0,
        'energy_min_j': 0.0,
        'energy_mean_j': 2e-6,
        # Commands clipped to the mission window [100, 102.5] s: the last (harvest, from
        # 101.0 s) holds until the window ends, not until the last message at 103.01 s.
        'harvest_time_s': 0.25 + 0.25 + (102.5 - 101.0),
        'backscatter_time_s': 0.5,
        'deviation_max_m': max(offsets),
        'deviation_mean_m': sum(offsets) / len(offsets),
        'deviation_samples': len(offsets),
        'replans': 1,
        'plan_ids': [0, 1],
        'plan_messages': 2,
        'schedule_messages': 3,
        'planned_backscatter_time_s': sum(TAU_B) * SLOT_S,
        'source_xy_m': list(source),
        'destination_xy_m': list(destination),
        'positions_source': 'diagnostics' if with_positions else 'config',
        'message_count': len(msgs),
    }
