"""Test session setup: choose MuJoCo's offscreen GL backend before anything imports mujoco, and
the hypothesis profile of the tier being run.

Hypothesis profiles (``examples`` in ``hypothesis_tiers.py`` reads them):

- ``ci``: every property test at its full example count (the count written in its ``@settings``,
  else hypothesis' default of 100). Chosen when the environment variable ``CI`` is set, and for any
  run that does not deselect the ``slow`` tests, so ``python -m pytest`` (what ``.ci/run`` runs)
  is always full size.
- ``dev``: at most ``DEV_MAX_EXAMPLES`` examples per property test. Chosen for the everyday tier,
  ``pytest -m "not slow and not render"``, when ``CI`` is not set.

``--hypothesis-profile NAME`` overrides both.
"""

import os
import re
from collections.abc import Mapping

import pytest
from hypothesis import settings

import lightcrew  # noqa: F401 - sets MUJOCO_GL=egl unless the caller chose a backend

DEV_MAX_EXAMPLES = 20

settings.register_profile("ci", settings())
settings.register_profile("dev", max_examples=DEV_MAX_EXAMPLES)


def hypothesis_profile(markexpr: str, environ: Mapping[str, str]) -> str:
    """``dev`` for a run that deselects the slow tests outside CI, ``ci`` for every other run."""
    if environ.get("CI", "").strip().lower() not in ("", "0", "false", "no"):
        return "ci"
    return "dev" if re.search(r"\bnot\s+slow\b", markexpr or "") else "ci"


def pytest_configure(config: pytest.Config) -> None:
    if config.getoption("hypothesis_profile", default=None):
        return  # the hypothesis plugin loads the profile named on the command line
    settings.load_profile(hypothesis_profile(config.option.markexpr, os.environ))
