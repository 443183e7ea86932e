"""The stop request's rules (lightcrew/run/signals.py), with real signals sent to this process:
the first only asks, a second stops at once, a shielded write is never cut."""

from __future__ import annotations

import os
import signal

import pytest

from lightcrew.run.signals import EXIT_CODES, StopRequest


def _send(number: signal.Signals) -> None:
    os.kill(os.getpid(), number)  # the handler runs in this (main) thread before kill returns


def test_the_first_signal_only_asks_and_a_second_stops_at_once() -> None:
    stop = StopRequest()
    with stop.installed():
        _send(signal.SIGTERM)
        assert stop.requested and stop.signal == signal.SIGTERM and not stop.insisted
        with pytest.raises(KeyboardInterrupt):
            _send(signal.SIGINT)
        assert stop.insisted and stop.signal == signal.SIGTERM  # the first one decides the code
    assert EXIT_CODES[stop.signal] == 143
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_a_shielded_block_only_counts_signals() -> None:
    stop = StopRequest()
    with stop.installed():
        _send(signal.SIGINT)
        with stop.shielded():
            _send(signal.SIGINT)
            _send(signal.SIGINT)
        assert stop.count == 3
        with pytest.raises(KeyboardInterrupt):
            _send(signal.SIGINT)


def test_an_immediate_signal_stops_at_once_the_first_time() -> None:
    stop = StopRequest()
    with stop.installed(immediate=(signal.SIGTERM,)):
        with pytest.raises(KeyboardInterrupt):
            _send(signal.SIGTERM)
        assert stop.signal == signal.SIGTERM
    with stop.installed(immediate=(signal.SIGTERM,)):  # a new block starts afresh
        _send(signal.SIGINT)
        assert stop.signal == signal.SIGINT and stop.count == 1
