"""Importers of grasp data sets into semgrasp-env grasp files and registered objects.

- :mod:`semgrasp_env.importers.dgrasp`: D-Grasp's DexYCB label files (real human grasps of
  YCB objects), ``semgrasp-env import dgrasp``.
"""

from semgrasp_env.importers.dgrasp import (
    DGRASP_OBJECTS,
    DGraspImport,
    convert_dgrasp_labels,
    import_dgrasp,
    object_name,
    read_dgrasp_labels,
)

__all__ = [
    "DGRASP_OBJECTS",
    "DGraspImport",
    "convert_dgrasp_labels",
    "import_dgrasp",
    "object_name",
    "read_dgrasp_labels",
]
