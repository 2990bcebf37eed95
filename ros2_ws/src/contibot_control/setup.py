from glob import glob

from setuptools import find_packages, setup

package_name = "contibot_control"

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
    description="Controllers, reference generator and controller manager for contibot",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "pd_controller = contibot_control.controller_node:main_pd",
            "smc_controller = contibot_control.controller_node:main_smc",
            "pd_fsmc_controller = contibot_control.controller_node:main_pd_fsmc",
            "ctc_controller = contibot_control.controller_node:main_ctc",
            "reference = contibot_control.reference_node:main",
            "controller_manager = contibot_control.manager_node:main",
        ],
    },
)
