"""Scenes: ready-to-relax sheets with their calculator, constraints and start state.

A scene builds only the nodes and terms it uses.
"""

from .crescent import CrescentScene, crescent

__all__ = ["CrescentScene", "crescent"]
