"""Stopping long-running commands cleanly on SIGINT and SIGTERM (private).

A ground-station command is stopped by Ctrl-C, by ``timeout`` or by a supervisor's
SIGTERM. Each must end the same way: the source stops, the recording gets its index and
footer, and the summary (link counters, samples) is printed. The first signal asks the
command to wind down; a second one interrupts at once.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from typing import Callable, Iterator


@contextlib.contextmanager
def graceful_stop(on_stop: Callable[[], None], what: str = "stopping") -> Iterator[list]:
    """Within the block, the first SIGINT or SIGTERM calls ``on_stop()`` (which makes the
    command wind down) and says so on stderr; a second raises :class:`KeyboardInterrupt`.

    Yields the list of signals received. Outside the main thread (where Python cannot set
    handlers) nothing is installed.
    """
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield received
        return

    def handler(signum, frame):
        received.append(signum)
        if len(received) > 1:
            raise KeyboardInterrupt
        print(f"{signal.Signals(signum).name} received: {what} (again to interrupt at once)",
              file=sys.stderr, flush=True)
        on_stop()

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield received
    finally:
        for s, h in old.items():
            signal.signal(s, h)
