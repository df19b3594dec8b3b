"""Sheets as triangulations: the topology record, the hexagonal lattice, shapes cut
from it, and red-green refinement (lattice units, spacing a = 1 unless set).

Kept empty of imports so that reading a topology does not load the shapes' SciPy.
"""
