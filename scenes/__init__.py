"""Bundled scenes and missions (MJCF + TOML). See docs/scene_convention.md."""
