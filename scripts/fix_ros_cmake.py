"""Rewrite the build machine's Python paths in the ROS wheels' exported CMake targets.

The PyPI ROS 2 wheels export ``share/*/cmake/*rosidl_generator_py*Export.cmake`` files whose
INTERFACE_INCLUDE_DIRECTORIES name ``/opt/python/cpXY-cpXY/include/pythonX.Y`` and that
interpreter's numpy include directory. CMake's generate step fails on a machine without those
paths (SPEC.md §9), so they are replaced by this interpreter's own. Idempotent.
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

BUILD_PY = re.compile(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+")
BUILD_NUMPY = re.compile(
    r"/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/(_core/)?include"
)


def main() -> int:
    """Patch every exported CMake file under ``sys.prefix/share``; print how many changed."""
    py_include = sysconfig.get_paths()["include"]
    np_include = numpy.get_include()
    changed = 0
    for path in Path(sys.prefix, "share").glob("*/cmake/*.cmake"):
        text = path.read_text()
        if "/opt/python/" not in text:
            continue
        new = BUILD_NUMPY.sub(np_include, text)
        new = BUILD_PY.sub(py_include, new)
        if new != text:
            path.write_text(new)
            changed += 1
    print(f"fix_ros_cmake: {changed} CMake export file(s) rewritten to {py_include}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
