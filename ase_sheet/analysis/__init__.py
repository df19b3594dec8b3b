"""Measurements on relaxed sheets (paper Sec. IV.A).

* :mod:`.curvature` — curvature tensor per triangle (6-point quadratic fit);
* :mod:`.profile` — the line of symmetry and the deformation angle beta;
* :mod:`.crescent` — curvature profile, width, stretching map share, crescent radius;
* :mod:`.report` — :func:`~.report.analyze` (all of it, JSON-ready) and figures.
"""

from .profile import DeformationAngle, deformation_angle, symmetry_line

__all__ = ["DeformationAngle", "deformation_angle", "symmetry_line"]
