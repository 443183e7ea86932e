"""Generators of the bundled church scenes: meshes (OBJ) and scene MJCF, deterministic.

Run ``python tools/generate_scenes.py`` from the repository root; the outputs are committed.
"""
