"""Shared pytest fixtures: a fresh ROS context + executor per test, torn down cleanly."""
import os
import threading

# Must precede any JAX use in the test process (see ciscvx_core/__init__.py).
os.environ.setdefault('XLA_FLAGS', '--xla_cpu_enable_concurrency_optimized_scheduler=false')
# Keep DDS traffic of test runs on this host and off the domain other processes use.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))

import pytest  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class RosHarness:
    """One rclpy context, a multi-threaded executor spinning in a thread, and the nodes on it.

    Tests create nodes with :meth:`node` (or add their own with :meth:`add`); teardown stops the
    executor, joins the spin thread, destroys every node and shuts the context down, in that
    order, so that no rcl object outlives its context (which aborts the interpreter at exit).
    """

    def __init__(self):
        import rclpy
        from rclpy.executors import MultiThreadedExecutor
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.nodes = []
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._stopping = False
        self._thread.start()

    def _spin(self):
        while not self._stopping and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def node(self, name, **kwargs):
        node = self.rclpy.create_node(name, context=self.context, **kwargs)
        return self.add(node)

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def wait_for(self, predicate, timeout=10.0, period=0.01):
        """Poll ``predicate`` until it is truthy or ``timeout`` s pass; returns its last value."""
        import time
        deadline = time.monotonic() + timeout
        value = predicate()
        while not value and time.monotonic() < deadline:
            time.sleep(period)
            value = predicate()
        return value

    def close(self):
        self._stopping = True
        self._thread.join(timeout=10.0)
        for node in reversed(self.nodes):
            self.executor.remove_node(node)
            close = getattr(node, 'close', None)
            if callable(close):
                close()
            node.destroy_node()
        self.executor.shutdown(timeout_sec=5.0)
        if self.context.ok():
            self.rclpy.shutdown(context=self.context)


@pytest.fixture
def ros():
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()
