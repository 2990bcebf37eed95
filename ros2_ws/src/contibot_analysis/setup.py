
from setuptools import find_packages, setup

package_name = "contibot_analysis"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ['py.typed']},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="contibot developers",
    maintainer_email="contibot@example.com",
    description="Offline analysis of contibot runs: metrics, bag comparison and report, the batched robustness sweep.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "compare = contibot_analysis.compare:main",
            "sweep = contibot_analysis.sweep:main",
        ],
    },
)
