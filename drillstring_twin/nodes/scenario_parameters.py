"""The scenario node's side of the simulator's parameters: timed live changes and a check
of the settings the profile is meant for, through the simulator's parameter services.

Every call is asynchronous (``call_async`` and a done callback run by the executor), so
the scenario node never blocks while the simulator answers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.client import Client
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.task import Future

from .scenario_profile import ParameterChange, SimulatorValue

SENT, APPLIED, REFUSED, UNANSWERED = "sent", "applied", "refused", "unanswered"
"""What became of a parameter value: sent and waiting for the answer, set by the
simulator, refused by it (or never sent: no service), or no answer by the end."""


@dataclass
class ParameterOutcome:
    """One parameter value of a timed change and what became of it (profile seconds)."""

    time_s: float
    """When the profile asked for it."""
    name: str
    value: SimulatorValue
    sent_s: float = math.nan
    """When the request went out (the first command tick at or after ``time_s``)."""
    status: str = SENT
    reason: str = ""
    """The simulator's reason for a refusal ('' otherwise)."""


class SimulatorParameters:
    """Applies a profile's timed parameter changes to the simulator node ``simulator_node``
    (``<simulator_node>/set_parameters``) and compares the parameters the profile expects
    with the simulator's (``<simulator_node>/get_parameters``)."""

    def __init__(
        self,
        node: Node,
        simulator_node: str,
        changes: Sequence[ParameterChange],
        expected: Mapping[str, SimulatorValue],
    ) -> None:
        self._logger = node.get_logger()
        self._simulator = simulator_node
        self._due = list(changes)
        self._expected = dict(expected)
        self._setter: Client | None = (
            node.create_client(SetParameters, f"{simulator_node}/set_parameters")
            if changes else None
        )
        self._getter: Client | None = (
            node.create_client(GetParameters, f"{simulator_node}/get_parameters")
            if expected else None
        )
        self.outcomes: list[ParameterOutcome] = []
        """Every parameter value sent so far, in order, with its outcome."""
        self.differences: list[str] = []
        """How the running simulator differs from the profile's ``simulator`` section."""
        self.waiting = 0
        """How many requests to the simulator wait for their answers."""

    def services(self) -> list[str]:
        """The services the scenario needs (to name them when they are missing)."""
        return [client.srv_name for client in (self._setter, self._getter) if client]

    def ready(self) -> bool:
        """Whether every needed parameter service of the simulator is available."""
        return all(c.service_is_ready() for c in (self._setter, self._getter) if c)

    # -- the profile's simulator section ---------------------------------------------------
    def check_settings(self) -> None:
        """Ask the simulator for each parameter the profile expects; log differences."""
        if self._getter is None:
            return
        for name, value in self._expected.items():
            future = self._getter.call_async(GetParameters.Request(names=[name]))
            self.waiting += 1
            future.add_done_callback(
                lambda done, name=name, value=value: self._compare(done, name, value)
            )

    def _compare(self, future: Future, name: str, expected: SimulatorValue) -> None:
        self.waiting -= 1
        response = _result(future)
        if response is None:
            difference = f"{self._simulator} did not answer for {name}"
        elif not response.values:
            difference = f"{self._simulator} has no parameter {name} (profile: {expected!r})"
        else:
            actual = parameter_value_to_python(response.values[0])
            if actual == expected:
                return
            difference = f"{self._simulator} has {name} = {actual!r}, the profile {expected!r}"
        self.differences.append(difference)
        self._logger.warning(
            f"{difference}: the scenario is meant for a simulator started with "
            f"-p {name}:={expected}"
        )

    # -- timed changes ---------------------------------------------------------------------
    def apply_due(self, t: float) -> None:
        """Send every change due at profile time ``t`` (each once, in order)."""
        while self._due and self._due[0].time_s <= t:
            self._send(self._due.pop(0), t)

    def _send(self, change: ParameterChange, t: float) -> None:
        outcomes = [
            ParameterOutcome(change.time_s, name, value, sent_s=t)
            for name, value in change.values.items()
        ]
        self.outcomes.extend(outcomes)
        if self._setter is None or not self._setter.service_is_ready():
            for outcome in outcomes:
                self._settle(outcome, REFUSED, f"no service {self._service_name()}")
            return
        request = SetParameters.Request(
            parameters=[Parameter(o.name, value=o.value).to_parameter_msg() for o in outcomes]
        )
        future = self._setter.call_async(request)
        self.waiting += 1
        future.add_done_callback(lambda done: self._on_set(done, outcomes))
        self._logger.info(
            f"t = {t:.2f} s: setting "
            + ", ".join(f"{o.name} = {o.value!r}" for o in outcomes)
            + f" on {self._simulator}"
        )

    def _service_name(self) -> str:
        return self._setter.srv_name if self._setter else f"{self._simulator}/set_parameters"

    def _on_set(self, future: Future, outcomes: Sequence[ParameterOutcome]) -> None:
        self.waiting -= 1
        response = _result(future)
        results = [] if response is None else list(response.results)
        if len(results) != len(outcomes):
            for outcome in outcomes:
                self._settle(outcome, REFUSED, f"{self._service_name()} failed to answer")
            return
        for outcome, result in zip(outcomes, results, strict=True):
            if result.successful:
                self._settle(outcome, APPLIED)
            else:
                self._settle(outcome, REFUSED, result.reason or "no reason given")

    def _settle(self, outcome: ParameterOutcome, status: str, reason: str = "") -> None:
        if outcome.status != SENT:
            return  # settled already (e.g. unanswered at the end, answered later)
        outcome.status, outcome.reason = status, reason
        what = f"{outcome.name} = {outcome.value!r} (due at {outcome.time_s:g} s)"
        if status == APPLIED:
            self._logger.info(f"{self._simulator} applied {what}")
        else:
            self._logger.warning(f"{self._simulator} refused {what}: {reason}")

    def close(self) -> None:
        """At the end of the scenario: a value still waiting for its answer is unanswered."""
        for outcome in self.outcomes:
            if outcome.status == SENT:
                outcome.status, outcome.reason = UNANSWERED, "no answer by the end"

    def counts(self) -> dict[str, int]:
        """How many parameter values were applied, refused and left unanswered."""
        return {
            status: sum(o.status == status for o in self.outcomes)
            for status in (APPLIED, REFUSED, UNANSWERED)
        }


def _result(future: Future) -> Any:
    """A service call's response, or None when the call failed."""
    if future.cancelled() or future.exception() is not None:
        return None
    return future.result()
