"""Message definitions for MCAP schemas in the rosbag2 ``ros2msg`` format, and type hashes.

The schema of a type ``pkg/msg/Type`` is the text of its installed ``share/pkg/msg/Type.msg``
followed, for each dependency once (depth first, in field order, as rosbag2's
``LocalMessageDefinitionSource`` does), by ``\\n``, a line of 80 ``=``, ``MSG: dep_pkg/DepType``
and the dependency's text. The type hash (``RIHS01_…``, the ``topic_type_hash`` channel metadata
of rosbag2 in Jazzy) is read from the ``share/pkg/msg/Type.json`` type description that rosidl
installs next to the ``.msg`` file. Pure Python: only ``ament_index_python`` is needed.
"""

from __future__ import annotations

import functools
import json
import re
from pathlib import Path

DELIMITER = "=" * 80
PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
})
_ARRAY = re.compile(r"\[[^\]]*\]$")
_BOUND = re.compile(r"<=\d+$")


def split_type(type_name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` → ``(pkg, Type)``."""
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f"not a message type name: {type_name!r}")


def full_name(type_name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` → ``pkg/msg/Type`` (the MCAP schema name)."""
    pkg, name = split_type(type_name)
    return f"{pkg}/msg/{name}"


def _share(pkg: str) -> Path:
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory(pkg))


def msg_file(type_name: str) -> Path:
    """Installed ``.msg`` file of ``type_name``."""
    pkg, name = split_type(type_name)
    return _share(pkg) / "msg" / f"{name}.msg"


@functools.cache
def msg_text(type_name: str) -> str:
    """Text of the installed ``.msg`` file (unchanged)."""
    return msg_file(type_name).read_text()


def dependencies(text: str, pkg: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text, in field order, as ``dep_pkg/DepType``."""
    out: list[str] = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        ftype = line.split()[0]
        ftype = _BOUND.sub("", _ARRAY.sub("", ftype))
        if ftype in PRIMITIVES:
            continue
        if "/" in ftype:
            dpkg, dname = split_type(ftype)
        elif ftype == "Header":
            dpkg, dname = "std_msgs", "Header"
        else:
            dpkg, dname = pkg, ftype
        dep = f"{dpkg}/{dname}"
        if dep not in out:
            out.append(dep)
    return out


@functools.cache
def message_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text of ``type_name`` (rosbag2 format, see the module docstring)."""
    pkg, name = split_type(type_name)
    root = f"{pkg}/{name}"
    parts = [msg_text(root)]
    seen = {root}

    def visit(tname: str) -> None:
        tpkg, _ = split_type(tname)
        for dep in dependencies(msg_text(tname), tpkg):
            if dep in seen:
                continue
            seen.add(dep)
            parts.append(f"\n{DELIMITER}\nMSG: {dep}\n{msg_text(dep)}")
            visit(dep)

    visit(root)
    return "".join(parts)


def split_definition(text: str) -> tuple[str, dict[str, str]]:
    """Inverse of :func:`message_definition`: ``(root text, {dep: text})``."""
    chunks = text.split(f"\n{DELIMITER}\n")
    deps: dict[str, str] = {}
    for chunk in chunks[1:]:
        head, _, body = chunk.partition("\n")
        if not head.startswith("MSG: "):
            raise ValueError(f"dependency section without 'MSG: ' line: {head!r}")
        deps[head[5:].strip()] = body
    return chunks[0], deps


@functools.cache
def type_hash(type_name: str) -> str:
    """``RIHS01_…`` hash of ``type_name`` from its installed type description, '' if none."""
    pkg, name = split_type(type_name)
    path = _share(pkg) / "msg" / f"{name}.json"
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return ""
    want = f"{pkg}/msg/{name}"
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == want:
            return str(entry.get("hash_string", ""))
    return ""


def python_type(type_name: str) -> type:
    """The generated Python class of ``type_name`` (``importlib`` of ``pkg.msg``)."""
    import importlib

    pkg, name = split_type(type_name)
    return getattr(importlib.import_module(f"{pkg}.msg"), name)
