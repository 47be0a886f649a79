"""Package discovery (metadata lives in pyproject.toml).

The top-level ``assets/`` folder ships inside the wheel as ``semgrasp_env/assets``; the
packages themselves are found automatically so new subpackages are never left out.
"""

from setuptools import find_packages, setup

setup(
    packages=[
        *find_packages(include=["semgrasp_env*", "retarget*", "policies*"]),
        "semgrasp_env.assets",
    ],
    package_dir={"semgrasp_env.assets": "assets"},
)
