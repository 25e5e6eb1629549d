"""Build script for the drillstring_twin ament_python package.

Runtime dependencies are deliberately not listed in ``install_requires``: on a ROS 2
install they come from rosdep (package.xml), on a machine without ROS from the pinned
files in ``requirements/``.
"""

import os
from glob import glob
from xml.etree import ElementTree

from setuptools import find_packages, setup

PACKAGE_NAME = "drillstring_twin"
HERE = os.path.dirname(os.path.abspath(__file__))


def _package_xml(tag: str) -> str:
    """Text of a top-level element of package.xml (the single source of the metadata)."""
    element = ElementTree.parse(os.path.join(HERE, "package.xml")).getroot().find(tag)
    if element is None or element.text is None:
        raise RuntimeError(f"package.xml has no <{tag}>")
    return " ".join(element.text.split())


def _files(pattern: str) -> list[str]:
    """Regular, non-hidden files matching ``pattern`` (an empty list for an empty dir)."""
    return sorted(
        path
        for path in glob(pattern)
        if os.path.isfile(path) and not os.path.basename(path).startswith(".")
    )


SHARE = os.path.join("share", PACKAGE_NAME)
_data_files = [
    ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
    (SHARE, ["package.xml"]),
    (os.path.join(SHARE, "config"), _files("config/*.yaml")),
    (os.path.join(SHARE, "config", "scenarios"), _files("config/scenarios/*.yaml")),
    (os.path.join(SHARE, "config", "rigs"), _files("config/rigs/*.yaml")),
    (os.path.join(SHARE, "config", "boundaries"), _files("config/boundaries/*")),
    (os.path.join(SHARE, "config", "foxglove"), _files("config/foxglove/*.json")),
]

setup(
    name=PACKAGE_NAME,
    version=_package_xml("version"),
    description=_package_xml("description"),
    maintainer="drillstring_twin developers",
    maintainer_email="dev@drillstring-twin.invalid",
    license="Apache-2.0",
    python_requires=">=3.11",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[(target, files) for target, files in _data_files if files],
    install_requires=["setuptools"],
    # analysis sweeps on a Dask cluster (drillstring_twin.analysis.parallel)
    extras_require={"dask": ["dask[distributed]==2026.11.0"]},
    zip_safe=True,
    entry_points={
        "console_scripts": [
            "drillstring-twin = drillstring_twin.cli:main",
            "recorder = drillstring_twin.nodes.recorder:main",
            "simulator = drillstring_twin.nodes.simulator:main",
            "scenario = drillstring_twin.nodes.scenario:main",
            "advisor = drillstring_twin.nodes.advisor:main",
            "live_view = drillstring_twin.nodes.live_view:main",
        ],
    },
)
