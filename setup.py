"""Package discovery (metadata lives in pyproject.toml).

The top-level folders keep the layout the owner asked for, but install under the
``semgrasp_env`` namespace (top-level ``retarget`` and ``policies`` imports are too
generic for users' site-packages; PyPI already has a ``policies``):

- ``assets/``   -> ``semgrasp_env.assets``
- ``retarget/`` -> ``semgrasp_env.retarget``
- ``policies/`` -> ``semgrasp_env.policies``

Subpackages are found automatically so new ones are never left out.
"""

from setuptools import find_packages, setup

MOVED = {"retarget": "semgrasp_env.retarget", "policies": "semgrasp_env.policies"}


def _packages() -> list[str]:
    packages = find_packages(include=["semgrasp_env", "semgrasp_env.*"])
    for folder, name in MOVED.items():
        packages.append(name)
        packages += [f"{name}.{sub}" for sub in find_packages(folder)]
    return [*packages, "semgrasp_env.assets"]


setup(
    packages=_packages(),
    package_dir={"semgrasp_env.assets": "assets", **{v: k for k, v in MOVED.items()}},
)
