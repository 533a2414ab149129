"""ament_python package tray_transport; installs node executables under lib/tray_transport."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "tray_transport"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, PACKAGE + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml") + glob("config/*.urdf") + glob("config/*.xml")),
        ("share/" + PACKAGE + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="tray_transport developers",
    maintainer_email="tray-transport@example.com",
    description="Fast non-prehensile tray transport with acoustically learned friction constraints.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "mock_ur5e_driver_node = tray_transport.ros.mock_ur5e_driver_node:main",
            "planner_node = tray_transport.ros.planner_node:main",
            "trainer_node = tray_transport.ros.trainer_node:main",
            "slip_detector_node = tray_transport.ros.slip_detector_node:main",
            "mic_capture_node = tray_transport.ros.mic_capture_node:main",
            "transport_executor_node = tray_transport.ros.transport_executor_node:main",
            "view_node = tray_transport.ros.view_node:main",
            "tray-transport = tray_transport.apps.cli:main",
        ],
    },
)
