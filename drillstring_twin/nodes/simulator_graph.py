"""The simulator's look at the ROS graph for a second simulator (same name or publisher)."""

from __future__ import annotations

from dataclasses import dataclass

from rclpy.node import Node


@dataclass(frozen=True)
class GraphCheck:
    """Who else is on the graph that should not be: another node of this name, or another
    publisher of ``joint_states`` (two simulators would interleave their states)."""

    nodes_with_this_name: int
    joint_states_publishers: int

    @classmethod
    def of(cls, node: Node, joint_states_topic: str) -> GraphCheck:
        """Count, as ``node`` sees the graph now, the nodes of its name and namespace and
        the publishers of ``joint_states_topic`` (a resolved name; ``node``'s own count)."""
        own = (node.get_name(), node.get_namespace())
        same_name = sum(1 for entry in node.get_node_names_and_namespaces() if entry == own)
        return cls(same_name, node.count_publishers(joint_states_topic))

    @property
    def problem(self) -> str | None:
        """What is wrong, or None."""
        problems = []
        if self.nodes_with_this_name > 1:
            problems.append(f"{self.nodes_with_this_name} nodes share this node's name")
        if self.joint_states_publishers > 1:
            problems.append(
                f"{self.joint_states_publishers} publishers on joint_states (this node and "
                f"{self.joint_states_publishers - 1} other(s)): their states interleave"
            )
        return "; ".join(problems) if problems else None
