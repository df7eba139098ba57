"""The package's version, for --version: the installed distribution's, else the source tree's."""
from __future__ import annotations

from importlib import metadata

import humanoid_gait

DISTRIBUTION = "humanoid_gait"


def package_version() -> str:
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:     # a source checkout on PYTHONPATH, not installed
        return humanoid_gait.__version__
