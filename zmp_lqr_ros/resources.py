"""Locate the package's installed share files (config, URDF, launch)."""

import os
from pathlib import Path
import sys

PACKAGE = 'zmp_lqr_ros'


def share_directory() -> Path:
    """Return the share directory: ament index, pip prefix, or source checkout."""
    if os.environ.get('AMENT_PREFIX_PATH'):
        try:
            from ament_index_python.packages import get_package_share_directory
            return Path(get_package_share_directory(PACKAGE))
        except (LookupError, OSError):
            pass  # not installed through colcon; try the other layouts
    prefix_share = Path(sys.prefix) / 'share' / PACKAGE
    if (prefix_share / 'config').is_dir():
        return prefix_share
    return Path(__file__).resolve().parent.parent


def config_path(name: str) -> Path:
    """Return the path of a file shipped in config/, e.g. 'planner.yaml'."""
    return share_directory() / 'config' / name


def urdf_path(name: str = 'atlas_like.urdf') -> Path:
    """Return the path of the robot model, preferring the installed share copy."""
    installed = share_directory() / 'urdf' / name
    if installed.is_file():
        return installed
    return Path(__file__).resolve().parent / 'robot' / name
