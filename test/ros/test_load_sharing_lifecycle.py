"""load_sharing_node's lifecycle, through its lifecycle services as a lifecycle manager (or `ros2 lifecycle`)
drives it: what exists and what is published in each state, and that deactivating sends the arms nothing new."""
import pytest

from rosutil import diagnostics_matching, start_load_sharing_node
from test_load_sharing_node import ARMS, capacity

pytestmark = pytest.mark.slow
NODE = '/load_sharing_node'


class Lifecycle:
    """Calls the node's lifecycle services from the test's probe node."""

    def __init__(self, ros, node=NODE):
        from lifecycle_msgs.srv import ChangeState, GetState

        self.ros = ros
        self.get = ros.node.create_client(GetState, f'{node}/get_state')
        self.change = ros.node.create_client(ChangeState, f'{node}/change_state')
        for client in (self.get, self.change):
            assert ros.spin_until(client.service_is_ready, 15.0), f'no {client.srv_name} service'

    def _call(self, client, request, resend_every=None):
        """The response to ``request`` (10 s); ``resend_every`` s: asked again meanwhile (an idempotent request:
        a service ready for its client may not yet have matched the client's response reader, and then drops
        the answer - seen once in a loaded suite run)."""
        import time

        deadline = time.monotonic() + 10.0
        while True:
            future = client.call_async(request)
            wait = deadline - time.monotonic() if resend_every is None else min(resend_every,
                                                                                deadline - time.monotonic())
            if self.ros.spin_until(future.done, max(wait, 0.0)):
                return future.result()
            client.remove_pending_request(future)
            assert time.monotonic() < deadline, f'{client.srv_name}: no answer'

    def state(self):
        from lifecycle_msgs.srv import GetState

        return self._call(self.get, GetState.Request(), resend_every=2.0).current_state.label

    def set(self, label):
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        ids = {'configure': Transition.TRANSITION_CONFIGURE, 'activate': Transition.TRANSITION_ACTIVATE,
               'deactivate': Transition.TRANSITION_DEACTIVATE, 'cleanup': Transition.TRANSITION_CLEANUP}
        return self._call(self.change, ChangeState.Request(transition=Transition(id=ids[label]))).success


def test_a_manually_driven_node_splits_only_while_active(ros, processes):
    from capacity_msgs.msg import ArmCapacity, LoadShare
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped

    start_load_sharing_node(processes, '-p', 'autostart:=false')
    life = Lifecycle(ros)
    shares = ros.collect(LoadShare, '/load_share')
    setpoints = ros.collect(WrenchStamped, '/left_arm/force_setpoint')
    diagnostics = ros.collect(DiagnosticArray, '/diagnostics')
    pubs = {arm: ros.node.create_publisher(ArmCapacity, f'/{arm}/capacity', 10) for arm in ARMS}
    forces = {'left_arm': 50.0, 'right_arm': 100.0}

    def publish_pair():
        stamp = ros.node.get_clock().now()
        for arm in ARMS:
            pubs[arm].publish(capacity(ros.node, arm, forces[arm], stamp))

    ros.node.create_timer(0.025, publish_pair)       # a 40 Hz capacity stream in every state
    capacity_topics = [f'/{arm}/capacity' for arm in ARMS]

    assert life.state() == 'unconfigured'
    # unconfigured: no capacity subscription, no setpoint publisher
    ros.spin_for(0.5)
    assert [ros.node.count_subscribers(t) for t in capacity_topics] == [0, 0]
    assert ros.node.count_publishers('/left_arm/force_setpoint') == 0 and shares == []

    assert life.set('configure') and life.state() == 'inactive'
    assert ros.spin_until(lambda: all(ros.node.count_subscribers(t) == 1 for t in capacity_topics), 10.0)
    assert ros.spin_until(lambda: ros.node.count_publishers('/load_share') == 1, 10.0)
    ros.spin_for(0.5)
    assert shares == [] and setpoints == []          # inactive: capacities dropped, nothing split

    assert life.set('activate') and life.state() == 'active'
    assert ros.spin_until(lambda: len(shares) >= 5, 10.0), processes.dump()
    assert shares[-1].shares == pytest.approx([1.0 / 3.0, 2.0 / 3.0], abs=1e-12) and not shares[-1].stale
    assert setpoints and setpoints[-1].wrench.force.z == pytest.approx(12.0 * 9.81 / 3.0, abs=1e-9)

    assert life.set('deactivate') and life.state() == 'inactive'
    ros.spin_for(0.3)                                 # what was in flight arrives
    n_shares, n_setpoints = len(shares), len(setpoints)
    forces['left_arm'] = 150.0                        # the capacities change: an active node would re-split
    ros.spin_for(1.0)
    assert (len(shares), len(setpoints)) == (n_shares, n_setpoints), 'an inactive node published'
    assert ros.spin_until(lambda: diagnostics_matching(diagnostics, 'inactive: not splitting; the arms hold the '
                                                                    'last split'), 5.0)

    assert life.set('activate')
    assert ros.spin_until(lambda: len(shares) > n_shares and shares[-1].capacities[0] == 150.0, 10.0)
    assert shares[-1].shares == pytest.approx([0.6, 0.4], abs=1e-12)

    assert life.set('deactivate') and life.set('cleanup') and life.state() == 'unconfigured'
    assert ros.spin_until(lambda: all(ros.node.count_subscribers(t) == 0 for t in capacity_topics), 10.0)
    assert ros.spin_until(lambda: ros.node.count_publishers('/load_share') == 0, 10.0)
    assert not life.set('activate')                   # not a transition of unconfigured
    assert life.state() == 'unconfigured'


def test_autostart_is_active_at_once(ros, processes):
    start_load_sharing_node(processes)              # the params file's (and the node's) default: autostart
    assert Lifecycle(ros).state() == 'active'


def test_a_failing_transition_callback_is_logged_not_swallowed():
    """rclpy turns an exception in on_configure into a silent ERROR; logged_transition says what it was."""
    from node_runtime.lifecycle import logged_transition
    from rclpy.lifecycle import TransitionCallbackReturn

    lines = []

    class Logger:
        def error(self, text):
            lines.append(text)

    class Node:
        def get_logger(self):
            return Logger()

        @logged_transition
        def on_configure(self, state):
            raise ValueError('no such grasp')

        @logged_transition
        def on_activate(self, state):
            return TransitionCallbackReturn.SUCCESS

    assert Node().on_activate(None) == TransitionCallbackReturn.SUCCESS and lines == []
    assert Node().on_configure(None) == TransitionCallbackReturn.ERROR
    assert len(lines) == 1 and 'on_configure failed' in lines[0] and 'ValueError: no such grasp' in lines[0]
