"""xacro expansion without ROS: the `xacro` package from PyPI with a stand-in for ROS's
package index.

xacro resolves `$(find PKG)` through `ament_index_python` (ROS 2), which is not on PyPI. The
stand-in below answers `get_package_share_directory(PKG)` with the first directory named PKG
inside one of the `package_path` directories (as a colcon workspace's `share/` or a checkout of
the description packages lays them out), and raises `PackageNotFoundError` otherwise, naming the
directories searched. It is installed into `sys.modules` only for the expansion.
"""

from __future__ import annotations

import os
import sys
import types
from typing import Sequence

from millsim_refusal import ModelRefused


class PackageNotFoundError(KeyError):
    """The stand-in's answer for a package no directory of the package path holds."""


def _index_module(package_path: Sequence[str], missing: list[str]) -> types.ModuleType:
    """The stand-in module; every package it cannot find is appended to `missing` (xacro
    wraps the exception in its own, whose text repeats ours)."""

    def get_package_share_directory(name: str, print_warning: bool = True) -> str:
        del print_warning
        for directory in package_path:
            candidate = os.path.join(directory, name)
            if os.path.isdir(candidate):
                return candidate
        searched = ", ".join(package_path) or "no directory (robot.package_path is empty)"
        missing.append(
            f"package '{name}' of $(find {name}) is in none of: {searched}; "
            f"add the directory that holds the folder '{name}' to robot.package_path"
        )
        raise PackageNotFoundError(name)

    module = types.ModuleType("ament_index_python")
    packages = types.ModuleType("ament_index_python.packages")
    for target in (module, packages):
        target.get_package_share_directory = get_package_share_directory
        target.PackageNotFoundError = PackageNotFoundError
    module.packages = packages
    return module


def expand(path: str, package_path: Sequence[str], args: dict[str, str]) -> str:
    """The URDF text of the xacro file `path`, with `args` as its `xacro:arg` values.
    ModelRefused (one line) when xacro fails: a missing package, a bad argument, an XML error.
    """
    import xacro  # imported here: only xacro files need it

    missing: list[str] = []
    module = _index_module([str(p) for p in package_path], missing)
    saved = {name: sys.modules.get(name) for name in ("ament_index_python", "ament_index_python.packages")}
    sys.modules["ament_index_python"] = module
    sys.modules["ament_index_python.packages"] = module.packages
    try:
        document = xacro.process_file(str(path), mappings={str(k): str(v) for k, v in args.items()})
    except Exception as error:  # xacro raises XacroException, XML and IO errors alike
        if missing:
            raise ModelRefused(f"xacro: {missing[0]}") from None
        message = " ".join(str(error).split()) or type(error).__name__
        raise ModelRefused(f"xacro could not expand the file: {message}") from None
    finally:
        for name, previous in saved.items():
            if previous is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = previous
    return document.toprettyxml(indent="  ")
