"""The advisor's look-ahead with the real simulator (in-process, own rclpy Context; the twin
stepped with ``step_once``, the advisor on its ``/clock``): ``advisor/prediction`` from the
live state, and ``advisor/escape`` carrying the twin from stick-slip (P1 of Fig. 8) and from
sticking (the Fig. 4 sweep) into constant rotation with the commands restored exactly."""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger
from test_advisor_speed import Harness as SpeedHarness

from drillstring_twin.analysis.advice import Command
from drillstring_twin.model import SIScale
from drillstring_twin.nodes.advisor import AdvisorNode
from drillstring_twin.nodes.interface import DIAGNOSTICS_QOS, STATE_QOS
from drillstring_twin.nodes.simulator import SimulatorNode

SCALE = SIScale()
P1_TORQUE_NM = SCALE.torque_to_si(168.0)  # P1 of Fig. 8 (n = 10): ups = 168, eps = 235
P1_WOB_N = SCALE.wob_to_si(235.0)
ABOVE_P1_WOB_N = SCALE.wob_to_si(245.0)  # from rest: stick-slip, which P1 keeps
FIG4_TORQUE_NM = SCALE.torque_to_si(129.42)  # Fig. 4 (n = 1): tristable at eps = 170
FIG4_WOB_N = SCALE.wob_to_si(170.0)
PUBLISH_RATE_HZ = 5.0


class Harness(SpeedHarness):
    """The speed advisor tests' harness (lock-stepped twin), plus the prediction topic, the
    escape service and a twin of any drive at :data:`PUBLISH_RATE_HZ`."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id)
        self.publish_rate_hz = PUBLISH_RATE_HZ
        self.predictions: list[dict[str, Any]] = []
        self.probe.create_subscription(
            DiagnosticArray, "advisor/prediction", self._on_prediction, DIAGNOSTICS_QOS
        )
        self.escape = self.probe.create_client(Trigger, "advisor/escape")
        self.twin_time_s = math.nan  # the stamp of the twin's latest joint_states
        self.probe.create_subscription(JointState, "joint_states", self._on_joints, STATE_QOS)

    def _on_joints(self, message: JointState) -> None:
        self.twin_time_s = message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec

    def made_from_standing_twin(self) -> dict[str, Any] | None:
        """The first prediction made from the state the twin stands in (it is stepped by
        :meth:`simulate` only: predictions made meanwhile have earlier states), or None."""
        return next((p for p in self.predictions if "state_time_s" in p
                     and float(p["state_time_s"]) == pytest.approx(self.twin_time_s)), None)

    def _on_prediction(self, message: DiagnosticArray) -> None:
        status = message.status[0]
        record: dict[str, Any] = {kv.key: kv.value for kv in status.values}
        record["message"] = status.message
        self.predictions.append(record)

    def twin(self, **parameters: Any) -> SimulatorNode:
        """The torque-driven simulator, stepped by :meth:`simulate`."""
        values = {
            "publish_rate_hz": PUBLISH_RATE_HZ, "regime_update_hz": PUBLISH_RATE_HZ,
            "real_time_factor": 0.0, "publish_clock": True,
        } | parameters
        self.sim = SimulatorNode(
            context=self.context,
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
        )
        self.add(self.sim)
        return self.sim

    def call_escape(self) -> Trigger.Response:
        """Call advisor/escape and wait for the response (the twin stands still)."""
        assert self.escape.wait_for_service(timeout_sec=10.0)
        future = self.escape.call_async(Trigger.Request())
        self.spin_until(future.done, timeout=30.0)
        response = future.result()
        assert response is not None
        return response


@pytest.fixture
def ros(ros_domain_id: int) -> Iterator[Harness]:
    harness = Harness(ros_domain_id)
    try:
        yield harness
    finally:
        harness.close()


def _advisor(ros: Harness, **parameters: Any) -> AdvisorNode:
    """The advisor on the twin's clock, once it knows the region; the twin is stepped 1 s
    (so that the advisor sees joint_states)."""
    node = ros.advisor(use_sim_time=True, lookahead=True, **parameters)
    ros.simulate(1.0)
    ros.spin_until(lambda: node.advice is not None and node.advice.region != "unknown",
                   timeout=30.0)
    return node


def test_the_prediction_names_where_the_twin_goes(ros: Harness) -> None:
    """Fig. 4 sweep (n = 1, tristable): from rest the twin goes to stick-slip, from the
    rotating equilibrium it stays there; the prediction made one simulated second after
    the start says so, with the issue's keys."""
    ros.twin(n_pipes=1, initial_state="rest", initial_surface_torque_nm=FIG4_TORQUE_NM,
             initial_wob_n=FIG4_WOB_N)
    _advisor(ros, initial_surface_torque_nm=FIG4_TORQUE_NM, initial_wob_n=FIG4_WOB_N)
    ros.spin_until(lambda: ros.made_from_standing_twin() is not None, timeout=30.0)
    prediction = ros.made_from_standing_twin()
    assert prediction is not None and prediction["predicted_attractor"] == "stick_slip"
    assert float(prediction["state_time_s"]) <= 1.0  # within the first simulated second
    probabilities = [float(prediction[f"probability_{label}"]) for label in
                     ("constant_rotation", "stick_slip", "bit_sticking", "unresolved")]
    assert sum(probabilities) == pytest.approx(1.0)
    assert float(prediction["probability_stick_slip"]) >= 0.5
    assert prediction["members"] == "64"
    assert float(prediction["horizon_s"]) == pytest.approx(60.0)
    assert 0.0 < float(prediction["followed_s"]) <= 600.0 + 1e-6
    for key in ("time_to_settle_s", "compute_ms"):
        assert math.isfinite(float(prediction[key])), key
    ros.simulate(60.0)  # the regime classifier confirms it
    assert ros.regimes[-1] == "stick_slip"

    assert ros.sim is not None
    assert ros.sim.set_parameters([Parameter("initial_state", value="rotating")])[0].successful
    future = ros.probe.create_client(Trigger, "drillstring_simulator/reset").call_async(
        Trigger.Request())
    ros.spin_until(future.done)
    reset_at = float(ros.predictions[-1]["state_time_s"])  # simulated time runs on
    ros.simulate(1.0)
    ros.spin_until(lambda: float(ros.predictions[-1]["state_time_s"]) > reset_at + 0.5)
    ros.spin_until(lambda: ros.predictions[-1]["predicted_attractor"] == "constant_rotation",
                   timeout=30.0)
    refused = ros.call_escape()  # rotating, and heading for rotation: nothing to escape
    assert not refused.success
    assert refused.message.startswith("no escape needed or possible: offered only"), refused.message


def test_the_prediction_of_a_speed_driven_twin(ros: Harness) -> None:
    """land_3000m under stiff_pi at 50 rpm and 50 kN goes from rest to stick-slip (see
    test_advisor_speed); the prediction from the live state (loop states estimated from
    the motor torque) says so before the regime classifier does."""
    speed = 50.0 * 2.0 * math.pi / 60.0
    ros.twin(drive_mode="speed", rig="land_3000m", initial_state="rest",
             initial_surface_speed_rad_s=speed, initial_wob_n=50e3)
    advisor = ros.advisor(use_sim_time=True, lookahead=True, initial_surface_speed_rad_s=speed,
                          initial_wob_n=50e3, prediction_members=16, escape_planning=False)
    ros.simulate(5.0)
    ros.spin_until(lambda: advisor.advice is not None and advisor.advice.region != "unknown",
                   timeout=30.0)
    ros.spin_until(lambda: ros.made_from_standing_twin() is not None, timeout=30.0)
    prediction = ros.made_from_standing_twin()
    assert prediction is not None
    assert prediction["predicted_attractor"] == "stick_slip", prediction
    assert prediction["members"] == "16"
    assert "stick_slip" not in ros.regimes  # not yet observed
    assert ros.advisories[-1]["maneuver"].endswith("escape_planning on")  # asked not to plan
    ros.simulate(60.0)
    assert ros.regimes[-1] == "stick_slip"


def test_escape_from_stick_slip_at_p1(ros: Harness) -> None:
    """P1 of Fig. 8 (n = 10): into stick-slip from rest at a higher WOB, the WOB lowered to
    P1 (stick-slip goes on: it is one of three attractors there), then advisor/escape: the
    twin ends in constant rotation and the commands are exactly P1's again."""
    ros.twin(n_pipes=10, initial_state="rest", initial_surface_torque_nm=P1_TORQUE_NM,
             initial_wob_n=ABOVE_P1_WOB_N, regime_window_s=240.0)
    advisor = _advisor(ros, initial_surface_torque_nm=P1_TORQUE_NM,
                       initial_wob_n=ABOVE_P1_WOB_N, escape_planning=False)
    for _ in range(60):
        ros.simulate(10.0)
        if ros.regimes and ros.regimes[-1] == "stick_slip":
            break
    assert ros.regimes[-1] == "stick_slip"
    ros.advisory_after(lambda: ros.wob_pub.publish(Float64(data=P1_WOB_N)),
                       lambda a: a["wob_n"] == f"{P1_WOB_N:.9g}")
    ros.simulate(100.0)
    assert ros.regimes[-1] == "stick_slip"
    _escape_and_check(ros, advisor, P1_TORQUE_NM, P1_WOB_N, watch_s=900.0)


def test_escape_from_sticking_on_the_fig4_sweep(ros: Harness) -> None:
    """Fig. 4 sweep (n = 1, eps = 170, tristable) from the sticking equilibrium."""
    ros.twin(n_pipes=1, initial_state="sticking", initial_surface_torque_nm=FIG4_TORQUE_NM,
             initial_wob_n=FIG4_WOB_N)
    advisor = _advisor(ros, initial_surface_torque_nm=FIG4_TORQUE_NM, initial_wob_n=FIG4_WOB_N,
                       escape_planning=False)
    ros.simulate(30.0)
    assert ros.regimes[-1] == "bit_sticking"
    _escape_and_check(ros, advisor, FIG4_TORQUE_NM, FIG4_WOB_N, watch_s=300.0)


def _escape_and_check(
    ros: Harness, advisor: AdvisorNode, torque_nm: float, wob_n: float, watch_s: float
) -> None:
    """Plan (only now: the twin stands still, so the plan's state does not depend on how
    fast this machine steps it), escape, and check the outcome and the commands."""
    assert advisor.set_parameters([Parameter("escape_planning", value=True)])[0].successful
    offered = ros.advisory_after(lambda: None, lambda a: a.get("maneuver_confirmed") == "true")
    assert offered["maneuver_kind"] in ("torque_pulse", "wob_relief", "combined")
    assert float(offered["maneuver_duration_s"]) > 0.0
    assert float(offered["maneuver_amount"]) > 0.0
    response = ros.call_escape()
    assert response.success, response.message
    assert response.message.startswith("started: ")
    again = ros.call_escape()
    assert not again.success and "already executing" in again.message
    for _ in range(round(watch_s / 10.0)):
        ros.simulate(10.0)
        if advisor.advice is not None and _escape_state(ros) in ("succeeded", "failed"):
            break
    final = ros.advisory_after(lambda: None, lambda a: a["escape_state"] != "watching")
    assert final["escape_state"] == "succeeded", final["escape_message"]
    states = [a["escape_state"] for a in ros.advisories if "escape_state" in a]
    progress = [s for k, s in enumerate(states) if k == 0 or s != states[k - 1]]
    assert progress[-4:] == ["idle", "executing", "watching", "succeeded"], progress
    assert ros.regimes[-1] == "constant_rotation"
    assert advisor.command == Command(torque_nm, wob_n)  # to the last digit
    assert final["surface_torque_nm"] == f"{torque_nm:.9g}" and final["wob_n"] == f"{wob_n:.9g}"
    published = {axis: [v for a, v in ros.commands if a == axis] for axis in ("surface_torque",
                                                                              "wob")}
    for axis, value in (("surface_torque", torque_nm), ("wob", wob_n)):
        if published[axis]:
            assert published[axis][-1] == value, axis  # to the last digit


def _escape_state(ros: Harness) -> str:
    return str(ros.advisories[-1].get("escape_state", "")) if ros.advisories else ""
