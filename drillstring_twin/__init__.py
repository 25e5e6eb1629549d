"""ROS 2 Jazzy digital twin of drill-string torsional stick-slip (Liu et al. 2019)."""
