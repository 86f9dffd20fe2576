#!/usr/bin/env python3
"""Point the ros-jazzy wheels' exported CMake include dirs at this Python.

The wheels' share/*/cmake/export_*__rosidl_generator_pyExport.cmake files name
the include dirs of the machine they were built on (/opt/python/cp311-cp311/...).
Building a message package against them needs this Python's include dir and
numpy's.  Idempotent: re-run after any pip install of message wheels.
Usage: fix_venv_cmake.py PREFIX  (the venv root)
"""
import re
import sys
import sysconfig
from pathlib import Path

import numpy


def main() -> int:
    prefix = Path(sys.argv[1] if len(sys.argv) > 1 else sys.prefix)
    wanted = f'{sysconfig.get_paths()["include"]};{numpy.get_include()}'
    line = re.compile(r'INTERFACE_INCLUDE_DIRECTORIES "[^"]*(?:include/python3\.\d+)[^"]*"')
    changed = 0
    files = sorted(prefix.glob("share/*/cmake/export_*__rosidl_generator_pyExport.cmake"))
    for f in files:
        text = f.read_text()
        new = line.sub(f'INTERFACE_INCLUDE_DIRECTORIES "{wanted}"', text)
        if new != text:
            f.write_text(new)
            changed += 1
    print(f"fix_venv_cmake: {len(files)} export files, {changed} rewritten to {wanted}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
