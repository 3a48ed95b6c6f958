"""The planner's ``markers``: valid for RViz and Foxglove, and true to the plan.

The markers of a planned mission (the core planner's plan, a hover and a final hover) are
checked for what RViz refuses or draws wrong: one frame, unique (ns, id), known types and
actions, colours in [0, 1], finite points, LINE_LIST with whole segments, a text on every
text marker.  Their content is checked against the plan: the split of every segment at
1 - tau_n, the hover times, the UB at the pose.  Every marker is also serialized with the
Jazzy definition of visualization_msgs/Marker (rosbags), so a field of the wrong type or
range fails here even where visualization_msgs is not installed; with it installed, the
rclpy MarkerArray is checked too.
"""

import math

import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores

from uavbc_ros.core.config import load_config
from uavbc_ros.core.planning.planner import plan_mission
from uavbc_ros.nodes import markers as mk

VALID_TYPES = {mk.ARROW, mk.CUBE, mk.SPHERE, mk.CYLINDER, mk.LINE_STRIP, mk.LINE_LIST,
               mk.TEXT_VIEW_FACING}


@pytest.fixture(scope='module')
def mission():
    """Plan a real mission with the core planner (N = 20); add a pose of the UB."""
    cfg = load_config(overrides={'scenario.duration_s': 10.0, 'scenario.slot_s': 0.5,
                                 'solver.max_iterations': 2,
                                 'solver.initial_trajectory': 'straight'})
    result = plan_mission(cfg)
    sc = cfg.scenario
    specs = mk.plan_markers(result.q_xy_m, result.tau, sc.slot_s, sc.altitude_m,
                            sc.source_xy_m, sc.destination_xy_m, plan_id=3,
                            stamp_ns=1_700_000_000_000_000_001, ub_xyz_m=(1.0, 9.5, 10.0),
                            ub_stamp_ns=1_700_000_000_500_000_000)
    return cfg, result, specs


def check_valid(specs):
    """Check what RViz needs of a MarkerArray (to_marker_array gives the one frame)."""
    keys = [(m.ns, m.id) for m in specs]
    assert len(keys) == len(set(keys)), 'duplicate (ns, id)'
    assert specs[0].action == mk.DELETEALL
    for m in specs[1:]:
        assert m.action == mk.ADD, m
        assert m.type in VALID_TYPES, m
        assert m.ns and m.id >= 0, m
        assert len(m.rgba) == 4 and all(0.0 <= c <= 1.0 for c in m.rgba), m
        assert m.rgba[3] > 0.0, m
        assert all(math.isfinite(v) for v in m.position_m + m.scale_m), m
        for p in m.points_m:
            assert len(p) == 3 and all(math.isfinite(v) for v in p), m
        if m.type == mk.LINE_LIST:
            assert m.points_m and len(m.points_m) % 2 == 0 and m.scale_m[0] > 0.0, m
        elif m.type == mk.TEXT_VIEW_FACING:
            assert m.text and m.scale_m[2] > 0.0, m
        else:
            assert min(m.scale_m) > 0.0, m


def test_markers_of_a_planned_mission_are_valid(mission):
    _cfg, _result, specs = mission
    check_valid(specs)
    names = {m.ns for m in specs}
    assert names == {'', 'source', 'destination', 'q_I', 'q_F', 'plan', 'hover',
                     'hover_text', 'labels', 'ub'}


def test_markers_show_the_scene_of_the_plan(mission):
    cfg, result, specs = mission
    sc = cfg.scenario
    by_key = {(m.ns, m.id): m for m in specs}
    assert by_key[('source', 0)].position_m[:2] == tuple(sc.source_xy_m)
    assert by_key[('destination', 0)].position_m[:2] == tuple(sc.destination_xy_m)
    np.testing.assert_allclose(by_key[('q_I', 0)].position_m,
                               [*result.q_xy_m[0], sc.altitude_m])
    np.testing.assert_allclose(by_key[('q_F', 0)].position_m,
                               [*result.q_xy_m[-1], sc.altitude_m])
    assert by_key[('ub', 0)].position_m == (1.0, 9.5, 10.0)
    assert by_key[('ub', 0)].stamp_ns == 1_700_000_000_500_000_000
    assert by_key[('labels', 3)].text == 'q_F (plan 3)'
    # the plan, split at 1 - tau_n: harvest and backscatter lengths are the split's
    q, tau = result.q_xy_m, np.clip(result.tau, 0.0, 1.0)
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    moving = seg >= mk.HOVER_TOL_M

    def length(marker_id):
        m = by_key.get(('plan', marker_id))
        if m is None:
            return 0.0
        pts = np.asarray(m.points_m)
        assert np.allclose(pts[:, 2], sc.altitude_m)
        return float(np.sum(np.linalg.norm(pts[1::2] - pts[0::2], axis=1)))
    assert length(0) == pytest.approx(float(np.sum(((1 - tau[:-1]) * seg)[moving])), rel=1e-9)
    assert length(1) == pytest.approx(float(np.sum((tau[:-1] * seg)[moving])), rel=1e-9)
    assert by_key[('plan', 0)].rgba == mk.HARVEST_RGBA
    assert by_key[('plan', 1)].rgba == mk.BACKSCATTER_RGBA
    # every slot without motion (and the final slot N) is in one hover spot's time
    texts = [m.text for m in specs if m.ns == 'hover_text']
    total = sum(float(t.split()[1]) for t in texts)
    assert total == pytest.approx((int(np.sum(~moving)) + 1) * sc.slot_s, rel=1e-2)


def test_split_and_hover_on_a_hand_made_plan():
    q = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 0.0], [4.0, 0.0], [8.0, 0.0], [8.0, 0.0]])
    tau = np.array([0.25, 1.0, 0.0, 0.5, 0.0, 0.3])
    harvest, backscatter = mk.split_segments(q, tau, 10.0)
    assert harvest == [((0.0, 0.0, 10.0), (3.0, 0.0, 10.0)),
                       ((4.0, 0.0, 10.0), (6.0, 0.0, 10.0))]
    assert backscatter == [((3.0, 0.0, 10.0), (4.0, 0.0, 10.0)),
                           ((6.0, 0.0, 10.0), (8.0, 0.0, 10.0))]
    spots = mk.hover_spots(q, 0.5)
    assert [(tuple(xy), t) for xy, t in spots] == [((4.0, 0.0), 1.0), ((8.0, 0.0), 1.0)]
    specs = mk.plan_markers(q, tau, 0.5, 10.0, (5.0, 0.0), (15.0, 0.0), plan_id=0)
    check_valid(specs)
    assert [m.text for m in specs if m.ns == 'hover_text'] == ['hover 1 s', 'hover 1 s']
    assert not any(m.ns == 'ub' for m in specs)       # no pose yet
    # all-harvest plan: no backscatter segments, and no empty LINE_LIST
    specs = mk.plan_markers(q, np.zeros(6), 0.5, 10.0, (5.0, 0.0), (15.0, 0.0), plan_id=0)
    check_valid(specs)
    assert [(m.ns, m.id) for m in specs if m.ns == 'plan'] == [('plan', 0)]


def test_markers_fit_the_jazzy_marker_definition(mission):
    """Serialize every marker as visualization_msgs/msg/Marker with rosbags (Jazzy)."""
    _cfg, _result, specs = mission
    ts = get_typestore(Stores.ROS2_JAZZY)
    t = ts.types
    Marker, MarkerArray = t['visualization_msgs/msg/Marker'], t[
        'visualization_msgs/msg/MarkerArray']
    Header, Time, Duration = (t['std_msgs/msg/Header'], t['builtin_interfaces/msg/Time'],
                              t['builtin_interfaces/msg/Duration'])
    Point, Vector3 = t['geometry_msgs/msg/Point'], t['geometry_msgs/msg/Vector3']
    Pose, Quaternion = t['geometry_msgs/msg/Pose'], t['geometry_msgs/msg/Quaternion']
    Color = t['std_msgs/msg/ColorRGBA']
    MeshFile = t['visualization_msgs/msg/MeshFile']
    markers = []
    for m in specs:
        markers.append(Marker(
            header=Header(stamp=Time(sec=m.stamp_ns // 10**9, nanosec=m.stamp_ns % 10**9),
                          frame_id='map'),
            ns=m.ns, id=m.id, type=m.type, action=m.action,
            pose=Pose(position=Point(x=m.position_m[0], y=m.position_m[1], z=m.position_m[2]),
                      orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
            scale=Vector3(x=m.scale_m[0], y=m.scale_m[1], z=m.scale_m[2]),
            color=Color(r=m.rgba[0], g=m.rgba[1], b=m.rgba[2], a=m.rgba[3]),
            lifetime=Duration(sec=0, nanosec=0), frame_locked=False,
            points=[Point(x=x, y=y, z=z) for x, y, z in m.points_m], colors=[],
            texture_resource='', texture=t['sensor_msgs/msg/CompressedImage'](
                header=Header(stamp=Time(sec=0, nanosec=0), frame_id=''), format='',
                data=np.zeros(0, dtype=np.uint8)),
            uv_coordinates=[], text=m.text, mesh_resource='',
            mesh_file=MeshFile(filename='', data=np.zeros(0, dtype=np.uint8)),
            mesh_use_embedded_materials=False))
    raw = ts.serialize_cdr(MarkerArray(markers=markers), 'visualization_msgs/msg/MarkerArray')
    back = ts.deserialize_cdr(raw, 'visualization_msgs/msg/MarkerArray')
    assert [(b.ns, b.id, b.type, b.text) for b in back.markers] == [
        (m.ns, m.id, m.type, m.text) for m in specs]


@pytest.mark.ros
def test_rclpy_marker_array(mission):
    """With visualization_msgs installed: the MarkerArray the planner publishes."""
    pytest.importorskip('visualization_msgs.msg')
    _cfg, _result, specs = mission
    array = mk.to_marker_array(specs, 'map')
    assert len(array.markers) == len(specs)
    for marker, spec in zip(array.markers, specs):
        assert marker.header.frame_id == 'map'
        assert (marker.ns, marker.id, marker.type, marker.action) == (
            spec.ns, spec.id, spec.type, spec.action)
        assert 0.0 <= marker.color.r <= 1.0 and 0.0 <= marker.color.a <= 1.0
        assert len(marker.points) == len(spec.points_m)
    assert array.markers[1].header.stamp.nanosec == 1


def _panel_ids(node):
    if isinstance(node, str):
        return [node]
    return _panel_ids(node['first']) + _panel_ids(node['second'])


def test_rviz_and_foxglove_layouts_show_the_markers():
    """config/uavbc.rviz and config/foxglove_layout.json: the contract's topics and frame."""
    import json
    from pathlib import Path

    import yaml

    from uavbc_ros.analysis.topics import MISSION_TOPIC_SPECS
    config = Path(__file__).resolve().parents[1] / 'config'
    rviz = yaml.safe_load((config / 'uavbc.rviz').read_text())
    manager = rviz['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'map'
    displays = {d['Class']: d for d in manager['Displays']}
    markers = displays['rviz_default_plugins/MarkerArray']
    assert markers['Topic']['Value'] == '/markers'
    assert markers['Topic']['Durability Policy'] == 'Transient Local'   # latched
    assert set(markers['Namespaces']) == {
        'source', 'destination', 'q_I', 'q_F', 'plan', 'hover', 'hover_text', 'labels', 'ub'}
    assert displays['rviz_default_plugins/Pose']['Topic']['Reliability Policy'] == \
        'Best Effort'   # pose is published with the sensor-data QoS
    layout = json.loads((config / 'foxglove_layout.json').read_text())
    panels = layout['configById']
    assert sorted(_panel_ids(layout['layout'])) == sorted(panels)
    three_d = panels['3D!uavbc']
    assert three_d['followTf'] == 'map' and three_d['topics']['/markers']['visible']
    used = set(three_d['topics'])
    for key, panel in panels.items():
        for path in panel.get('paths', []):
            used.add(path['value'].rsplit('.', 1)[0])
        for field in ('topicPath', 'topicToRender'):
            if field in panel:
                used.add(panel[field])
    known = {'/' + name for name in MISSION_TOPIC_SPECS} | {'/markers'}
    assert used <= known, used - known
