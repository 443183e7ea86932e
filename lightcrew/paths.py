"""Where bundled assets, scenes and missions live, however the package is installed."""

from importlib.resources import files
from pathlib import Path


def assets_dir() -> Path:
    """Folder of bundled robot models (``assets/`` in the repository)."""
    return Path(str(files("lightcrew.assets")))


def scenes_dir() -> Path:
    """Folder of bundled scenes (``scenes/`` in the repository)."""
    return Path(str(files("lightcrew.scenes")))


def quadrotor_xml(variant: str) -> Path:
    """MJCF of the x500-class airframe; ``variant`` is ``"camera"`` or ``"light"``."""
    if variant not in ("camera", "light"):
        raise ValueError(f"unknown airframe variant {variant!r}: use 'camera' or 'light'")
    return assets_dir() / "quadrotor" / f"x500_{variant}.xml"


def default_mission() -> Path:
    """The bundled default mission: the Saint Nicholas tour."""
    return scenes_dir() / "saint_nicholas" / "missions" / "tour.toml"
