"""Example counts of the property tests per test tier (profiles registered in conftest.py)."""

from __future__ import annotations

from hypothesis import settings


def examples(full: int) -> int:
    """``full`` under the ``ci`` profile; at most the loaded profile's count under any other."""
    if settings.get_current_profile_name() == "ci":
        return full
    return min(full, settings.default.max_examples)
