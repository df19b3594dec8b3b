"""The scene protocol: a sheet, its supports and loads, as a frozen dataclass of
parameters with the few methods every study and the CLI call.

A scene is written, never edited into the core: subclass :class:`Scene` as a frozen
dataclass whose fields are its parameters (lattice units: a = 1, k = 1 unless set),
write :meth:`Scene.build` (a fresh sheet, ready to relax) and :meth:`Scene.terms`
(its external terms), and decorate it with :func:`register_scene`.  Everything else
has a generic default a scene may override:

* :meth:`Scene.apply` moves existing atoms to this scene's parameters in place (the
  start of a continuation step: positions kept, calculator and record updated);
* :meth:`Scene.check` says whether a relaxed state is the intended one;
* :meth:`Scene.measure` returns its measurements (JSON-ready), :meth:`Scene.record`
  the flat key-value pairs a study store lists, :meth:`Scene.quantity` one measured
  number a series can hold at a target (:data:`Scene.targets`);
* :meth:`Scene.create` builds the parameters from user input (defaults that depend on
  other parameters, cross-checks), which is what the CLI calls.

The record of a scene travels with its atoms: ``atoms.info["scene"]`` names the class
(name, module, class) and ``atoms.info[scene.name]`` holds :meth:`Scene.todict`;
:func:`scene_of` rebuilds the scene in a fresh process (importing the module where
:mod:`ase_sheet.trust` allows).
"""

from __future__ import annotations

import importlib
import math
import typing
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, ClassVar, TypeVar

from ase import Atoms

from ..analysis.state import state_summary
from ..calculator import SheetCalculator
from ..faults import SettingError
from ..trust import env_modules, named_module

_SCENES: dict[str, type[Scene]] = {}
S = TypeVar("S", bound="Scene")

#: Entry-point group (and the environment variable ASE_SHEET_SCENES, a comma-separated
#: list of modules) through which packages outside ase_sheet offer scenes to the CLI.
ENTRY_POINTS = "ase_sheet.scenes"


def register_scene(cls: type[S]) -> type[S]:
    """Class decorator: offer a :class:`Scene` subclass under ``cls.name`` (the CLI
    subcommand and the ``atoms.info`` key)."""
    if not (isinstance(cls, type) and issubclass(cls, Scene)):
        raise TypeError(f"{cls!r} is not a Scene subclass")
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"{cls.__name__}.name must be an identifier, got {name!r}")
    other = _SCENES.get(name)
    if other is not None and (other.__module__, other.__qualname__) != (
            cls.__module__, cls.__qualname__):
        raise ValueError(f"scene name {name!r} is taken by {other.__module__}.{other.__name__}")
    _SCENES[name] = cls
    return cls


def load_plugins() -> None:
    """Import the modules that offer scenes: entry points of group ``ase_sheet.scenes``
    and the modules the user names (``ASE_SHEET_MODULES``, ``ASE_SHEET_SCENES``);
    ValueError naming one that cannot be imported."""
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINTS):
        ep.load()
    for mod in env_modules():
        if not all(part.isidentifier() for part in mod.split(".")):
            raise SettingError(f"ASE_SHEET_MODULES / ASE_SHEET_SCENES name {mod!r}, which "
                               "is not an absolute module name (such as mypkg.scenes)")
        try:
            importlib.import_module(mod)
        except Exception as exc:  # its own error, a syntax error, a missing module
            raise SettingError(f"ASE_SHEET_MODULES / ASE_SHEET_SCENES name {mod!r}, which "
                               f"cannot be imported ({type(exc).__name__}: {exc})") from exc


def registered_scenes() -> dict[str, type[Scene]]:
    """Name -> Scene class for every scene imported so far."""
    return dict(_SCENES)


def scene_class(name: str, module: str | None = None) -> type[Scene]:
    """The registered scene called ``name``; if it is not registered yet, its
    ``module`` is imported where :mod:`ase_sheet.trust` allows (a file never chooses
    what code runs)."""
    if not isinstance(name, str):
        raise ValueError(f"a scene name must be a string, got {name!r}")
    if name not in _SCENES and module:
        named_module(module, f"scene {name!r}")
    if name not in _SCENES:
        known = ", ".join(sorted(_SCENES)) or "none"
        raise ValueError(f"no scene {name!r} is registered (known: {known})")
    return _SCENES[name]


def parameter(default: Any = None, help: str = "", minimum: float | None = None,
              exclusive: bool = True, choices: tuple | None = None,
              default_text: str | None = None) -> Any:
    """A scene parameter: a dataclass field whose ``help`` (with its unit), lower bound
    (``exclusive``: strictly above it) and ``choices`` the CLI turns into a validated
    option, and :meth:`Scene.validate` checks for every other caller.
    ``default_text``: the default as the CLI shows it, when :meth:`Scene.create`
    derives it (e.g. "side/2")."""
    meta = {"help": help, "minimum": minimum, "exclusive": exclusive, "choices": choices,
            "default_text": default_text}
    return field(default=default, metadata=meta)


class ParameterError(ValueError):
    """A scene parameter out of range; ``parameter`` names it (the CLI option)."""

    def __init__(self, parameter: str, message: str):
        super().__init__(message)
        self.parameter = parameter


@dataclass
class SceneCheck:
    """Whether a state is the scene's intended one.

    ``ok``: it is.  ``branch``: it is not, but it is still this scene's sheet on
    another branch (e.g. a crescent scene that relaxed to a smooth, tipless bend):
    a continuation may step back and retry; a state that is neither (the sheet
    escaped its supports) cannot be measured at all.  ``details``: JSON-ready facts
    behind the verdict.
    """

    ok: bool
    message: str
    branch: bool = False
    details: dict = field(default_factory=dict)

    def todict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Target:
    """A measured quantity a series can hold by adjusting one positive parameter.

    The solver (:func:`ase_sheet.scenes.target.hold`) steps ``parameter`` by secants
    in (log parameter, ``transform(quantity)``), starting from the slope ``slope``,
    until the quantity is within ``tol`` (the default tolerance) of its target; a
    measured slope not above ``min_slope`` is not trusted (the last one is kept).
    ``transform``: a module-level function (picklable), None for the identity.
    """

    parameter: str
    slope: float
    tol: float
    transform: Callable[[float], float] | None = None
    min_slope: float = 1e-3
    help: str = ""
    #: open interval of values the quantity can take (None: any finite value)
    bounds: tuple | None = None
    #: transform(q1) - transform(q0) written as one function of (q1, q0) where that is
    #: the better-conditioned form (e.g. log(g1 / g0)); None: the plain difference
    difference: Callable[[float, float], float] | None = None

    def dy(self, q1: float, q0: float) -> float:
        """transform(q1) - transform(q0)."""
        if self.difference is not None:
            return self.difference(q1, q0)
        return self.y(q1) - self.y(q0)

    def y(self, value: float) -> float:
        return value if self.transform is None else self.transform(value)


@dataclass(frozen=True)
class Scene(ABC):
    """Base class of scenes: subclass as ``@register_scene @dataclass(frozen=True)``."""

    #: the CLI subcommand and ``atoms.info`` key
    name: ClassVar[str] = ""
    #: one line for ``ase-sheet --help``
    summary: ClassVar[str] = ""
    #: parameters that are scales: continuation steps and midpoints go geometrically
    log_parameters: ClassVar[frozenset] = frozenset()
    #: start states :meth:`build` accepts (the first is the default)
    starts: ClassVar[tuple] = ("flat",)
    #: quantities a series may hold (name -> Target)
    targets: ClassVar[dict] = {}
    #: parameters :meth:`apply` moves a state to in place (the calculator's and the
    #: terms': a load, a thickness, a potential's position).  A study continuing along
    #: any other parameter builds the sheet anew and carries the free coordinates over
    #: (:func:`~.continuation.continued`): what :meth:`build` alone sets (a boundary
    #: displacement, a twist) is never silently kept from the last point.
    in_place: ClassVar[frozenset] = frozenset()
    #: coarser levels a cold start relaxes first by default (:mod:`.multilevel`;
    #: needs :meth:`coarser` and :meth:`prolong`)
    coarse_levels: ClassVar[int] = 0
    #: Newton options (:func:`~ase_sheet.relaxation.relax`) for this scene relaxed as a
    #: coarser level of a cold start, where it is a start, not a result
    coarse_options: ClassVar[dict] = {}

    # ---- what a scene writes -------------------------------------------------------
    @abstractmethod
    def build(self, start: str | None = None) -> Atoms:
        """A fresh sheet of this scene, ready to relax: positions (the ``start``),
        constraints, and the calculator and record set by :meth:`apply`."""

    @abstractmethod
    def terms(self) -> list:
        """The external terms (:class:`~ase_sheet.terms.ExternalTerm`) of this scene."""

    # ---- generic defaults ------------------------------------------------------------
    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Check every parameter against its declared bounds and choices
        (:class:`ParameterError` naming it); scenes add cross-checks by extending this."""
        for f in fields(self):
            value = getattr(self, f.name)
            meta = f.metadata
            if value is None:
                continue
            if meta.get("choices") and value not in meta["choices"]:
                raise ParameterError(f.name, f"{self.name}: {f.name} must be one of "
                                     f"{meta['choices']}, got {value!r}")
            lo = meta.get("minimum")
            if lo is not None:
                bad = isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and (value > lo if meta.get("exclusive", True)
                                              else value >= lo))
                if bad:
                    rel = ">" if meta.get("exclusive", True) else ">="
                    raise ParameterError(f.name, f"{self.name}: {f.name} must be a number "
                                         f"{rel} {lo:g}, got {value!r}")

    @classmethod
    def create(cls, **given) -> Scene:
        """The scene from user input: ``None`` values take the defaults."""
        return cls(**{k: v for k, v in given.items() if v is not None})

    def calculator_kwargs(self) -> dict:
        """Keyword arguments of this scene's :class:`SheetCalculator` (``k``,
        ``thickness`` or ``J``, and ``potentials``); by default ``k`` and ``thickness``
        from the fields of those names (when the scene has them)."""
        kw: dict = {"potentials": self.terms()}
        for key in ("k", "thickness", "J"):
            if any(f.name == key for f in fields(self)):
                kw[key] = getattr(self, key)
        return kw

    def apply(self, atoms: Atoms) -> None:
        """Move ``atoms`` to this scene's parameters in place: positions kept, the
        calculator updated (its results discarded) or built, the record rewritten."""
        kw = self.calculator_kwargs()
        if isinstance(atoms.calc, SheetCalculator):
            atoms.calc.set(**kw)
        else:
            atoms.calc = SheetCalculator(**kw)
        self.write_info(atoms)

    def write_info(self, atoms: Atoms) -> None:
        cls = type(self)
        atoms.info["scene"] = {"name": self.name, "module": cls.__module__,
                               "class": cls.__qualname__}
        atoms.info[self.name] = self.todict()

    def check(self, atoms: Atoms, **options) -> SceneCheck:
        """Whether ``atoms`` is this scene's intended state (default: any state is)."""
        # the CLI prints "<scene>: <message>": the name is not repeated here
        return SceneCheck(True, "no check defined (any state is accepted)")

    def measure(self, atoms: Atoms, **options) -> dict:
        """Measurements of a relaxed state (JSON-ready; keys starting with "_" hold
        objects for figures and are not stored).  Default: convergence and energies
        (:func:`~ase_sheet.analysis.state.state_summary`)."""
        return state_summary(atoms, self.todict())

    def ok(self, measurements: dict) -> bool:
        """Whether a measured state is measurable as this scene's (default: yes)."""
        return True

    def quantity(self, atoms: Atoms, name: str, **options) -> float:
        """One measured number (for a :class:`Target`); default: ``measure()[name]``."""
        value = self.measure(atoms, **options).get(name)
        if not isinstance(value, (int, float)):
            raise ValueError(f"{self.name}: no scalar measurement {name!r}")
        return float(value)

    def record(self, measurements: dict) -> dict:
        """Flat key-value pairs for a store row (numbers, strings, booleans): by
        default the energy split."""
        split = measurements.get("state", {}).get("energy_split", {})
        return {f"E_{k}": float(v) for k, v in split.items()}

    def describe(self, measurements: dict) -> list[str]:
        """Lines the CLI prints about a measured state, after the check's message
        (default: none beyond the energies)."""
        return []

    def advice(self) -> str:
        """What to set where this scene's defaults may not make a working scene (the CLI
        says it when a state escapes the scene); default: nothing."""
        return ""

    def headline(self, measurements: dict) -> str:
        """The measurement a progress line shows (default: none)."""
        return ""

    def estimated_nodes(self) -> float | None:
        """The node count of this scene's sheet, from its parameters alone (no mesh is
        built): what the CLI checks against the memory budget before any work.  None
        (default): unknown, and only the mesh builders' own check applies."""
        return None

    def coarser(self) -> Scene | None:
        """The same physical scene on a lattice of twice the spacing (a multilevel
        start's coarser level, :mod:`.multilevel`), or None where there is none."""
        return None

    def prolong(self, coarse: Atoms) -> Atoms:
        """This scene's sheet (constraints, calculator, record as :meth:`build` makes
        them) with positions carried over from a state of :meth:`coarser`."""
        raise NotImplementedError(f"{self.name}: no prolongation from a coarser scene")

    def refined(self, measurements: dict) -> Scene | None:
        """The same physical scene on a sheet finer where the measured state needs it
        (its :meth:`prolong` carries this scene's states onto it), or None (default:
        no adaptive refinement).  :func:`~.adaptive.adapt` calls it."""
        return None

    def figures(self, measurements: dict, stem) -> list[str]:
        """PNG files drawn from :meth:`measure`'s output next to ``stem``; default none."""
        return []

    # ---- parameters --------------------------------------------------------------------
    def todict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Scene:
        """The scene a :meth:`todict` describes (keys that are not fields are ignored:
        derived values such as J ride along for readers)."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})

    def replace(self: S, **changes) -> S:
        return replace(self, **changes)

    @classmethod
    def parameters(cls) -> dict:
        """Field name -> (type, default, metadata) for every parameter."""
        hints = typing.get_type_hints(cls)
        return {f.name: (hints.get(f.name, Any), f.default, dict(f.metadata))
                for f in fields(cls)}


def scene_of(atoms: Atoms) -> Scene:
    """The scene recorded with ``atoms`` (``atoms.info["scene"]``; a state stored
    before that record existed is found by its scene key, e.g. ``"crescent"``)."""
    rec = atoms.info.get("scene")
    if isinstance(rec, dict) and "name" in rec:
        cls = scene_class(rec["name"], rec.get("module"))
    else:
        names = [n for n in _SCENES if n in atoms.info]
        if len(names) != 1:
            raise ValueError("these atoms carry no scene record (atoms.info['scene'])")
        cls = _SCENES[names[0]]
    params = atoms.info.get(cls.name)
    if not isinstance(params, dict):
        raise ValueError(f"atoms.info has no {cls.name!r} parameters")
    return cls.from_dict(params)
