"""What the run and batch reports share: the Jinja2 environment, number formatting, relative
links, the atomic write and the versions of the machine that builds the page.

The pages are self-contained: every style and script is inline, every link is relative to the
report's folder (``quoted_path``), nothing is fetched from the network (the pages carry a
Content-Security-Policy that forbids it). Every value is escaped (Jinja2 autoescape): mission,
OoI and run names are user input.
"""

from __future__ import annotations

import functools
import importlib.metadata
import json
import math
import os
import platform
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from urllib.parse import quote

import jinja2

REPORT_NAME = "report.html"
"""File name of a report in its run or batch folder."""

REPORT_FILES = "report_files"
"""Sub-folder of derived images the report writes beside itself (frames, batch plots)."""

FAILED_MARK = "✘"
"""Text marker of a failed (lost) shot, shown with the ``failed`` CSS class wherever one appears:
never colour alone."""

OK_MARK = "✔"
MISSING = "—"

TEMPLATES = Path(__file__).resolve().parent / "report_templates"

VERSIONED_PACKAGES = ("lightcrew", "mujoco", "numpy", "casadi", "scipy", "pandas", "matplotlib")


def number(value: Any) -> float | None:
    """``value`` as a finite float, else None (null, NaN, text, bool)."""
    if value is None or isinstance(value, bool):
        return None
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if math.isfinite(out) else None


def fmt(value: Any, spec: str = ".2f", unit: str = "") -> str:
    """A number formatted with ``spec`` and ``unit``; ``—`` when not a finite number."""
    x = number(value)
    if x is None:
        return MISSING
    return f"{x:{spec}}{unit}"


def fmt_pct(fraction: Any, digits: int = 0) -> str:
    """A 0-1 fraction as a percentage (``—`` when missing)."""
    x = number(fraction)
    return MISSING if x is None else f"{100.0 * x:.{digits}f} %"


def quoted_path(relative: str | Path) -> str:
    """A relative path as a URL (each part percent-encoded: OoI and run names are user input)."""
    parts = Path(relative).parts
    return "/".join(quote(part, safe="") for part in parts)


@functools.cache
def environment() -> jinja2.Environment:
    """The one Jinja2 environment (cached: its templates are compiled once per process)."""
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATES)),
        autoescape=jinja2.select_autoescape(
            enabled_extensions=("html", "j2", "svg"), default_for_string=True, default=True
        ),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["fmt"] = fmt
    env.filters["pct"] = fmt_pct
    env.filters["url"] = quoted_path
    env.filters["tojson_text"] = lambda value: json.dumps(value, default=str, ensure_ascii=False)
    env.globals["FAILED_MARK"] = FAILED_MARK
    env.globals["OK_MARK"] = OK_MARK
    env.globals["MISSING"] = MISSING
    return env


def render(template: str, **context: Any) -> str:
    return environment().get_template(template).render(**context)


def write_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and ``os.replace``."""
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    temporary.write_text(text, encoding="utf-8")
    os.replace(temporary, path)
    return path


def _cpu_model() -> str | None:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as stream:
            for line in stream:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def build_machine() -> dict[str, Any]:
    """Versions and machine of the process building the report (not necessarily the flight's)."""
    versions = {}
    for name in VERSIONED_PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    versions["python"] = platform.python_version()
    return {
        "versions": versions,
        "machine": {
            "platform": platform.platform(),
            "cpu": _cpu_model(),
            "cores": os.cpu_count(),
            "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
        },
    }


def flat_items(value: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """``(dotted key, scalar)`` pairs of a nested mapping, for key/value tables."""
    if isinstance(value, Mapping):
        out: list[tuple[str, Any]] = []
        for key, item in value.items():
            out.extend(flat_items(item, f"{prefix}.{key}" if prefix else str(key)))
        return out
    if isinstance(value, list) and not all(isinstance(v, Mapping) for v in value):
        return [(prefix, ", ".join(str(v) for v in value))]
    if isinstance(value, list):
        out = []
        for index, item in enumerate(value):
            out.extend(flat_items(item, f"{prefix}[{index}]"))
        return out
    return [(prefix, value)]
