"""Signal handling for entry points that are not nodes (no rclpy import: command-line tools load fast)."""
import signal

__all__ = ['interrupt_on_sigterm']


def interrupt_on_sigterm():
    """Make SIGTERM raise KeyboardInterrupt like SIGINT does (for entry points without rclpy's
    signal handlers), so one ``except KeyboardInterrupt`` stops cleanly on either."""
    def _raise(signum, frame):
        raise KeyboardInterrupt(signal.Signals(signum).name)

    signal.signal(signal.SIGTERM, _raise)
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:   # started in the background by a shell
        signal.signal(signal.SIGINT, signal.default_int_handler)
