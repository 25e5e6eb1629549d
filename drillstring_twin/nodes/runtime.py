"""Running a node until it is told to stop (the shape every ``main`` here shares)."""

from __future__ import annotations

from collections.abc import Callable

from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node


def spin_until_shutdown(
    executor: Executor, node: Node, done: Callable[[], bool] | None = None
) -> None:
    """Spin ``executor`` until SIGINT, an external shutdown of ``node``'s context, or
    (if given) until ``done()`` holds (checked at least every 0.1 s).

    SIGINT may shut the context down while the executor builds its wait set or takes a
    message; rclpy then raises RCLError (a RuntimeError) instead of
    ExternalShutdownException. That is a normal stop too, unless the context is still up.
    """
    try:
        if done is None:
            executor.spin()
        else:
            while not done():
                executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if node.context.ok():
            raise
