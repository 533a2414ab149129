"""Where the package's data lies: config/ of the source tree, else the installed share/.

PACKAGE_ROOT is the tray_transport package folder; CONFIG_DIR the folder of the robot
configuration, URDF, parameter and protocol files.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_ROOT = Path(__file__).resolve().parent


def _config_dir() -> Path:
    """config/ of the source tree (editable installs), else the installed share/tray_transport/config."""
    source = PACKAGE_ROOT.parent / "config"
    if (source / "ur5e.yaml").exists():
        return source
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory("tray_transport")) / "config"


CONFIG_DIR = _config_dir()

DEFAULT_ROBOT_CONFIG = CONFIG_DIR / "ur5e.yaml"

DEFAULT_URDF = CONFIG_DIR / "ur5e_tray.urdf"

DEFAULT_COLLECTION_GRID = CONFIG_DIR / "collection.yaml"
