"""Maps the top-level folders of the repository onto the ``anticipate`` namespace.

``behaviors/`` installs as ``anticipate.behaviors``, ``perception/`` as ``anticipate.perception``
and so on, so the repository keeps the layout the specification asks for while the installed
package does not claim generic top-level names such as ``control`` or ``sim``.
"""

from pathlib import Path

from setuptools import find_packages, setup

ROOT = Path(__file__).parent
TOP_LEVEL = ["robot", "perception", "control", "behaviors", "trees", "sim", "app", "experiments", "testing"]

package_dir = {"anticipate": "anticipate"}
packages = ["anticipate"] + [f"anticipate.{p}" for p in find_packages(where="anticipate")]
for folder in TOP_LEVEL:
    package_dir[f"anticipate.{folder}"] = folder
    packages.append(f"anticipate.{folder}")
    packages += [f"anticipate.{folder}.{p}" for p in find_packages(where=folder)]

setup(package_dir=package_dir, packages=packages)
