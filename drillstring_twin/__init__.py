"""ROS 2 Jazzy digital twin of drill-string torsional stick-slip (Liu et al. 2019)."""

import os

# Every matrix of the twin is small (a few hundred rows at most): OpenBLAS's threads cost far
# more than they save, above all beside the parallel analysis workers or on a busy machine
# (the 44 x 44 stick propagator of n = 20 took 21 ms with two threads on two loaded cores,
# 0.04 ms with one). One thread unless the user chose otherwise; it takes effect only where
# numpy is imported after this package (the command line, the nodes, the workers).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
