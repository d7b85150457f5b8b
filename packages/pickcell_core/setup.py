"""pickcell_core: an ament_python package that also installs with pip."""

from setuptools import find_packages, setup

PACKAGE = "pickcell_core"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"pickcell_core.sim": ["assets/*.urdf"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="pickcell maintainers",
    maintainer_email="maintainers@pickcell.dev",
    description="The simulated parcel-picking cell, without ROS.",
    license="Apache-2.0",
    python_requires=">=3.11",
)
