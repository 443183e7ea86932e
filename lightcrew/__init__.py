"""lightcrew: a MuJoCo testbed for a flying film crew (camera leader, light followers).

Importing this package selects MuJoCo's offscreen GL backend (``MUJOCO_GL=egl``) and one BLAS
thread (``OPENBLAS_NUM_THREADS=1``) unless the caller chose otherwise: MuJoCo and numpy read the
variables when they are first imported.
"""

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
# The MPC's small linear algebra runs fastest on one BLAS thread (several threads doubled its slow
# steps here), and batch workers would oversubscribe the cores; read when numpy is first imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"

# In a source checkout the subpackages (sim/, controllers/, evaluation/, assets/, scenes/) sit
# beside this folder (pyproject.toml maps them under `lightcrew`). When Python imports this
# folder straight from the checkout (cwd on sys.path), let it find them there too.
_checkout = Path(__file__).resolve().parent.parent
if (_checkout / "pyproject.toml").is_file() and (_checkout / "sim" / "__init__.py").is_file():
    __path__.append(str(_checkout))
