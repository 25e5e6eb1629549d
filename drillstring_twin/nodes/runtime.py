"""Running a node until it is told to stop (the shape every ``main`` here shares)."""

from __future__ import annotations

from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node


def spin_until_shutdown(executor: Executor, node: Node) -> None:
    """Spin ``executor`` until SIGINT or an external shutdown of ``node``'s context.

    SIGINT may shut the context down while the executor builds its wait set or takes a
    message; rclpy then raises RCLError (a RuntimeError) instead of
    ExternalShutdownException. That is a normal stop too, unless the context is still up.
    """
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if node.context.ok():
            raise
