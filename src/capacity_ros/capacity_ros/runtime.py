"""The one `main()` of every node of the suite (Jazzy style, see ros2/examples)."""
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from capacity_ros.params import ParameterError

__all__ = ['run_node']


def run_node(make_node, name, args=None, spin=rclpy.spin, cleanup=None):
    """Init rclpy, build the node, spin it until Ctrl-C, shut down cleanly; exit 2 on a ParameterError.

    Parameters
    ----------
    make_node : callable () -> rclpy.node.Node
    name : str
        Logger name for start-up errors.
    spin : callable (node) -> None
        How to run the node (default ``rclpy.spin``); may raise ParameterError later (e.g. a
        configuration problem found after discovery).
    cleanup : callable (node) -> None, optional
        Called before the node is destroyed (e.g. to close a bag).
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = make_node()
        code = spin(node) or 0
    except ParameterError as err:
        rclpy.logging.get_logger(name).fatal(str(err))
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        if rclpy.ok():
            raise
        # Ctrl-C shut the context down while a callback was publishing: a clean stop.
    finally:
        if node is not None:
            if cleanup is not None:
                cleanup(node)
            node.destroy_node()
        rclpy.try_shutdown()
    if code:
        sys.exit(code)
