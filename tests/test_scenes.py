"""The scene protocol itself: parameters, apply, the registry."""

from dataclasses import dataclass

import pytest

from ase_sheet.scenes import (
    CrescentScene,
    ParameterError,
    Scene,
    register_scene,
    registered_scenes,
    scene_of,
)


def test_apply_moves_every_calculator_parameter_and_the_record():
    """A continuation step along k must reach the calculator (it was skipped once:
    a series over k would have relaxed the old k without a word)."""
    scene = CrescentScene(side=10, separation=5.0, amplitude=0.01)
    atoms = scene.build()
    e0 = atoms.get_potential_energy()
    moved = scene.replace(k=2.0, thickness=0.2)
    moved.apply(atoms)
    assert float(atoms.calc._k[0]) == 2.0
    assert atoms.calc.J[0] == pytest.approx(2.0 * 0.2**2 / 8)
    assert atoms.get_potential_energy() != e0
    assert scene_of(atoms) == moved and atoms.info["crescent"]["k"] == 2.0


def test_parameters_are_checked_and_named():
    with pytest.raises(ParameterError, match="thickness") as exc:
        CrescentScene(thickness=-1.0)
    assert exc.value.parameter == "thickness"
    with pytest.raises(ParameterError) as exc:
        CrescentScene(side=20, separation=25.0)
    assert exc.value.parameter == "separation"
    assert CrescentScene.create(side=20).separation == 10.0  # the CLI default side/2


def test_the_registry_refuses_a_second_scene_under_a_taken_name():
    @dataclass(frozen=True)
    class Other(Scene):
        name = "crescent"

        def build(self, start=None):
            raise NotImplementedError

        def terms(self):
            return []

    with pytest.raises(ValueError, match="taken"):
        register_scene(Other)
    assert registered_scenes()["crescent"] is CrescentScene
    with pytest.raises(TypeError):
        register_scene(int)


def test_a_parameters_minimum_is_exclusive_unless_asked_otherwise():
    """docs/guide/your_own_scene.md: ``minimum`` is strict by default; with
    ``exclusive=False`` the minimum itself is allowed."""
    from ase_sheet.scenes import ParameterError, Scene, parameter

    @dataclass(frozen=True)
    class Bounded(Scene):
        name = "bounded_test_scene"
        strict: float = parameter(1.0, "strictly positive", minimum=0.0)
        loose: float = parameter(1.0, "non-negative", minimum=0.0, exclusive=False)

        def build(self, start=None):  # pragma: no cover - never built
            raise NotImplementedError

        def terms(self):  # pragma: no cover
            return []

    assert Bounded.create(loose=0.0).loose == 0.0
    with pytest.raises(ParameterError, match="strict"):
        Bounded.create(strict=0.0)
