"""The simulator node in-process: each test owns an rclpy Context and talks over DDS.

The node is stepped deterministically with ``step_once``, or by its paced loop under a
controlled wall clock (:class:`ManualClock`), and compared with the model layer driven the
same way. Nothing here depends on how fast the machine is: waits are for conditions, with
generous timeouts; rates and latencies are measured by ``bench/``.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import fields
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import RosHarness
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool, Trigger
from test_simulator_pacing import ManualClock

from drillstring_twin.model import (
    DrillString,
    HybridState,
    Mode,
    ModelParameters,
    OperatingPoint,
    SIScale,
    Stepper,
    change_pipe_count,
    classify,
    stable_rotation,
)
from drillstring_twin.nodes.interface import (
    CLOCK_QOS,
    COMMAND_QOS,
    DIAGNOSTICS_QOS,
    MODEL_STATUS_NAME,
    STATE_QOS,
)
from drillstring_twin.nodes.simulator import SimulatorNode
from drillstring_twin.nodes.simulator_inbox import QUEUE_LIMIT
from drillstring_twin.nodes.simulator_pacing import PAUSED_POLL_S, PacedLoop

SCALE = SIScale()
UPS = 129.42
TORQUE_NM = SCALE.torque_to_si(UPS)

REGIME_PROBE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""The probe keeps every regime change it receives (the node's latched depth is 1)."""


class Harness(RosHarness):
    """A context, an executor, a probe node that records every topic, and helpers."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id)
        self.joint_states: list[JointState] = []
        self.wrenches: list[WrenchStamped] = []
        self.regimes: list[str] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.clock: list[float] = []  # simulated seconds
        probe = self.probe
        probe.create_subscription(JointState, "joint_states", self.joint_states.append, STATE_QOS)
        probe.create_subscription(WrenchStamped, "bit_torque", self.wrenches.append, STATE_QOS)
        probe.create_subscription(String, "regime", lambda m: self.regimes.append(m.data),
                                  REGIME_PROBE_QOS)
        probe.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append,
                                  DIAGNOSTICS_QOS)
        probe.create_subscription(Clock, "/clock", self._on_clock, CLOCK_QOS)
        self.torque_pub = probe.create_publisher(Float64, "cmd/surface_torque", COMMAND_QOS)
        self.wob_pub = probe.create_publisher(Float64, "cmd/wob", COMMAND_QOS)
        self.sim: SimulatorNode | None = None

    def _on_clock(self, message: Clock) -> None:
        self.clock.append(message.clock.sec + 1e-9 * message.clock.nanosec)

    def simulator(self, wall_clock: ManualClock | None = None, **parameters: Any) -> SimulatorNode:
        overrides = [Parameter(name, value=value) for name, value in parameters.items()]
        self.sim = SimulatorNode(
            wall_clock=wall_clock, context=self.context, parameter_overrides=overrides
        )
        self.executor.add_node(self.sim)
        self.spin_until(
            lambda: self.torque_pub.get_subscription_count() > 0
            and self.wob_pub.get_subscription_count() > 0
            and self.sim is not None
            and self.sim.count_subscribers("joint_states") > 0
        )
        return self.sim

    def command(self, torque_nm: float | None = None, wob_n: float | None = None) -> None:
        """Publish commands and wait until the simulator has queued them."""
        assert self.sim is not None
        expected = self.sim.queued_commands
        if torque_nm is not None:
            self.torque_pub.publish(Float64(data=torque_nm))
            expected += 1
        if wob_n is not None:
            self.wob_pub.publish(Float64(data=wob_n))
            expected += 1
        sim = self.sim
        self.spin_until(lambda: sim.queued_commands == expected)

    def steps(self, count: int) -> None:
        """Step the simulator ``count`` times and wait for all the joint states."""
        assert self.sim is not None
        expected = len(self.joint_states) + count
        for _ in range(count):
            assert self.sim.step_once()
        self.spin_until(lambda: len(self.joint_states) >= expected)

    def call(self, service_type: Any, name: str, request: Any) -> Any:
        client = self.probe.create_client(service_type, name)
        assert client.wait_for_service(timeout_sec=30.0)
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=30.0)
        assert future.done()
        self.probe.destroy_client(client)
        return future.result()

    def set_parameters(self, **values: Any) -> list[Any]:
        client = AsyncParameterClient(self.probe, "drillstring_simulator")
        assert client.wait_for_services(timeout_sec=30.0)
        future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        self.executor.spin_until_future_complete(future, timeout_sec=30.0)
        return list(future.result().results)

    def diagnostic_values(self) -> dict[str, str]:
        """Every key of the latest /diagnostics message (waits for a fresh one)."""
        count = len(self.diagnostics)
        self.spin_until(lambda: len(self.diagnostics) > count, timeout=20.0)
        values = {}
        for status in self.diagnostics[-1].status:
            values.update({kv.key: kv.value for kv in status.values})
        return values

    def pause(self, paused: bool) -> None:
        """Pause or resume through the ``~/pause`` service."""
        response = self.call(SetBool, "drillstring_simulator/pause", SetBool.Request(data=paused))
        assert response.success and self.sim is not None and self.sim.paused == paused

    def close(self) -> None:
        if self.sim is not None:
            self.sim.stop()
            self.executor.remove_node(self.sim)
            self.sim.destroy_node()
        self.shutdown()


def _values(message: DiagnosticArray) -> dict[str, str]:
    """Every key of a /diagnostics message."""
    return {kv.key: kv.value for status in message.status for kv in status.values}


def _status(message: DiagnosticArray, name: str) -> Any:
    (status,) = [s for s in message.status if s.name == f"drillstring_simulator: {name}"]
    return status


@pytest.fixture
def ros(ros_domain_id: int) -> Iterator[Harness]:
    harness = Harness(ros_domain_id)
    try:
        yield harness
    finally:
        harness.close()


class ModelMirror:
    """The model layer stepped exactly as the node steps it, in SI at the node's rate."""

    def __init__(self, state: HybridState, n_pipes: int = 1, rate_hz: float = 100.0) -> None:
        self.system = DrillString(ModelParameters(n_pipes=n_pipes))
        self.stepper = Stepper(self.system, state)
        self.interval = SCALE.time_from_si(1e-9 * round(1e9 / rate_hz))
        self.torque_nm, self.wob_n = TORQUE_NM, 0.0

    def step(self) -> tuple[np.ndarray, np.ndarray]:
        point = OperatingPoint(SCALE.torque_from_si(self.torque_nm), SCALE.wob_from_si(self.wob_n))
        self.stepper.advance(self.interval, point)
        y = self.stepper.state.y
        return self.system.angles(y), self.system.speeds(y) * SCALE.speed_unit


def _rest(n_pipes: int = 1) -> HybridState:
    system = DrillString(ModelParameters(n_pipes=n_pipes))
    n = system.n_disks
    return HybridState(system.make_state(np.zeros(n - 1), np.zeros(n)), Mode.STICK)


def _assert_states_match(messages: list[JointState], expected: list[tuple[Any, Any]]) -> None:
    assert len(messages) == len(expected)
    for message, (angles, speeds) in zip(messages, expected, strict=True):
        np.testing.assert_allclose(np.asarray(message.position), angles, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.asarray(message.velocity), speeds, rtol=1e-12, atol=1e-12)


def test_commands_change_speeds_as_the_model_predicts(ros: Harness) -> None:
    ros.simulator(initial_wob_n=20000.0, initial_surface_torque_nm=TORQUE_NM)
    mirror = ModelMirror(_rest())
    mirror.wob_n = 20000.0
    expected = []
    ros.steps(40)
    expected += [mirror.step() for _ in range(40)]
    ros.command(torque_nm=4000.0, wob_n=15000.0)
    ros.steps(40)
    mirror.torque_nm, mirror.wob_n = 4000.0, 15000.0
    expected += [mirror.step() for _ in range(40)]
    ros.command(wob_n=35000.0)
    ros.steps(40)
    mirror.wob_n = 35000.0
    expected += [mirror.step() for _ in range(40)]

    _assert_states_match(ros.joint_states, expected)
    assert ros.joint_states[-1].name == ["rotary_table", "pipe_1", "collar", "bit"]
    # the commands show up in the very first state after them: table effort and WOB
    assert ros.joint_states[39].effort[0] == pytest.approx(TORQUE_NM, abs=1e-9)
    assert ros.joint_states[40].effort[0] == 4000.0
    ros.spin_until(lambda: len(ros.wrenches) == 120)
    assert [w.wrench.force.z for w in ros.wrenches[39:41]] == [20000.0, 15000.0]
    assert ros.wrenches[80].wrench.force.z == 35000.0
    # and they matter: without them the speeds would differ
    unchanged = ModelMirror(_rest())
    unchanged.wob_n = 20000.0
    speeds = [unchanged.step()[1] for _ in range(120)]
    assert not np.allclose(speeds[-1], np.asarray(ros.joint_states[-1].velocity))
    # stamps are simulated time at the publish rate
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in ros.joint_states]
    np.testing.assert_allclose(np.diff(stamps), 0.01, atol=1e-9)


def _model_regimes(steps: list[tuple[int, float]], total: int, rate_hz: float) -> list[str]:
    """Regime labels of the model driven like the node: window of 20 s, classified each step."""
    system = DrillString(ModelParameters(n_pipes=1))
    first_eps = SCALE.wob_from_si(steps[0][1])
    first = OperatingPoint(SCALE.torque_from_si(TORQUE_NM), first_eps)
    equilibrium = stable_rotation(system, first)
    assert equilibrium is not None
    stepper = Stepper(system, equilibrium.state)
    interval = SCALE.time_from_si(1e-9 * round(1e9 / rate_hz))
    window: deque[float] = deque(maxlen=round(20.0 * rate_hz))
    labels: list[str] = []
    wob = steps[0][1]
    changes = dict(steps)
    for k in range(total):
        wob = changes.get(k, wob)
        stepper.advance(interval, OperatingPoint(SCALE.torque_from_si(TORQUE_NM),
                                                 SCALE.wob_from_si(wob)))
        window.append(SCALE.speed_to_si(float(system.bit_speed(stepper.state.y))))
        if len(window) < 2:
            continue
        label = classify(np.array(window), 1.0 / rate_hz).regime.value
        if not labels or labels[-1] != label:
            labels.append(label)
    return labels


def _collapse(labels: list[str]) -> list[str]:
    return [label for i, label in enumerate(labels) if i == 0 or labels[i - 1] != label]


def test_regime_follows_wob_steps_across_the_fig4_boundaries(ros: Harness) -> None:
    rate = 50.0
    eps_rotation, eps_stuck, eps_release = 150.0, 190.0, 155.0  # BEB 161.78, F1 183.39
    wob = [SCALE.wob_to_si(eps) for eps in (eps_rotation, eps_stuck, eps_release)]
    sim = ros.simulator(
        initial_state="rotating", initial_wob_n=wob[0], initial_surface_torque_nm=TORQUE_NM,
        publish_rate_hz=rate, regime_update_hz=rate,
    )
    schedule = [(0, wob[0]), (60 * 50, wob[1]), (300 * 50, wob[2])]
    total = 500 * 50
    for k in range(total):
        for when, value in schedule[1:]:
            if k == when:
                ros.command(wob_n=value)
        assert sim.step_once()
        if k % 50 == 0:
            ros.executor.spin_once(timeout_sec=0.0)
    predicted = _model_regimes(schedule, total, rate)
    ros.spin_until(lambda: len(_collapse(ros.regimes)) >= len(predicted))
    observed = _collapse(ros.regimes)
    assert observed == predicted
    # what the paper's boundaries say: rotation at eps 150; above F1 only sticking is
    # left; below the boundary-equilibrium value the bit spins up again
    assert observed[0] == "constant_rotation"
    stuck = observed.index("bit_sticking")
    assert "constant_rotation" not in observed[1:stuck]
    assert observed[-1] == "constant_rotation"


def test_reset_returns_to_the_initial_state_and_time_keeps_running(ros: Harness) -> None:
    ros.simulator(real_time_factor=20.0)
    ros.steps(30)
    ros.command(torque_nm=5000.0)
    ros.steps(5)
    assert ros.joint_states[-1].effort[0] == 5000.0

    response = ros.call(Trigger, "drillstring_simulator/reset", Trigger.Request())
    assert response.success, response.message
    ros.steps(1)
    mirror = ModelMirror(_rest())
    mirror.wob_n = 27692.2  # the configured initial commands (config defaults)
    mirror.torque_nm = 3191.2
    _assert_states_match(ros.joint_states[-1:], [mirror.step()])
    assert ros.joint_states[-1].effort[0] == 3191.2
    stamp = ros.joint_states[-1].header.stamp
    assert stamp.sec + 1e-9 * stamp.nanosec == pytest.approx(0.36)  # time keeps running


def test_paced_thread_runs_and_a_pause_stops_it(ros: Harness) -> None:
    sim = ros.simulator(real_time_factor=20.0, publish_rate_hz=10.0)
    sim.start()
    ros.spin_until(lambda: len(ros.joint_states) > 5)  # the thread steps and publishes
    ros.pause(True)
    steps = _values(sim.diagnostics())["steps"]
    sim.stop()  # joins the thread: no step made it past the pause
    assert _values(sim.diagnostics())["steps"] == steps
    assert sim.failure is None


def test_bad_commands_are_rejected_and_counted(ros: Harness) -> None:
    ros.simulator(max_wob_n=100000.0, max_surface_torque_nm=10000.0)
    ros.command(torque_nm=4000.0, wob_n=20000.0)
    ros.steps(3)
    bad = [
        ("torque", math.nan), ("torque", math.inf), ("torque", -1.0), ("torque", 10000.5),
        ("wob", -math.inf), ("wob", -5.0), ("wob", 100001.0), ("wob", math.nan),
    ]
    for kind, value in bad:
        publisher = ros.torque_pub if kind == "torque" else ros.wob_pub
        publisher.publish(Float64(data=value))
    values: dict[str, str] = {}
    deadline = time.monotonic() + 30.0
    while values.get("rejected_commands") != "8":
        assert time.monotonic() < deadline, values
        values = ros.diagnostic_values()
    assert values["rejected_surface_torque"] == "4"
    assert values["rejected_wob"] == "4"
    assert values["applied_commands"] == "2"
    assert ros.sim is not None and ros.sim.queued_commands == 0
    ros.steps(2)
    assert ros.joint_states[-1].effort[0] == 4000.0
    assert ros.wrenches[-1].wrench.force.z == 20000.0
    mirror = ModelMirror(_rest())
    mirror.torque_nm, mirror.wob_n = 4000.0, 20000.0
    _assert_states_match(ros.joint_states, [mirror.step() for _ in range(5)])


def test_parameters_outside_their_ranges_are_refused(ros: Harness) -> None:
    ros.simulator()
    refused = {
        "n_pipes": 0,
        "gamma_p": 0.0,  # in the descriptor's range, refused by the model (> 0)
        "beta_b": -1.0,
        "mu_cb": 0.9,  # above mu_sb
        "real_time_factor": "fast",
        "publish_rate_hz": 3.0,  # below regime_update_hz
        "start_paused": True,  # read-only
        "initial_state": "spinning",
        "max_wob_n": 1000.0,  # below the initial WOB command
    }
    for name, value in refused.items():
        (result,) = ros.set_parameters(**{name: value})
        assert not result.successful, name
        assert result.reason, name
    (result,) = ros.set_parameters(mu_cb=0.9)
    assert "mu_sb" in result.reason
    assert ros.sim is not None
    assert ros.sim.get_parameter("n_pipes").value == 1
    assert ros.sim.get_parameter("mu_cb").value == 0.45
    values = ros.diagnostic_values()
    assert values["rejected_parameters"] == str(len(refused) + 1)
    (result,) = ros.set_parameters(gamma_p=3.0)
    assert result.successful
    assert ros.sim.get_parameter("gamma_p").value == 3.0


def _paced_steps(loop: PacedLoop, count: int) -> None:
    """Run the loop's passes until it made ``count`` steps (a wake-up costs a pass)."""
    made = 0
    for _ in range(count + 5):
        made += loop.run_once()
        if made == count:
            return
    raise AssertionError(f"{made} steps in {count + 5} passes")


def test_paced_loop_keeps_the_real_time_factor_across_changes_and_pauses(ros: Harness) -> None:
    clock = ManualClock()
    sim = ros.simulator(wall_clock=clock, real_time_factor=20.0, publish_rate_hz=10.0)
    loop = sim.pacing
    start = clock.t
    _paced_steps(loop, 40)
    ros.spin_until(lambda: bool(ros.clock) and ros.clock[-1] == 4.0)
    assert clock.t - start == pytest.approx(4.0 / 20.0, abs=1e-9)  # simulated = 20 x wall

    clock.t += 1.0  # the change arrives late: the schedule must not catch up
    (result,) = ros.set_parameters(real_time_factor=50.0)
    assert result.successful
    changed = clock.t
    _paced_steps(loop, 50)
    ros.spin_until(lambda: ros.clock[-1] == 9.0)
    assert clock.t - changed == pytest.approx(5.0 / 50.0, abs=1e-9)

    ros.pause(True)
    paused = clock.t
    while clock.t < paused + 1.0:  # a second passes: the loop polls, it does not step
        assert not loop.run_once()
    assert clock.t == pytest.approx(paused + 1.0)
    assert clock.sleeps[-10:] == [PAUSED_POLL_S] * 10
    values = _values(sim.diagnostics())
    assert values["steps"] == "90" and values["sim_time_s"] == "9"
    ros.pause(False)
    resumed = clock.t
    _paced_steps(loop, 10)
    assert clock.t - resumed == pytest.approx(1.0 / 50.0, abs=1e-9)  # no burst after resume
    values = _values(sim.diagnostics())
    assert values["steps"] == "100" and values["sim_time_s"] == "10"
    assert values["resyncs"] == "0" and values["step_overruns"] == "0"
    assert values["requested_real_time_factor"] == "50"


def test_live_n_pipes_change_keeps_the_run_going(ros: Harness) -> None:
    wob = 27692.2
    sim = ros.simulator(initial_state="rotating", initial_wob_n=wob)
    system1 = DrillString(ModelParameters(n_pipes=1))
    point = OperatingPoint(SCALE.torque_from_si(3191.2), SCALE.wob_from_si(wob))
    equilibrium = stable_rotation(system1, point)
    assert equilibrium is not None
    mirror = ModelMirror(equilibrium.state)
    mirror.torque_nm, mirror.wob_n = 3191.2, wob
    ros.steps(50)
    expected = [mirror.step() for _ in range(50)]

    for n_pipes in (3, 2):
        (result,) = ros.set_parameters(n_pipes=n_pipes)
        assert result.successful
        new_system = DrillString(ModelParameters(n_pipes=n_pipes))
        state = change_pipe_count(mirror.system, mirror.stepper.state, new_system)
        mirror.system, mirror.stepper = new_system, Stepper(new_system, state)
        ros.steps(20)
        expected += [mirror.step() for _ in range(20)]
        assert ros.joint_states[-1].name == [
            "rotary_table", *(f"pipe_{i}" for i in range(1, n_pipes + 1)), "collar", "bit"
        ]
    _assert_states_match(ros.joint_states, expected)
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in ros.joint_states]
    np.testing.assert_allclose(np.diff(stamps), 0.01, atol=1e-9)  # no gap, no restart
    values = ros.diagnostic_values()
    assert values["pipe_changes"] == "2"
    assert values["n_pipes"] == "2"
    assert "n_pipes 3 -> 2" in values["last_pipe_change"]
    del sim


def test_command_latency_is_measured_from_arrival_to_publication(ros: Harness) -> None:
    clock = ManualClock()
    sim = ros.simulator(wall_clock=clock)
    ros.steps(2)
    ros.command(torque_nm=3000.0)  # returns once the node has queued it (arrival: now)
    clock.t += 0.05
    ros.steps(1)
    assert ros.joint_states[-1].effort[0] == 3000.0
    values = _values(sim.diagnostics())
    assert float(values["command_latency_max_ms"]) == pytest.approx(50.0)
    assert float(values["command_latency_p50_ms"]) == pytest.approx(50.0)
    assert values["applied_commands"] == "1"


def test_model_parameters_status_carries_every_parameter_in_force(ros: Harness) -> None:
    ros.simulator()
    expected = {
        f.name: repr(getattr(group, f.name))
        for group in (ModelParameters(), SIScale())
        for f in fields(group)
    } | {"drive_mode": repr("torque")}

    def model_status() -> dict[str, str]:
        count = len(ros.diagnostics)
        ros.spin_until(lambda: len(ros.diagnostics) > count)
        status = _status(ros.diagnostics[-1], MODEL_STATUS_NAME)
        return {kv.key: kv.value for kv in status.values}

    assert model_status() == expected
    (result,) = ros.set_parameters(mu_sb=0.9)
    assert result.successful
    ros.steps(1)  # the change is in force from the next step
    assert model_status() == {**expected, "mu_sb": repr(0.9)}


def _flood(
    ros: Harness, flood: int, spins: int, limit: int, dropped_key: str
) -> tuple[int, dict[str, str]]:
    """Publish commands on each topic (``spins`` executor passes after each pair, the queue
    checked against ``limit``): ``flood`` pairs, and while running until the queue is full
    plus ``flood`` more. Return how many pairs were sent, and the counters once every
    command sent is accounted for: dropped (``dropped_key``), lost, or queued."""
    sim = ros.sim
    assert sim is not None
    ros.command(torque_nm=3000.0, wob_n=20000.0)  # first of each: sequence numbers known
    k, extra = 0, flood
    while extra > 0:
        ros.torque_pub.publish(Float64(data=3000.0 + 0.5 * k))
        ros.wob_pub.publish(Float64(data=20000.0 + k))
        k += 1
        for _ in range(spins):
            ros.executor.spin_once(timeout_sec=0.0)
        assert sim.queued_commands <= limit
        if sim.paused or sim.queued_commands == limit:
            extra -= 1
        assert k < 200_000, "the queue never filled"
    flood = k
    total = 2 + 2 * flood

    def accounted() -> bool:
        values = _values(sim.diagnostics())
        return total == sum(
            int(values[k]) for k in (dropped_key, "lost_commands", "queued_commands")
        )

    ros.spin_until(accounted, timeout=30.0)
    values = _values(sim.diagnostics())
    assert values["applied_commands"] == "0" and values["rejected_commands"] == "0"
    assert int(values["dropped_commands"]) == int(values[dropped_key]) > 0
    return flood, values


def _assert_latest_commands_in_force(ros: Harness, flood: int) -> None:
    """One step applies what was queued: the last command of each topic is in force."""
    ros.steps(1)
    last_torque, last_wob = 3000.0 + 0.5 * (flood - 1), 20000.0 + flood - 1
    assert ros.joint_states[-1].effort[0] == last_torque
    ros.spin_until(lambda: len(ros.wrenches) == 1)
    assert ros.wrenches[-1].wrench.force.z == last_wob
    mirror = ModelMirror(_rest())
    mirror.torque_nm, mirror.wob_n = last_torque, last_wob
    _assert_states_match(ros.joint_states, [mirror.step()])  # the state is intact


def test_a_command_flood_into_a_paused_node_stays_bounded_and_counted(ros: Harness) -> None:
    """The short version of bench/bench_flood.py: thousands of commands while paused."""
    sim = ros.simulator(start_paused=True)
    flood, values = _flood(ros, 2000, spins=0, limit=2, dropped_key="dropped_while_paused")
    assert values["queued_commands"] == "2"  # the latest of each topic
    assert values["dropped_queue_full"] == "0"
    ros.pause(False)
    _assert_latest_commands_in_force(ros, flood)  # the first step applies just those two
    assert _values(sim.diagnostics())["applied_commands"] == "2"


def test_a_command_flood_into_a_running_node_is_bounded_and_counted(ros: Harness) -> None:
    sim = ros.simulator()
    flood, values = _flood(ros, 200, spins=2, limit=QUEUE_LIMIT, dropped_key="dropped_queue_full")
    assert values["queued_commands"] == str(QUEUE_LIMIT)  # full: the oldest gave way
    assert values["dropped_while_paused"] == "0"
    _assert_latest_commands_in_force(ros, flood)
    assert _values(sim.diagnostics())["applied_commands"] == str(QUEUE_LIMIT)


def test_a_second_simulator_of_the_same_name_is_reported(ros: Harness) -> None:
    ros.simulator()
    fresh = ros.diagnostic_values()  # after a graph check
    assert fresh["nodes_with_this_name"] == "1" and fresh["joint_states_publishers"] == "1"
    assert _status(ros.diagnostics[-1], "graph").level == DiagnosticStatus.OK
    second = SimulatorNode(context=ros.context)
    ros.executor.add_node(second)
    try:
        def warned() -> bool:
            if not ros.diagnostics:
                return False
            graph = _status(ros.diagnostics[-1], "graph")
            values = {kv.key: kv.value for kv in graph.values}
            return graph.level == DiagnosticStatus.WARN and values == {
                "nodes_with_this_name": "2", "joint_states_publishers": "2"
            }

        ros.spin_until(warned, timeout=20.0)
        assert "joint_states" in _status(ros.diagnostics[-1], "graph").message
    finally:
        ros.executor.remove_node(second)
        second.destroy_node()
