"""Measurements on any sheet, any mesh (no scene knowledge here).

* :mod:`.curvature` — curvature tensor per triangle (quadratic fit over neighbours);
* :mod:`.fields` — node areas, energy densities, bands, line profiles, meshio export;
* :mod:`.state` — :func:`~.state.load_state`: a stored state with a live calculator.

A scene's own measurements live with the scene (e.g. the crescent's width, beta and
R_c in :mod:`ase_sheet.scenes.crescent`).
"""
