"""SIGINT and SIGTERM as a request to stop, honoured by the run loop within one chunk.

A Python ``KeyboardInterrupt`` raised inside a C solver can be swallowed (CasADi's IPOPT
catches it and goes on: Ctrl-C was ignored in 3 of 6 tries). So while a run flies, the two
signals only set :attr:`StopRequest.signal`; the loop checks it after every 0.5 s of simulated
time and ends the run as ``interrupted``, and every output is then written. A second signal
while the outputs are written changes nothing: metrics.json is written atomically, and the run
folder is moved into place whole (``lightcrew.run.out_dir``).
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
"""Process exit status after a run stopped by each signal (128 + the signal's number)."""


class StopRequest:
    """The first stop signal received while :meth:`installed` is active (None: none)."""

    def __init__(self) -> None:
        self.signal: signal.Signals | None = None

    def _handler(self, number: int, frame: object) -> None:
        if self.signal is None:
            self.signal = signal.Signals(number)

    @property
    def requested(self) -> bool:
        return self.signal is not None

    def describe(self) -> str:
        return (
            "Ctrl-C" if self.signal == signal.SIGINT else (self.signal.name if self.signal else "")
        )

    @contextmanager
    def installed(self) -> Iterator[StopRequest]:
        """Catch SIGINT and SIGTERM in this (main) thread until the block ends."""
        self.signal = None
        previous = {s: signal.signal(s, self._handler) for s in EXIT_CODES}
        try:
            yield self
        finally:
            for number, handler in previous.items():
                signal.signal(number, handler)


STOP = StopRequest()
"""The process's one stop request (signal handlers are per process)."""

__all__ = ["EXIT_CODES", "STOP", "StopRequest"]
