"""The watchdog: stop the robot when the navigator stalls or the link drops.

Armed while a motion command runs (from sending it until the robot is at rest again) and
kicked as the command progresses. If it is not kicked for timeout_s while armed (the
command hangs, the link drops, the loop publishing a velocity stream stalls) it calls its
stop function once, from its own thread, and records the trip. arm() waits for a trip in
progress, so a stop never lands just after the next command.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable


class Watchdog:
    """Calls on_trip() when armed and not kicked within timeout_s."""

    def __init__(
        self, timeout_s: float, on_trip: Callable[[], object], poll_s: float = 0.05
    ) -> None:
        if timeout_s <= 0:
            raise ValueError(f"watchdog timeout must be > 0 s, got {timeout_s}")
        self.timeout_s = timeout_s
        self._on_trip = on_trip
        self._poll_s = min(poll_s, timeout_s / 4)
        self._lock = threading.Lock()
        self._trip_lock = threading.Lock()
        self._armed = False
        self._last = time.monotonic()
        self._closed = threading.Event()
        self.trips = 0
        self._thread = threading.Thread(target=self._loop, name="robot-watchdog", daemon=True)
        self._thread.start()

    def arm(self) -> None:
        with self._trip_lock, self._lock:
            self._armed = True
            self._last = time.monotonic()

    def kick(self) -> None:
        with self._lock:
            self._last = time.monotonic()

    def disarm(self) -> None:
        with self._lock:
            self._armed = False

    @property
    def armed(self) -> bool:
        return self._armed

    def close(self) -> None:
        self._closed.set()
        self._thread.join(timeout=1.0)

    def _loop(self) -> None:
        while not self._closed.wait(self._poll_s):
            with self._trip_lock:
                with self._lock:
                    trip = self._armed and time.monotonic() - self._last > self.timeout_s
                    if trip:
                        self._armed = False
                        self.trips += 1
                if trip:
                    # the link may be down; the trip is recorded either way
                    with contextlib.suppress(Exception):
                        self._on_trip()
