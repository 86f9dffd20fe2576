"""Finding and reading the packages' configuration files.

Installed: files are under share/<pkg>/ (ament index).  From a source tree
(ROS-free unit tests): src/<pkg>/<relpath>.
"""
from __future__ import annotations

import copy
import functools
import os
from pathlib import Path

import yaml

#: libyaml's parser where PyYAML has it: the same documents (the same SafeConstructor and
#: resolver), ~5x faster; YAML parsing was the largest part of a flight's start-up
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

_SRC = Path(__file__).resolve().parents[2]  # .../src when run from the source tree


def share_file(package: str, relpath: str) -> Path:
    """Absolute path of `relpath` in `package`'s share directory (or source tree)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            p = Path(get_package_share_directory(package)) / relpath
            if p.exists():
                return p
        except (PackageNotFoundError, OSError):  # not installed, or no AMENT_PREFIX_PATH
            pass
    except ImportError:  # plain Python without ROS: source tree only
        pass
    p = _SRC / package / relpath
    if p.exists():
        return p
    raise FileNotFoundError(f"{relpath} not found in package {package} (share dir or {_SRC / package})")


def safe_load(stream):
    """yaml.safe_load (by libyaml where available)."""
    return yaml.load(stream, Loader=_LOADER)


def load_yaml(path: str | Path) -> dict:
    """The mapping of a YAML file (a fresh copy: callers may change it).  A file is parsed once
    per process and content (path, mtime, size): a sweep's worker reads the same files for
    every flight."""
    st = os.stat(path)
    data = _parsed(str(path), st.st_mtime_ns, st.st_size)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping at top level")
    return copy.deepcopy(data)


@functools.lru_cache(maxsize=128)
def _parsed(path: str, mtime_ns: int, size: int):
    with open(path) as f:
        return safe_load(f)


def ros_parameters(path: str | Path, node_name: str | None = None) -> dict:
    """The `ros__parameters` mapping of a ROS 2 params file (for ROS-free use).

    Takes the `/**` block and, if given, the blocks `node_name` and `/**/node_name`
    (the form that matches the node in any namespace), later ones winning.
    """
    data = load_yaml(path)
    params: dict = {}
    for key in ("/**", node_name, node_name and f"/**/{node_name}"):
        if key and key in data:
            params.update(data[key].get("ros__parameters", {}))
    return params
