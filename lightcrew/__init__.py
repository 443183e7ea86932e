"""lightcrew: a MuJoCo testbed for a flying film crew (camera leader, light followers).

Importing this package selects MuJoCo's offscreen GL backend (``MUJOCO_GL=egl``) unless the
caller chose one already: MuJoCo reads the variable when it is first imported.
"""

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

# In a source checkout the subpackages (sim/, controllers/, evaluation/, assets/, scenes/) sit
# beside this folder (pyproject.toml maps them under `lightcrew`). When Python imports this
# folder straight from the checkout (cwd on sys.path), let it find them there too.
_checkout = Path(__file__).resolve().parent.parent
if (_checkout / "pyproject.toml").is_file() and (_checkout / "sim" / "__init__.py").is_file():
    __path__.append(str(_checkout))
