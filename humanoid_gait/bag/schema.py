"""rosbag2-style `ros2msg` schema text, assembled from the `.msg` files shipped with the message packages.

The text is the type's own definition followed by every nested type once (depth first, in order of
first use), each introduced by a line of 80 '=' and `MSG: pkg/Type`, as rosbag2's MCAP storage writes it.
"""
from __future__ import annotations

import os
import re
import sys
from functools import lru_cache
from pathlib import Path

SEPARATOR = "=" * 80
PRIMITIVES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
}
_FIELD = re.compile(r"^\s*([A-Za-z_][\w/]*)(?:<=\d+)?(?:\[[^\]]*\])?\s+([A-Za-z_]\w*)(.*)$")


def _share_dirs() -> list[Path]:
    """Where `share/<pkg>/msg/*.msg` may live: ament prefixes, then this interpreter's prefixes, then
    the prefixes of the other environments on sys.path (a venv layered on another one: <prefix>/lib/
    pythonX.Y/site-packages)."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes += [sys.prefix, sys.base_prefix, "/opt/ros/jazzy"]
    prefixes += [str(Path(p).parents[2]) for p in sys.path
                 if Path(p).name == "site-packages" and Path(p).parent.name.startswith("python")]
    seen, dirs = set(), []
    for prefix in prefixes:
        share = Path(prefix) / "share"
        if share.is_dir() and share not in seen:
            seen.add(share)
            dirs.append(share)
    return dirs


@lru_cache(maxsize=None)
def msg_file(type_name: str) -> Path:
    """Path of the .msg file of 'pkg/Type' or 'pkg/msg/Type'."""
    pkg, name = _split(type_name)
    for share in _share_dirs():
        candidate = share / pkg / "msg" / f"{name}.msg"
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"no .msg file for {type_name} under {[str(d) for d in _share_dirs()]}")


def _split(type_name: str) -> tuple[str, str]:
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f"not a message type name: {type_name!r}")


def _dependencies(pkg: str, text: str) -> list[str]:
    """Nested message types used by the fields of one definition, as 'pkg/Type'."""
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        match = _FIELD.match(line)
        if not match or "=" in match.group(3):      # blank, comment or constant
            continue
        field_type = match.group(1)
        if field_type in PRIMITIVES:
            continue
        if field_type == "Header":
            field_type = "std_msgs/Header"
        elif "/" not in field_type:
            field_type = f"{pkg}/{field_type}"
        if field_type not in deps:
            deps.append(field_type)
    return deps


@lru_cache(maxsize=None)
def schema_text(type_name: str) -> str:
    """Full concatenated definition of 'pkg/msg/Type' (or 'pkg/Type')."""
    pkg, name = _split(type_name)
    root = msg_file(type_name).read_text()
    ordered: list[str] = []

    def visit(dep_pkg: str, text: str) -> None:
        for dep in _dependencies(dep_pkg, text):
            if dep not in ordered:
                ordered.append(dep)
                visit(dep.split("/")[0], msg_file(dep).read_text())

    visit(pkg, root)
    parts = [root.rstrip("\n")]
    for dep in ordered:
        parts.append(f"{SEPARATOR}\nMSG: {dep}\n{msg_file(dep).read_text().rstrip(chr(10))}")
    return "\n".join(parts) + "\n"


def ros_type_name(msg_class) -> str:
    """'pkg/msg/Type' of an rclpy message class."""
    module = msg_class.__module__.split(".")[0]
    return f"{module}/msg/{msg_class.__name__}"
