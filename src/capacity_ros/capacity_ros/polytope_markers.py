"""polytope_markers: one arm's residual force polytope, force ellipsoid and vertical capacity for RViz.

Subscribes ``joint_states`` (sensor_msgs/JointState, mapped by joint name) and publishes
``force_polytope`` (visualization_msgs/MarkerArray) at ``rate_hz`` (default 10 Hz), from the latest
sample, only when a new sample arrived since the last tick (at most one MarkerArray per tick; the
markers have no lifetime, so the last ones stay displayed while the arm is idle). Its own node,
off the 40 Hz capacity path. Run one per arm, in the arm's namespace::

    ros2 run capacity_ros polytope_markers --ros-args -r __ns:=/left_arm --params-file config/polytope_markers.yaml

Every marker has ``header.frame_id = base_frame``, ``header.stamp`` = the stamp of the joint state it
was computed from, and is drawn at the TCP: forces are shown as displacements of ``scale`` m/N from
the TCP position (default 0.002 m/N: 100 N is drawn 0.2 m long). Namespaces (id 0 each):

- ``force_polytope`` -- TRIANGLE_LIST: the residual force polytope
  ``{f : tau_min <= J^T f + tau_bias <= tau_max}``, ``tau_bias = g(q)`` with ``include_gravity``
  (capacity_core.force_polytope, paper's vertex search; triangles of capacity_core.polytope_faces,
  qhull, outward wound). ``pose.position`` = TCP position, identity orientation, ``points`` = scaled
  force vertices (``points[i] / scale`` are the forces in N, base-frame axes). At a singular
  configuration it is the polytope's section by range(J) (flat; the true polytope is unbounded).
- ``force_ellipsoid`` -- SPHERE: capacity_core.force_ellipsoid (inscribed in the biased torque box).
  The gravity bias offsets its centre: ``pose.position`` = TCP + scale * centre, ``pose.orientation``
  = its semi-axes (right-handed), ``scale`` = scale * 2 * radii (diameters along those axes), so a
  SPHERE marker represents it exactly and no tessellation is needed.
- ``vertical_capacity`` -- ARROW (two points): from the TCP to TCP + scale * max_force * z, the
  largest upward force (capacity_core.max_force_along, direction +z of the base frame).

A marker that cannot be drawn (polytope empty because gravity alone exceeds the limits, ellipsoid
unbounded at a singularity, capacity unbounded or infeasible) is sent as a DELETE of its namespace/id
in the same MarkerArray, so no stale shape remains on screen.

The arm's model (:mod:`capacity_ros.robot_params`, shared by the per-arm nodes): ``robot_description`` (the
URDF string) > ``urdf_path`` > ``robot_description_topic`` > the built-in ``robot``; with a URDF the arm's
joints are the chain to ``tip_frame`` whose names start with ``joint_prefix``, the others (fingers) locked
at ``locked_position``::

    ros2 run capacity_ros polytope_markers --ros-args -r __ns:=/left_arm \\
        -p robot_description:="$(cat left_fr3.urdf)" -p joint_prefix:=left_fr3_
"""
import dataclasses
import math
import time

import numpy as np
import pinocchio as pin
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Point
from rclpy.qos import QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import Marker, MarkerArray

import capacity_core
from capacity_ros.arm_node import ArmNode, arm_name
from node_runtime.params import ParameterError, declare_parameters, warn_unknown_parameters
from capacity_ros.robot_params import base_frame_of, robot_from_parameters, robot_parameters
from node_runtime.compose import Component
from node_runtime.runtime import run_node
from node_runtime.spin import spin_observer, wake_period_parameter

MARKER_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: stamp_grid's input history: 2.5 s of 40 Hz samples. A marker node may share its thread with the recorder and the
#: other marker nodes (node_runtime.compose), which can hold it for more than 10 samples on a loaded machine (a
#: composed run with 10 lost two periods' samples, their markers missing)
GRID_DEPTH = 100


NS_POLYTOPE = 'force_polytope'
NS_ELLIPSOID = 'force_ellipsoid'
NS_CAPACITY = 'vertical_capacity'
UP = (0.0, 0.0, 1.0)

PARAMETERS = {
    'arm': ('', 'Arm name used in logs and diagnostics; empty: the last token of the node namespace '
                '(/cell_b/left_arm: left_arm)'),
    **robot_parameters(builtin='panda or ur5 (a 3-D task space)',
                       tip='Frame where the force is applied and the markers are drawn'),
    'base_frame': ('', 'frame_id of the markers: the arm base frame (the URDF root link the kinematics is computed '
                       'in); empty: that root link\'s name (Panda: panda_link0)'),
    'rate_hz': (10.0, 'Hz, at most one MarkerArray per tick, only when a new joint state arrived (node clock)'),
    'trigger': ('timer', "timer: at most one MarkerArray per tick of rate_hz on the node clock, from the latest "
                         "sample; stamp_grid: one per 1/rate_hz of the samples' stamps, from the first sample at or "
                         'after each multiple, drawn on arrival (no clock needed: a lockstep simulation runs it off '
                         '/clock, exactly rate_hz of its time)', {'choices': ('timer', 'stamp_grid')}),
    'scale': (0.002, 'm/N, length a force of 1 N is drawn with (0.002: 100 N -> 0.2 m)'),
    'method': ('vertex_search', 'Vertex search of capacity_core: vertex_search (the paper), sasaki or chiacchio'),
    'tau_min': (None, 'Nm, lower joint torque limits in model joint order; unset: minus the URDF effort limits'),
    'tau_max': (None, 'Nm, upper joint torque limits in model joint order; unset: the URDF effort limits'),
    'include_gravity': (True, 'Residual polytope: subtract the gravity torque g(q)'),
    'alpha': (0.4, 'Opacity of the polytope and ellipsoid markers, in [0, 1]'),
    **wake_period_parameter(0.0),
}

POLYTOPE_RGB = (0.1, 0.45, 0.9)
ELLIPSOID_RGB = (0.95, 0.55, 0.1)
CAPACITY_RGB = (0.1, 0.75, 0.2)


@dataclasses.dataclass(frozen=True)
class ArmPolytope:
    """What one tick draws (forces in N, positions in m, base frame)."""

    tcp: np.ndarray                              # (3,) TCP position
    vertices: np.ndarray                         # (k, 3) polytope vertices
    faces: np.ndarray                            # (t, 3) outward-wound triangles into vertices
    ellipsoid: capacity_core.Ellipsoid
    capacity: capacity_core.ForceCapacity        # along +z


def compute_arm_polytope(robot, data, q, include_gravity=True, method='vertex_search'):
    """Polytope, ellipsoid and vertical capacity of ``robot`` at ``q`` (what the node publishes)."""
    J = capacity_core.task_jacobian(robot, data, q)   # also places the frames (forward kinematics)
    pin.updateFramePlacement(robot.model, data, robot.tip_frame_id)
    tcp = data.oMf[robot.tip_frame_id].translation.copy()
    bias = capacity_core.gravity_torque(robot, data, q) if include_gravity else None
    V = capacity_core.force_polytope_vertices(J, robot.tau_min, robot.tau_max, bias, method)
    faces = capacity_core.polytope_faces(V)
    ellipsoid = capacity_core.force_ellipsoid(J, robot.tau_min, robot.tau_max, bias)
    cap = capacity_core.max_force_along(J, UP, robot.tau_min, robot.tau_max, bias)
    return ArmPolytope(tcp, faces.vertices, faces.faces, ellipsoid, cap)


def _quaternion(axes):
    """(x, y, z, w) of the rotation whose columns are ``axes`` (made right-handed)."""
    R = np.array(axes, dtype=float)
    if np.linalg.det(R) < 0:
        R[:, 2] = -R[:, 2]
    quat = pin.Quaternion(R)
    quat.normalize()
    return quat.x, quat.y, quat.z, quat.w


def marker(ns, kind, frame_id, stamp, rgb, alpha):
    """An ADD marker of namespace ``ns`` (id 0), identity orientation."""
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.ns, m.id, m.type, m.action = ns, 0, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.color.r, m.color.g, m.color.b = rgb
    m.color.a = alpha
    return m


def delete_marker(ns, frame_id, stamp):
    """The DELETE of namespace ``ns`` / id 0 (a shape that cannot be drawn must not stay on screen)."""
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.ns, m.id, m.action = ns, 0, Marker.DELETE
    return m


def mesh_marker(ns, frame_id, stamp, origin, points, faces, rgb, alpha):
    """TRIANGLE_LIST at ``origin`` (m): the triangles ``faces`` (t, 3) of ``points`` (k, 3), m relative to it."""
    mesh = marker(ns, Marker.TRIANGLE_LIST, frame_id, stamp, rgb, alpha)
    mesh.pose.position.x, mesh.pose.position.y, mesh.pose.position.z = (float(v) for v in origin)
    mesh.scale.x = mesh.scale.y = mesh.scale.z = 1.0
    mesh.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in points[faces.reshape(-1)]]
    return mesh


def vertical_arrow_marker(ns, frame_id, stamp, origin, length, rgb):
    """ARROW (two points) from ``origin`` up by ``length`` m (+z of the frame)."""
    arrow = marker(ns, Marker.ARROW, frame_id, stamp, rgb, 1.0)
    x, y, z = (float(v) for v in origin)
    arrow.points = [Point(x=x, y=y, z=z), Point(x=x, y=y, z=z + length)]
    arrow.scale.x = 0.01                       # shaft diameter (m)
    arrow.scale.y = 0.025                      # head diameter
    arrow.scale.z = min(0.05, 0.3 * length)    # head length
    return arrow


class PolytopeMarkersNode(ArmNode):
    """Publishes one arm's force polytope, force ellipsoid and vertical capacity as markers."""

    def __init__(self, **kwargs):
        super().__init__('polytope_markers', **kwargs)
        p = declare_parameters(self, PARAMETERS, read_only=True)
        self.arm = arm_name(self, p['arm'])
        self.robot, source = robot_from_parameters(self, p)
        if self.robot.m != 3:
            raise ParameterError(f"parameter '{source}': polytope_markers needs a 3-D task space, "
                                 f"'{self.robot.name}' has {self.robot.m}")
        self.data = self.robot.create_data()
        if not 0.0 < p['rate_hz'] < math.inf:
            raise ParameterError(f"parameter 'rate_hz' must be > 0, got {p['rate_hz']}")
        if not 0.0 < p['scale'] < math.inf:
            raise ParameterError(f"parameter 'scale' must be > 0 (m/N), got {p['scale']}")
        if not 0.0 <= p['alpha'] <= 1.0:
            raise ParameterError(f"parameter 'alpha' must be in [0, 1], got {p['alpha']}")
        if p['method'] not in capacity_core.METHODS:
            raise ParameterError(f"parameter 'method' must be one of {', '.join(capacity_core.METHODS)}, "
                                 f"got '{p['method']}'")
        self.method = p['method']
        self.scale = p['scale']
        self.alpha = p['alpha']
        self.include_gravity = p['include_gravity']
        self.base_frame = base_frame_of(self.robot, p['base_frame'])
        capacity_core.warmup((self.method,))   # numba kernels loaded now, not in the first tick
        from scipy.spatial import ConvexHull  # noqa: F401  (qhull import off the first tick too)

        self.published = 0
        self.last_compute_time = 0.0

        self.marker_pub = self.create_publisher(MarkerArray, 'force_polytope', MARKER_QOS)
        # timer: the tick takes the latest sample (a history of 1); stamp_grid: the first of each period, on arrival
        grid = p['trigger'] == 'stamp_grid'
        self.start_arm('polytope_markers', self.robot, depth=GRID_DEPTH if grid else 1,
                       sample_trigger=self.on_grid_sample if grid else None)
        self.grid_period_ns = int(round(1e9 / p['rate_hz']))
        if not grid:
            self.create_timer(1.0 / p['rate_hz'], self.on_tick)
        self.get_logger().info(
            f"{self.arm}: {self.robot.name} ({source}), joints {', '.join(self.robot.joint_names)}, "
            f"tip '{self.robot.tip_frame}' in '{self.base_frame}', "
            f"{p['rate_hz']:g} Hz, scale {self.scale:g} m/N, gravity {'on' if self.include_gravity else 'off'}")
        warn_unknown_parameters(self)

    # --------------------------------------------------------------------------- callbacks
    def on_grid_sample(self):
        if self.new_grid_period(self.grid_period_ns):
            self.on_tick()

    def on_tick(self):
        if not self.input.take_fresh():   # no new sample since the last tick: the markers stay as they are
            return
        t0 = time.perf_counter()
        try:
            result = compute_arm_polytope(self.robot, self.data, self.input.q, self.include_gravity, self.method)
        except ValueError as err:   # not expected for a finite q; never let it stop the node
            self.status.report(DiagnosticStatus.WARN, f'polytope not computed: {err}')
            return
        self.last_compute_time = time.perf_counter() - t0
        self.marker_pub.publish(self.marker_array(result, self.input.stamp.to_msg()))
        self.published += 1
        if result.vertices.shape[0] == 0:
            self.status.report(DiagnosticStatus.WARN, 'gravity alone exceeds the torque limits: empty polytope')
        else:
            self.status.report(DiagnosticStatus.OK, 'publishing force polytope markers')

    # --------------------------------------------------------------------------- markers
    def marker_array(self, r, stamp):
        """The MarkerArray of one tick: polytope mesh, ellipsoid, vertical capacity arrow."""
        s, frame = self.scale, self.base_frame
        markers = []
        if r.faces.shape[0]:
            markers.append(mesh_marker(NS_POLYTOPE, frame, stamp, r.tcp, r.vertices * s, r.faces,
                                       POLYTOPE_RGB, self.alpha))
        else:
            markers.append(delete_marker(NS_POLYTOPE, frame, stamp))

        e = r.ellipsoid
        if not e.empty and np.all(np.isfinite(e.radii)) and np.all(e.radii > 0):
            ell = marker(NS_ELLIPSOID, Marker.SPHERE, frame, stamp, ELLIPSOID_RGB, self.alpha)
            c = r.tcp + s * e.center
            ell.pose.position.x, ell.pose.position.y, ell.pose.position.z = (float(v) for v in c)
            o = ell.pose.orientation
            o.x, o.y, o.z, o.w = (float(v) for v in _quaternion(e.axes))
            ell.scale.x, ell.scale.y, ell.scale.z = (float(2.0 * s * v) for v in e.radii)
            markers.append(ell)
        else:
            markers.append(delete_marker(NS_ELLIPSOID, frame, stamp))

        cap = r.capacity
        if cap.feasible and math.isfinite(cap.max_force) and cap.max_force > 0.0:
            markers.append(vertical_arrow_marker(NS_CAPACITY, frame, stamp, r.tcp, s * cap.max_force, CAPACITY_RGB))
        else:
            markers.append(delete_marker(NS_CAPACITY, frame, stamp))
        return MarkerArray(markers=markers)

    def diagnostic_values(self):
        return {'published': self.published, 'accepted_samples': self.input.accepted,
                'rejected_samples': self.input.rejected,
                'last_compute_time_s': f'{self.last_compute_time:.2e}'}


COMPONENT = Component(PolytopeMarkersNode)   # composable: node_runtime.compose


def main(args=None):
    run_node(PolytopeMarkersNode, 'polytope_markers', args, spin=spin_observer)


if __name__ == '__main__':
    main()
