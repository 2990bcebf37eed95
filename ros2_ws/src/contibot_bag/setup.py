
from glob import glob

from setuptools import find_packages, setup

package_name = "contibot_bag"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ['py.typed']},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="contibot developers",
    maintainer_email="contibot@example.com",
    description=("Bags in rosbag2's MCAP layout: the format (write, read, check, recover), the"
                 " recorder and player nodes, and bag_cli."),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "recorder = contibot_bag.recorder_node:main",
            "player = contibot_bag.player_node:main",
            "bag_cli = contibot_bag.bag_cli:main",
        ],
    },
)
