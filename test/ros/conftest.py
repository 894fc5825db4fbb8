"""Fixtures of the ROS tests that run rclpy in the test process itself."""
import pytest


@pytest.fixture
def context():
    """An rclpy context of the test's own (initialised, shut down after): nodes of it do not mix with ``ros``'s."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)
