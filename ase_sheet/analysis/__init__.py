"""Measurements on relaxed sheets (paper Sec. IV.A)."""

from .profile import DeformationAngle, deformation_angle, symmetry_line

__all__ = ["DeformationAngle", "deformation_angle", "symmetry_line"]
