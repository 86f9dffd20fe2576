"""pytest setup of every test folder (src/<pkg>/test/, tests/integration/): pytest loads this
file for each of them, from the repository root as from a package (`colcon test`), because
pytest.ini beside it makes this the rootdir.

The shared test modules (tests/support/: domains, oracles, capabilities) go on the path, also
on PYTHONPATH for the processes a test starts.  Tests run against the built workspace
(ros_ws/install, put on the path by `make test`); when a package is not installed (ROS-free
unit tests run straight from a checkout) its source directory is used instead."""
import importlib.util
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
SUPPORT = str(ROOT / "tests" / "support")
if SUPPORT not in sys.path:
    sys.path.insert(0, SUPPORT)
if SUPPORT not in os.environ.get("PYTHONPATH", "").split(os.pathsep):
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (SUPPORT, os.environ.get("PYTHONPATH")) if p)

SRC = ROOT / "src"
for pkg in ("tdcqp_core", "hexa_sim", "tdcqp_nmpc", "tdcqp_inner", "tdcqp_bringup", "tdcqp_bench"):
    if importlib.util.find_spec(pkg) is None:
        sys.path.insert(0, str(SRC / pkg))
