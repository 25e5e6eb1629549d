"""Running the ``recorder`` node as a subprocess, for scripts that record a run.

    with RecorderProcess(Path("out/run_bag")) as recorder:
        ...  # start the simulator and the scenario, wait for them
    print(recorder.bag)  # closed here: SIGINT, then the recorder writes the summary

The recorder subscribes to a topic once it has discovered a publisher of it, so start it
before the simulator: messages published before the subscription matched are not in the
bag (usually the first 0.1-0.3 s after the publisher starts, but DDS discovery has taken
up to 3 s on a loaded machine); the latched ``regime`` topic is.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import IO

from .metadata import BagError


class RecorderProcess:
    """The recorder in its own process; ``stop`` (or leaving the ``with``) closes the bag."""

    def __init__(
        self,
        output: Path,
        topics: Sequence[str] | None = None,
        compression: str = "none",
        ros_args: Sequence[str] = (),
        log: IO[bytes] | None = None,
        start_timeout: float = 30.0,
    ) -> None:
        self.bag = output
        self._command = [
            sys.executable, "-P", "-m", "drillstring_twin.nodes.recorder", "--ros-args",
            "-p", f"output:={output}", "-p", f"compression:={compression}", *ros_args,
        ]  # fmt: skip
        if topics is not None:
            self._command += ["-p", f"topics:=[{','.join(topics)}]"]
        self._log = log
        self._start_timeout = start_timeout
        self._process: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        """Start the recorder and wait until it has created the bag."""
        env = dict(os.environ)
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self._process = subprocess.Popen(
            self._command, env=env, stdout=self._log, stderr=self._log
        )
        deadline = time.monotonic() + self._start_timeout
        while not any(self.bag.glob("*.mcap")):
            if self._process.poll() is not None:
                raise BagError(
                    f"the recorder exited with {self._process.returncode} before creating "
                    f"{self.bag} (see its log)"
                )
            if time.monotonic() > deadline:
                self._process.kill()
                raise BagError(f"the recorder did not create {self.bag} in {self._start_timeout} s")
            time.sleep(0.05)

    def stop(self, timeout: float = 30.0) -> None:
        """SIGINT the recorder and wait for it to close the bag; BagError if it failed."""
        process = self._process
        if process is None:
            return
        self._process = None
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
        try:
            code = process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
            raise BagError(
                f"the recorder did not close {self.bag} within {timeout} s and was killed; "
                f"`drillstring-twin bag repair {self.bag}` recovers it"
            ) from None
        if code != 0:
            raise BagError(f"the recorder exited with {code} (see its log)")

    def __enter__(self) -> RecorderProcess:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.stop()
