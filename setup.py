"""ament_python / pip build of hydro_iso.

Console scripts go to ``bin/`` (pip) or ``lib/hydro_iso/`` (colcon, via setup.cfg).  The node
executables are also installed as tiny shell shims under ``lib/hydro_iso/<name>`` so that
``ros2 run hydro_iso <name>`` finds them in both layouts.
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hydro_iso"
NODES = ["ground_emulator", "plant", "controller", "recorder", "player", "excitation"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
        (f"share/{PACKAGE}/config/cases", sorted(glob("config/cases/*.yaml"))),
        (f"share/{PACKAGE}/config/controllers", sorted(glob("config/controllers/*.yaml"))),
        (f"lib/{PACKAGE}", [f"resource/shims/{name}" for name in NODES]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hydro_iso maintainers",
    maintainer_email="hydro-iso@example.org",
    description="ROS 2 Jazzy emulation of an electro-hydraulic active vibration isolator",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "hydro-iso = hydro_iso.cli:main",
            *[f"hydro_iso_{name} = hydro_iso.nodes.{name}:main" for name in NODES],
        ],
    },
)
