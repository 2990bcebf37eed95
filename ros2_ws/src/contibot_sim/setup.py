from glob import glob

from setuptools import find_packages, setup

package_name = "contibot_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="contibot developers",
    maintainer_email="contibot@example.com",
    description=("The continuum robot's plant node (the model of contibot_model, paced in lockstep "
                 "or realtime) and the transport-fault relay"),
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "plant = contibot_sim.plant_node:main",
            "lossy_relay = contibot_sim.lossy_relay_node:main",
        ],
    },
)
