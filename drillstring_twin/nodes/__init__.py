"""ROS 2 adapters: the simulator, scenario, advisor and recorder nodes (rclpy; no physics).

Nodes convert between SI units on the topics (REP 103) and the nondimensional model of
:mod:`drillstring_twin.model`, validate input, and call the model or the analysis layer.
"""
