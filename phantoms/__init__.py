"""What the tissue is: the scene file, its objects and the acquisition zone.

Never imports dolfinx. ``load_scene`` reads and validates a JSON scene;
everything downstream receives the frozen dataclasses defined here.
"""

from phantoms.errors import SceneError, SceneWarning
from phantoms.load import load_scene, parse_scene
from phantoms.phantom import Background, GeomObject, Phantom
from phantoms.scene import FemSettings, Grid, ImagingSettings, OutFile, Scene, kpa_to_n_per_mm2
from phantoms.zone import AcquisitionZone, rotation_matrix

__all__ = [
    "AcquisitionZone",
    "Background",
    "FemSettings",
    "GeomObject",
    "Grid",
    "ImagingSettings",
    "OutFile",
    "Phantom",
    "Scene",
    "SceneError",
    "SceneWarning",
    "kpa_to_n_per_mm2",
    "load_scene",
    "parse_scene",
    "rotation_matrix",
]
