"""Bundled robot models (MJCF). Scenes attach them; see lightcrew.paths."""
