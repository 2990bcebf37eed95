from glob import glob

from setuptools import find_packages, setup

package_name = "contibot_viz"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ['py.typed', 'web/*']},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="contibot developers",
    maintainer_email="contibot@example.com",
    description=("Seeing the arm: ROS-free arm geometry, arm_markers node, Foxglove bridge with a"
                 " browser control panel, and animations from bags."),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "arm_markers = contibot_viz.markers_node:main",
            "foxglove_bridge = contibot_viz.bridge_node:main",
            "animate = contibot_viz.animate:main",
        ],
    },
)
