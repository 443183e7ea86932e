"""Test session setup: choose MuJoCo's offscreen GL backend before anything imports mujoco."""

import lightcrew  # noqa: F401 - sets MUJOCO_GL=egl unless the caller chose a backend
