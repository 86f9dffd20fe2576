"""pytest setup: tests run against the built workspace (ros_ws/install, put on
the path by `make test`); when a package is not installed (ROS-free unit tests
run straight from a checkout) its source directory is used instead."""
import importlib.util
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
for pkg in ("tdcqp_core", "hexa_sim", "tdcqp_nmpc", "tdcqp_inner", "tdcqp_bringup", "tdcqp_bench"):
    if importlib.util.find_spec(pkg) is None:
        sys.path.insert(0, str(SRC / pkg))
