"""pair_polytope_markers: the pair's force polytope (Minkowski sum of both arms' residual force polytopes) at the
object.

Subscribes ``<arm>/capacity`` (relative names: in a cell's namespace, its arms) (capacity_msgs/ArmCapacity, from each
arm's capacity_node: the residual
wrench polytope ``wrench_jacobian``, ``residual_min/max`` and ``tcp_pose``) and publishes
``/pair/force_polytope`` (visualization_msgs/MarkerArray) at ``rate_hz`` (default 10 Hz), from each
arm's latest capacity, only when one arrived since the last tick. Its own node, off the 40 Hz
capacity path; it needs no robot model (everything comes in the capacity messages)::

    ros2 run capacity_ros pair_polytope_markers --ros-args -p object_description:=config/object.yaml

What is drawn: arm i's residual force polytope ``P_i = {f : residual_min_i <= J_i^T f <= residual_max_i}``
(J_i the force rows of its wrench Jacobian: the forces its hand can apply on the object, gravity of the
arm already paid for), expressed in **object axes** ``f_obj = base_R_obj_i^T f`` (each arm's view of the
object's orientation: ``base_R_obj_i = base_R_tcp_i obj_R_tcp_i^T``, its TCP pose and its grasp from
``object_description``), and their Minkowski sum ``P_1 ⊕ P_2`` (capacity_core.force_polytope_sum: the
paper's vertex search per arm, then the extreme points of the pairwise sums; faces by qhull). The
markers are in the frame of ``display_arm`` (``header.frame_id`` = its capacity's frame, stamp = its
capacity's stamp), at the object's centre of mass as that arm sees it (``p_tcp - base_R_obj p_grasp``),
forces drawn as displacements of ``scale`` m/N in that base frame's axes. Namespaces (id 0 unless said):

- ``pair_force_polytope`` -- TRIANGLE_LIST: ``points[i] / scale`` rotated by ``base_R_obj^T`` are the
  pair's forces in object axes (N); outward-wound triangles of the sum's hull.
- ``pair_vertical_capacity`` -- ARROW from the object up by ``scale`` times the pair's vertical capacity:
  the largest s with ``s z`` in the sum (z: +z of the display arm's base; :func:`max_force_along_hull`), what
  both hands together can push up through the object, horizontal forces cancelling (squeeze) allowed;
  at least Σ_i max_force_i of the arms' capacities when both see the object alike.
- ``grasp_force_section`` -- TRIANGLE_LIST, id k for the k-th of ``arms``: at hand k's TCP (as the display arm sees
  the object: ``p_obj + base_R_obj p_grasp_k``), the force section of the grasp wrench set of the object
  description (capacity_core.grasp_wrench_set: the forces the grasp transmits with zero hand moment; ``points[i] /
  scale`` rotated by ``base_R_tcp_k^T`` are those forces in TCP axes, N). Constant in the hand frame: its mesh is
  computed once at start-up and only re-posed per draw.

A sum that cannot be drawn (a polytope empty because gravity alone exceeds an arm's limits, no upward
force) is sent as a DELETE of its namespace, so no stale shape stays on screen. A capacity without a
usable polytope or TCP pose is refused (throttled warning, WARN on /diagnostics), the node keeps running.
"""
import dataclasses
import math
import time

import numpy as np
from capacity_msgs.msg import ArmCapacity
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

import capacity_core
from capacity_ros.arm_capacity_msg import force_jacobian, tcp_pose, wrench_polytope_problem
from capacity_ros.diagnostics import StatusReporter
from capacity_ros.arm_node import warn_missed_periods
from capacity_ros.polytope_markers import GRID_DEPTH, delete_marker, mesh_marker, vertical_arrow_marker
from node_runtime.params import ParameterError, declare_parameters, warn_unknown_parameters
from node_runtime.compose import Component
from node_runtime.runtime import run_node
from node_runtime.spin import spin_observer, wake_period_parameter
from node_runtime.stamps import NS, header_ns

# timer: it draws each arm's latest capacity (a history of 1); stamp_grid: every capacity counts, GRID_DEPTH deep
CAPACITY_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
GRID_CAPACITY_QOS = QoSProfile(depth=GRID_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
# capacities kept per arm by stamp (stamp_grid): as many as a wake-up can take of one arm before the other's (its
# history's depth; with 8, a composed run's stall lost the periods whose left capacities were evicted first)
GRID_KEPT = GRID_DEPTH
MARKER_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
TOPIC = 'pair/force_polytope'   # relative: /pair/force_polytope in the root namespace

NS_POLYTOPE = 'pair_force_polytope'
NS_CAPACITY = 'pair_vertical_capacity'
NS_GRASP = 'grasp_force_section'
POLYTOPE_RGB = (0.55, 0.2, 0.8)
CAPACITY_RGB = (0.85, 0.1, 0.45)
GRASP_RGB = (0.1, 0.6, 0.35)

# Every parameter is read-only (read once at start-up).
PARAMETERS = {
    'arms': (['left_arm', 'right_arm'], "The two arms: their capacities come on <arm>/capacity "
                                        "(relative to the node's namespace)"),
    'object_description': ('', 'Path of the object description YAML (config/object.yaml): each arm\'s grasp, '
                               'to see the object\'s frame from its TCP pose'),
    'display_arm': ('', 'Arm whose base frame and view of the object the markers use; empty: the first arm'),
    'rate_hz': (10.0, 'Hz, at most one MarkerArray per tick, only when a capacity arrived (node clock)',
                {'range': (0.01, 1000.0)}),
    'trigger': ('timer', "timer: at most one MarkerArray per tick of rate_hz on the node clock; stamp_grid: one per "
                         "1/rate_hz of the capacities' stamps, drawn when both arms' first capacities of a period "
                         'have arrived with one stamp (no clock needed: a lockstep simulation runs it off /clock)',
                {'choices': ('timer', 'stamp_grid')}),
    'scale': (0.002, 'm/N, length a force of 1 N is drawn with (0.002: 100 N -> 0.2 m)', {'range': (1e-6, 1.0)}),
    'alpha': (0.4, 'Opacity of the polytope mesh', {'range': (0.0, 1.0)}),
    'max_stamp_skew': (0.05, 's, the two capacities summed must be stamped at most this far apart',
                       {'range': (0.0, 60.0)}),
    'method': ('vertex_search', 'Vertex search of capacity_core: vertex_search (the paper), sasaki or chiacchio',
               {'choices': tuple(capacity_core.METHODS)}),
    **wake_period_parameter(0.0),
}


@dataclasses.dataclass(frozen=True)
class ArmForcePolytope:
    """One arm's residual force polytope in object axes, from its ArmCapacity (m, N, Nm)."""

    J_obj: np.ndarray          # (3, n) force Jacobian rows in object axes: P = {f_obj : rmin <= J_obj^T f_obj <= rmax}
    residual_min: np.ndarray   # (n,) Nm
    residual_max: np.ndarray   # (n,) Nm
    base_R_obj: np.ndarray     # (3, 3) the object's axes in the arm's base frame (the arm's view)
    object_position: np.ndarray  # (3,) the object's centre of mass in the arm's base frame (the arm's view)


def arm_force_polytope(msg, grasp):
    """:class:`ArmForcePolytope` of an ArmCapacity and the arm's grasp (capacity_core.Grasp); ValueError
    naming what is unusable."""
    problem = wrench_polytope_problem(msg)
    if problem:
        raise ValueError(problem)
    p_tcp, base_R_tcp = tcp_pose(msg)
    base_R_obj = base_R_tcp @ grasp.rotation.T
    J = force_jacobian(msg)
    return ArmForcePolytope(J_obj=base_R_obj.T @ J, residual_min=np.asarray(msg.residual_min, dtype=float),
                            residual_max=np.asarray(msg.residual_max, dtype=float), base_R_obj=base_R_obj,
                            object_position=p_tcp - base_R_obj @ grasp.position)


def pair_force_polytope(a, b, method='vertex_search'):
    """capacity_core.PolytopeFaces of ``P_a ⊕ P_b`` in object axes (N): vertices, outward-wound triangles and
    H-representation; empty if either polytope is (residual_min > residual_max: gravity alone exceeds a limit)."""
    if np.any(a.residual_min > a.residual_max) or np.any(b.residual_min > b.residual_max):
        return capacity_core.polytope_faces(np.zeros((0, 3)))
    V = capacity_core.force_polytope_sum(a.J_obj, a.residual_min, a.residual_max,
                                         b.J_obj, b.residual_min, b.residual_max, method=method)
    return capacity_core.polytope_faces(V)


def max_force_along_hull(hull, direction, tol=1e-12):
    """The largest s (N) with ``s * direction`` in the polytope ``hull.normals @ x <= hull.offsets``
    (capacity_core.PolytopeFaces); -inf if no s >= 0 is in it (or it is not full-dimensional)."""
    if hull.normals.shape[0] == 0:
        return -math.inf
    nd = hull.normals @ np.asarray(direction, dtype=float)
    if np.any((np.abs(nd) <= tol) & (hull.offsets < 0.0)):
        return -math.inf                          # the line misses the polytope
    up, down = nd > tol, nd < -tol
    s_hi = float(np.min(hull.offsets[up] / nd[up])) if up.any() else math.inf
    s_lo = float(np.max(hull.offsets[down] / nd[down])) if down.any() else -math.inf
    return s_hi if s_hi >= max(s_lo, 0.0) else -math.inf


class PairPolytopeMarkersNode(Node):
    """Publishes the pair's Minkowski-sum force polytope at the object."""

    def __init__(self, **kwargs):
        super().__init__('pair_polytope_markers', **kwargs)
        p = declare_parameters(self, PARAMETERS, read_only=True)
        self.arms = list(p['arms'])
        if len(self.arms) != 2 or len(set(self.arms)) != 2 or not all(self.arms):
            raise ParameterError(f"parameter 'arms' must name two different arms, got {self.arms}")
        self.display_arm = p['display_arm'] or self.arms[0]
        if self.display_arm not in self.arms:
            raise ParameterError(f"parameter 'display_arm' must be one of {self.arms}, got '{self.display_arm}'")
        if not p['object_description']:
            raise ParameterError("parameter 'object_description' is required (e.g. config/object.yaml: the grasps)")
        try:
            desc = capacity_core.load_object_description(p['object_description'])
        except ValueError as err:   # ObjectDescriptionError: missing, malformed
            raise ParameterError(f"parameter 'object_description': {err}") from err
        missing = [arm for arm in self.arms if arm not in desc.grasps]
        if missing:
            raise ParameterError(f"parameter 'object_description': no grasp for arms {missing} in "
                                 f"'{p['object_description']}' (it has {sorted(desc.grasps)})")
        self.grasps = {arm: desc.grasps[arm] for arm in self.arms}
        # the grasp wrench set's force section (TCP frame): constant, so meshed once here
        self.grasp_section = capacity_core.polytope_faces(capacity_core.grasp_wrench_set(desc.grasp).force_section())
        self.scale, self.alpha, self.method = p['scale'], p['alpha'], p['method']
        self.max_skew = p['max_stamp_skew']
        capacity_core.warmup((self.method,))   # numba kernels loaded now, not in the first tick
        from scipy.spatial import ConvexHull  # noqa: F401  (qhull import off the first tick too)

        self.latest = {arm: None for arm in self.arms}    # arm -> (ArmCapacity, ArmForcePolytope)
        self.fresh = False
        self.rejected = self.published = 0
        self.last_compute_time = 0.0
        self.status = StatusReporter(self, 'pair_polytope_markers', hardware_id='+'.join(self.arms))
        self.marker_pub = self.create_publisher(MarkerArray, TOPIC, MARKER_QOS)
        self.on_grid = p['trigger'] == 'stamp_grid'
        for arm in self.arms:
            self.create_subscription(ArmCapacity, f'{arm}/capacity', lambda msg, arm=arm: self.on_capacity(arm, msg),
                                     GRID_CAPACITY_QOS if self.on_grid else CAPACITY_QOS)
        self.grid_period_ns, self.grid_index = int(round(1e9 / p['rate_hz'])), None
        self.by_stamp = {arm: {} for arm in self.arms}     # stamp_grid: each arm's recent capacities by stamp
        if not self.on_grid:
            self.create_timer(1.0 / p['rate_hz'], self.on_tick)
        self.get_logger().info(
            f"{' + '.join(self.arms)} -> {self.marker_pub.topic_name} at the object ('{desc.name}'), "
            f"drawn in {self.display_arm}'s base frame, {p['rate_hz']:g} Hz, scale {self.scale:g} m/N")
        warn_unknown_parameters(self)

    # --------------------------------------------------------------------------- callbacks
    def on_capacity(self, arm, msg):
        try:
            if msg.arm and msg.arm != arm:
                raise ValueError(f"it is arm '{msg.arm}'")
            polytope = arm_force_polytope(msg, self.grasps[arm])
        except ValueError as err:
            self.rejected += 1
            text = f"rejected capacity on {self.resolve_topic_name(f'{arm}/capacity')}: {err}"
            self.get_logger().warning(text, throttle_duration_sec=1.0)
            self.status.report(DiagnosticStatus.WARN, text, force=True)
            return
        self.latest[arm] = (msg, polytope)
        self.fresh = True
        if self.on_grid:
            self.on_grid_capacity(arm, msg, polytope)

    def on_grid_capacity(self, arm, msg, polytope):
        """stamp_grid: draw the first pair of a period of the stamps, once both arms' capacities of one stamp are in
        (each arm's last few kept by stamp: taken arm by arm, one arm's next capacity may come before the other's)."""
        stamp = header_ns(msg)
        recent = self.by_stamp[arm]
        recent[stamp] = (msg, polytope)
        while len(recent) > GRID_KEPT:
            del recent[min(recent)]
        index = stamp // self.grid_period_ns
        if index != self.grid_index and all(stamp in self.by_stamp[a] for a in self.arms):
            warn_missed_periods(self, self.grid_index, index)
            self.grid_index = index
            self.latest = {a: self.by_stamp[a][stamp] for a in self.arms}
            self.on_tick()

    def on_tick(self):
        if not self.fresh:
            return
        if any(v is None for v in self.latest.values()):
            waiting = [arm for arm, v in self.latest.items() if v is None]
            self.status.report(DiagnosticStatus.WARN, f'waiting for the capacity of {", ".join(waiting)}')
            return
        self.fresh = False
        (msg_a, a), (msg_b, b) = (self.latest[arm] for arm in self.arms)
        skew = abs(header_ns(msg_a) - header_ns(msg_b)) / NS
        if skew > self.max_skew:
            self.status.report(DiagnosticStatus.WARN, f'capacities stamped {skew:.3f} s apart (> max_stamp_skew '
                               f'{self.max_skew:g} s): not summed')
            return
        t0 = time.perf_counter()
        try:
            hull = pair_force_polytope(a, b, self.method)
        except ValueError as err:   # not expected for finite inputs; never let it stop the node
            self.status.report(DiagnosticStatus.WARN, f'pair polytope not computed: {err}')
            return
        msg_d, d = self.latest[self.display_arm]
        self.marker_pub.publish(self.marker_array(hull, d, msg_d.header.frame_id, msg_d.header.stamp))
        self.last_compute_time = time.perf_counter() - t0
        self.published += 1
        if hull.faces.shape[0]:
            self.status.report(DiagnosticStatus.OK, 'publishing the pair force polytope')
        else:
            self.status.report(DiagnosticStatus.WARN, 'empty pair polytope (gravity alone exceeds an arm\'s limits)')

    def marker_array(self, hull, view, frame_id, stamp):
        """Mesh and vertical-capacity arrow of the sum (object axes), in ``view``'s base frame at its object
        position, and the grasp sections at the hands."""
        markers = []
        if hull.faces.shape[0]:
            V = hull.vertices @ view.base_R_obj.T          # rows: forces in the display arm's base axes
            markers.append(mesh_marker(NS_POLYTOPE, frame_id, stamp, view.object_position, V * self.scale,
                                       hull.faces, POLYTOPE_RGB, self.alpha))
        else:
            markers.append(delete_marker(NS_POLYTOPE, frame_id, stamp))
        f_up = max_force_along_hull(hull, view.base_R_obj.T @ np.array([0.0, 0.0, 1.0]))
        if f_up > 0.0:
            markers.append(vertical_arrow_marker(NS_CAPACITY, frame_id, stamp, view.object_position,
                                                 self.scale * f_up, CAPACITY_RGB))
        else:
            markers.append(delete_marker(NS_CAPACITY, frame_id, stamp))
        markers.extend(self.grasp_markers(view, frame_id, stamp))
        return MarkerArray(markers=markers)

    def grasp_markers(self, view, frame_id, stamp):
        """The grasp wrench set's force section at each hand (id k: the k-th arm), posed by ``view``."""
        section, out = self.grasp_section, []
        for k, arm in enumerate(self.arms):
            grasp = self.grasps[arm]
            base_R_tcp = view.base_R_obj @ grasp.rotation
            mesh = mesh_marker(NS_GRASP, frame_id, stamp, view.object_position + view.base_R_obj @ grasp.position,
                               section.vertices @ base_R_tcp.T * self.scale, section.faces, GRASP_RGB, self.alpha)
            mesh.id = k
            out.append(mesh)
        return out

    def diagnostic_values(self):
        return {'published': self.published, 'rejected_capacities': self.rejected,
                'last_compute_time_s': f'{self.last_compute_time:.2e}'}


COMPONENT = Component(PairPolytopeMarkersNode)   # composable: node_runtime.compose


def main(args=None):
    run_node(PairPolytopeMarkersNode, 'pair_polytope_markers', args, spin=spin_observer)


if __name__ == '__main__':
    main()
