"""replay: republishes a recorded bag on its original topics, with its /clock, like `ros2 bag play`.

    ros2 run capacity_bringup replay <bag> [--ros-args -p rate:=2.0 -p loop:=true]

Messages go out in recorded order, paced by their recorded (sim) timestamps scaled by ``rate``
(0: as fast as possible). Subscribers running with ``use_sim_time`` follow the recorded /clock.
Reflex events are republished transient-local, as the simulation publishes them.
Ctrl-C or SIGTERM stops it cleanly (exit 0); a bag that cannot be read: one line, exit 2.
"""
import sys
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosbags.rosbag2 import Reader

from node_runtime.params import ParameterError, declare_parameters, warn_unknown_parameters
from node_runtime.runtime import run_node
from capacity_bringup.bag import TRANSIENT_LOCAL_TOPICS, message_class

PARAMETERS = {
    'rate': (1.0, 'Playback speed relative to the recorded timestamps; 0: as fast as possible'),
    'start_delay': (1.0, 's (wall) to wait before the first message, so subscribers can match'),
    'loop': (False, 'Play the bag again from its start when it ends, until Ctrl-C (its /clock jumps back)'),
}


class Replay(Node):
    """Publishes the raw messages of a bag at their recorded pace."""

    def __init__(self, bag_path, **kwargs):
        super().__init__('replay', **kwargs)
        p = declare_parameters(self, PARAMETERS, read_only=True)
        if p['rate'] < 0.0:
            raise ParameterError(f"parameter 'rate' must be >= 0, got {p['rate']}")
        self.rate, self.start_delay, self.loop = p['rate'], p['start_delay'], p['loop']
        self.count = 0
        self.finished = False
        try:
            self.reader = Reader(bag_path)
            self.reader.open()
        except Exception as err:   # rosbags' own errors: missing or unreadable bag
            raise ParameterError(f'cannot open bag {bag_path}: {err}') from err
        self.publishers_by_id = {}
        for connection in self.reader.connections:
            latched = connection.topic.rsplit('/', 1)[-1] in TRANSIENT_LOCAL_TOPICS
            qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
            self.publishers_by_id[connection.id] = self.create_publisher(
                message_class(connection.msgtype), connection.topic, qos)
        self.get_logger().info(f'replaying {self.reader.message_count} messages on '
                               f'{len(self.publishers_by_id)} topics from {bag_path}')
        warn_unknown_parameters(self)

    def play(self):
        """Publish every message; returns the number published (stops early on shutdown)."""
        self._sleep(self.start_delay)
        self.count = 0       # kept current: a Ctrl-C (KeyboardInterrupt) may end the loop anywhere
        self.finished = False
        while self._play_once() and self.loop and self.context.ok():
            pass
        if self.context.ok():
            self.get_logger().info(f'replayed {self.count} messages')
            self._sleep(0.5)   # let reliable writers deliver the tail before the publishers go away
            self.finished = self.context.ok()
        return self.count

    def _play_once(self):
        """Publish the bag's messages once, at their recorded pace; False if none was published."""
        first_stamp = wall_start = None
        for connection, stamp, data in self.reader.messages():
            if not self.context.ok():
                break
            if first_stamp is None:
                first_stamp, wall_start = stamp, time.monotonic()
            if self.rate > 0.0:
                self._sleep(wall_start + (stamp - first_stamp) * 1e-9 / self.rate - time.monotonic())
            if not self.context.ok():
                break
            self.publishers_by_id[connection.id].publish(data)
            self.count += 1
        return first_stamp is not None

    def _sleep(self, seconds):
        """Sleep in short slices, so that Ctrl-C / SIGTERM (which shut the context down) stop it."""
        deadline = time.monotonic() + seconds
        while self.context.ok():
            left = deadline - time.monotonic()
            if left <= 0.0:
                return
            time.sleep(min(left, 0.05))

    def close(self):
        self.reader.close()
        if not self.finished:       # stopped by Ctrl-C / SIGTERM: the ROS logger may be gone, print it
            print(f'[INFO] [replay]: stopped after {self.count} messages', file=sys.stderr, flush=True)


def main(args=None):
    argv = remove_ros_args(args if args is not None else sys.argv)[1:]
    if len(argv) != 1 or argv[0].startswith('-'):
        print('usage: ros2 run capacity_bringup replay <bag> [--ros-args -p rate:=R]', file=sys.stderr)
        sys.exit(2)
    # Ctrl-C / SIGTERM: a clean stop, exit 0; a bag that cannot be opened: one line, exit 2.
    run_node(lambda: Replay(argv[0]), 'replay', args, spin=lambda node, executor=None: node.play() and 0,
             cleanup=Replay.close)


if __name__ == '__main__':
    main()
