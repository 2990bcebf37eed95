from setuptools import find_packages, setup

package_name = "contibot_model"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="contibot developers",
    maintainer_email="contibot@example.com",
    description=("The continuum robot's model, free of ROS: three-module Lagrangian dynamics, "
                 "integrators, compiled kernels, the stepping plant, disturbance and actuator models"),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": []},
)
