"""The distribution ships every Python package and every bundled file type the code reads."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]


def test_every_package_folder_is_listed() -> None:
    listed = set(SETUPTOOLS["packages"])
    for package, folder in SETUPTOOLS["package-dir"].items():
        for init in (ROOT / folder).rglob("__init__.py"):
            relative = init.parent.relative_to(ROOT / folder)
            dotted = ".".join((package, *relative.parts))
            assert dotted in listed, f"{dotted} ({init.parent}) is missing from packages"


def test_every_bundled_file_type_is_package_data() -> None:
    for package in ("lightcrew.assets", "lightcrew.scenes"):
        folder = ROOT / SETUPTOOLS["package-dir"][package]
        patterns = SETUPTOOLS["package-data"][package]
        suffixes = {pattern.rsplit(".", 1)[-1] for pattern in patterns}
        for path in folder.rglob("*"):
            if (
                path.is_file()
                and path.suffix not in (".py", ".pyc")
                and "__pycache__" not in path.parts
            ):
                assert path.suffix.lstrip(".") in suffixes, f"{path} would not be installed"
