"""The simulator as a user runs it: the console script, and the executable of a colcon
install tree, each in its own process, talked to over DDS and stopped with SIGINT."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import rclpy
from conftest import PACKAGE, ColconBuild
from geometry_msgs.msg import WrenchStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool

from drillstring_twin.nodes.interface import COMMAND_QOS, STATE_QOS

STARTUP_TIMEOUT_S = 120.0  # rclpy import plus loading the compiled kernels, on a busy machine
REPLY_TIMEOUT_S = 30.0  # generous: only a hang may fail these waits, never slowness


def _exercise_simulator(
    executable: Path, params_file: Path, env: dict[str, str], domain_id: int
) -> None:
    """Start ``executable`` with ``params_file`` and a few overrides in namespace /rig; check
    it answers on topics, a parameter change and a service; stop it with SIGINT."""
    assert params_file.is_file()
    process = subprocess.Popen(
        [str(executable), "--ros-args", "--params-file", str(params_file),
         "-p", "real_time_factor:=5.0", "-p", "publish_rate_hz:=50.0", "-r", "__ns:=/rig"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    executor = SingleThreadedExecutor(context=context)
    node = Node("process_probe", namespace="/rig", context=context)
    executor.add_node(node)
    joints: list[JointState] = []
    wrenches: list[WrenchStamped] = []
    node.create_subscription(JointState, "joint_states", joints.append, STATE_QOS)
    node.create_subscription(WrenchStamped, "bit_torque", wrenches.append, STATE_QOS)
    wob = node.create_publisher(Float64, "cmd/wob", COMMAND_QOS)

    def spin_until(condition: object, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not condition():  # type: ignore[operator]
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "timed out"
            executor.spin_once(timeout_sec=0.05)

    try:
        spin_until(lambda: bool(joints) and wob.get_subscription_count() > 0, STARTUP_TIMEOUT_S)
        assert joints[-1].name == ["rotary_table", "pipe_1", "collar", "bit"]
        wob.publish(Float64(data=20000.0))
        spin_until(
            lambda: bool(wrenches) and wrenches[-1].wrench.force.z == 20000.0, REPLY_TIMEOUT_S
        )

        parameters = AsyncParameterClient(node, "/rig/drillstring_simulator")
        assert parameters.wait_for_services(timeout_sec=REPLY_TIMEOUT_S)
        future = parameters.set_parameters([Parameter("n_pipes", value=2)])
        executor.spin_until_future_complete(future, timeout_sec=REPLY_TIMEOUT_S)
        assert future.result().results[0].successful
        spin_until(lambda: len(joints[-1].name) == 5, REPLY_TIMEOUT_S)

        client = node.create_client(SetBool, "/rig/drillstring_simulator/pause")
        assert client.wait_for_service(timeout_sec=REPLY_TIMEOUT_S)
        future = client.call_async(SetBool.Request(data=True))
        executor.spin_until_future_complete(future, timeout_sec=REPLY_TIMEOUT_S)
        assert future.result().success
    finally:
        process.send_signal(signal.SIGINT)
        try:
            _, stderr = process.communicate(timeout=REPLY_TIMEOUT_S)
        finally:
            if process.poll() is None:
                process.kill()
            executor.shutdown()
            node.destroy_node()
            rclpy.shutdown(context=context)
    assert process.returncode == 0, stderr
    assert "Traceback" not in stderr, stderr
    assert "n_pipes 1 -> 2" in stderr  # the change is logged


def test_console_script_runs_and_stops_on_sigint(
    venv_bin: Path, repo_root: Path, ros_domain_id: int
) -> None:
    executable = venv_bin / "simulator"
    assert executable.is_file(), f"no console script {executable}"
    params = repo_root / "config" / "simulator.yaml"
    _exercise_simulator(executable, params, dict(os.environ), ros_domain_id)


def test_colcon_install_tree_runs_the_simulator(
    colcon_build: ColconBuild, ros_domain_id: int
) -> None:
    assert colcon_build.returncode == 0, colcon_build.output
    lib = colcon_build.prefix / "lib" / PACKAGE
    assert (lib / "scenario").is_file()
    env = colcon_build.environment()
    env["NUMBA_CACHE_DIR"] = str(colcon_build.root / "numba-cache")  # kernels at a new path
    params = colcon_build.prefix / "share" / PACKAGE / "config" / "simulator.yaml"
    _exercise_simulator(lib / "simulator", params, env, ros_domain_id)
