"""The process entry shared by the nodes: init, build the node, spin, shut down cleanly."""
import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.logging import get_logger


def spin_node(make_node, name, threads, args=None):
    """Run ``make_node()`` on a multi-threaded executor until Ctrl-C or shutdown.

    ``threads(node) -> int`` sizes the executor. A node that cannot start because of a bad
    parameter logs one FATAL line naming it and the process exits 1 (no traceback); a Ctrl-C
    during start-up exits 0 with one line; every other exit joins the executor and destroys the
    node before rclpy shuts down.
    """
    rclpy.init(args=args)
    node = executor = None
    try:
        try:
            node = make_node()
        except (ValueError, InvalidParameterTypeException,
                InvalidParameterValueException) as exc:   # bad parameters: say which
            get_logger(name).fatal(f'cannot start: {exc}')
            return 1
        executor = MultiThreadedExecutor(num_threads=threads(node))
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # Ctrl-C while the node or its executor was being built (the preload can take a
        # minute): rclpy's signal handler shut the context down under it; a clean exit
        get_logger(name).info('interrupted while starting; exiting')
    finally:
        if node is not None:
            if executor is not None:
                executor.remove_node(node)
            node.destroy_node()
        if executor is not None:
            executor.shutdown(timeout_sec=5.0)
        rclpy.try_shutdown()
    return 0
