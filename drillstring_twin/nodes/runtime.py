"""Running a node until it is told to stop (the shape every ``main`` here shares)."""

from __future__ import annotations

import gc
import sys
from collections.abc import Callable

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import try_shutdown

from drillstring_twin.model import ParameterError

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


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


def run_node(name: str, args: list[str] | None, create: Callable[[], Node]) -> int:
    """A console script's life: ``rclpy.init``, ``create()`` the node, spin it until
    SIGINT, then its ``report()`` (if it has one), destroy it and shut down.

    Exit codes: 0 on a clean exit; 2 for arguments rclpy cannot parse or parameters the
    node refuses (ParameterError, or rclpy's type and range errors: one message, no
    traceback); 130 when interrupted during start-up."""
    try:
        rclpy.init(args=args)
    except RuntimeError as error:  # rclpy's RCLError: the ROS arguments do not parse
        print(f"{name}: invalid arguments: {error}\n(every -p NAME:=VALUE needs a value; see "
              "--ros-args --help)", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        node = create()
    except (ParameterError, InvalidParameterValueException,
            InvalidParameterTypeException) as error:
        print(f"{name}: invalid parameters: {error}", file=sys.stderr)
        try_shutdown()
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        try_shutdown()
        return EXIT_INTERRUPTED
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    gc.freeze()  # what start-up made lives on: later collections need not scan it
    try:
        spin_until_shutdown(executor, node)
    finally:
        report = getattr(node, "report", None)
        if callable(report):
            report()
        node.destroy_node()
        try_shutdown()
    return 0
