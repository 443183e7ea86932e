"""SIGINT and SIGTERM as a request to stop: the first one is honoured by the run loop within
one chunk, a second one stops at once.

A Python ``KeyboardInterrupt`` raised inside a C solver can be swallowed (CasADi's IPOPT
catches it and goes on: Ctrl-C was ignored in 3 of 6 tries). So while a run flies, the first
signal only sets :attr:`StopRequest.signal`; the loop checks it after every 0.5 s of simulated
time and ends the run as ``interrupted``, and every output is then written.

A second signal (the user insists) raises ``KeyboardInterrupt`` at once, wherever the run is:
during the flight it ends the loop now (should a solver swallow it, the first signal's flag
still ends the loop at the next chunk); while the outputs are written it abandons the costly
ones (light scores, videos, plots, the report) and the runner writes what makes the folder a
valid run, the trajectory tables and metrics.json marked ``interrupted``, inside
:meth:`StopRequest.shielded`, where further signals are only counted. The run folder is then
moved into place whole (``lightcrew.run.out_dir``).
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
"""Process exit status after a run stopped by each signal (128 + the signal's number)."""


class StopRequest:
    """The stop signals received while :meth:`installed` is active: :attr:`signal` is the first
    (None: none), :attr:`count` how many came."""

    def __init__(self) -> None:
        self.signal: signal.Signals | None = None
        self.count = 0
        self._shield_depth = 0
        self._immediate: frozenset[int] = frozenset()

    def _handler(self, number: int, frame: object) -> None:
        self.count += 1
        first = self.signal is None
        if first:
            self.signal = signal.Signals(number)
        if self._shield_depth == 0 and (not first or number in self._immediate):
            raise KeyboardInterrupt(f"stop signal {signal.Signals(number).name}")

    @property
    def requested(self) -> bool:
        return self.signal is not None

    @property
    def insisted(self) -> bool:
        """A second signal came: the run is being stopped at once."""
        return self.count >= 2

    def describe(self) -> str:
        return (
            "Ctrl-C" if self.signal == signal.SIGINT else (self.signal.name if self.signal else "")
        )

    @contextmanager
    def shielded(self) -> Iterator[StopRequest]:
        """While the block runs, signals are counted but raise nothing (the short writes that
        keep a stopped run's folder valid: metrics.json, the folder's move into place)."""
        self._shield_depth += 1
        try:
            yield self
        finally:
            self._shield_depth -= 1

    @contextmanager
    def installed(self, immediate: tuple[signal.Signals, ...] = ()) -> Iterator[StopRequest]:
        """Catch SIGINT and SIGTERM in this (main) thread until the block ends; the signals in
        ``immediate`` stop at once even the first time (a batch's SIGTERM)."""
        self.signal = None
        self.count = 0
        self._immediate = frozenset(immediate)
        previous = {s: signal.signal(s, self._handler) for s in EXIT_CODES}
        try:
            yield self
        finally:
            for number, handler in previous.items():
                signal.signal(number, handler)


STOP = StopRequest()
"""The process's one stop request (signal handlers are per process)."""

__all__ = ["EXIT_CODES", "STOP", "StopRequest"]
