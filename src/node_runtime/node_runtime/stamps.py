"""``builtin_interfaces/Time`` stamps to and from numbers, written once for every package of the workspace.

Integer nanoseconds for stamps that are compared or paired (exact: the lockstep protocol and the load-sharing
node's ticks match stamps for equality), seconds (float) for series and figures. A stamp is any object with
``sec`` and ``nanosec`` (``builtin_interfaces/Time``, the ``clock`` field of ``rosgraph_msgs/Clock``).
"""
NS = 1_000_000_000

__all__ = ['NS', 'stamp_ns', 'stamp_s', 'header_ns', 'header_s', 'stamp_msg']


def stamp_ns(stamp) -> int:
    """Nanoseconds of a stamp."""
    return stamp.sec * NS + stamp.nanosec


def stamp_s(stamp) -> float:
    """Seconds of a stamp."""
    return stamp.sec + stamp.nanosec * 1e-9


def header_ns(msg) -> int:
    """Nanoseconds of a stamped message's ``header.stamp``."""
    return stamp_ns(msg.header.stamp)


def header_s(msg) -> float:
    """Seconds of a stamped message's ``header.stamp``."""
    return stamp_s(msg.header.stamp)


def stamp_msg(t_ns: int):
    """``builtin_interfaces/Time`` of ``t_ns`` (>= 0) nanoseconds."""
    from builtin_interfaces.msg import Time

    t_ns = int(t_ns)
    return Time(sec=t_ns // NS, nanosec=t_ns % NS)
