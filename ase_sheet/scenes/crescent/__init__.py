"""The crescent scene (paper Sec. III): parameters, starts, lattice transfer,
classification, measurements and the amplitude search."""

from .measure import PUSH, CrescentCheck, check_crescent, has_sharp_tip, x_mirror_nodes
from .profile import DeformationAngle, deformation_angle, symmetry_line
from .report import LATTICE_WIDTH, analyze, write_figures
from .scene import MIN_SIDE, REFERENCE, CrescentScene, scaled_amplitude
from .shortcuts import crescent, find_amplitude, set_amplitude, set_scene
from .start import cone_guess, dents
from .transfer import SIMILARITY_AMPLITUDE, prolong, restrict, similar_scene

__all__ = [
    "LATTICE_WIDTH", "MIN_SIDE", "PUSH", "REFERENCE", "SIMILARITY_AMPLITUDE",
    "CrescentCheck", "CrescentScene", "DeformationAngle", "analyze", "check_crescent",
    "cone_guess", "crescent", "deformation_angle", "dents", "find_amplitude",
    "has_sharp_tip", "prolong", "restrict", "scaled_amplitude", "set_amplitude",
    "set_scene", "similar_scene", "symmetry_line", "write_figures", "x_mirror_nodes",
]
