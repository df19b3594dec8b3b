"""SheetCalculator: the ASE face of the Seung–Nelson spring/hinge lattice."""

from __future__ import annotations

from typing import Any

import numpy as np
from ase import Atoms
from ase.calculators.calculator import Calculator, Parameters, all_changes

from .bonded.base import EMPTY
from .bonded.pattern import pattern_of
from .bonded.registry import bind_terms, bonded_parameters, energy_names, validate_bonded
from .faults import TermError, checked_positions, degenerate
from .material import J_from_thickness
from .mesh.lattice import Topology, same_sheet
from .terms import (
    ExternalTerm,
    check_terms,
    checked_couplings,
    coupling_matrix,
    external_energy_forces,
    stored_form,
    term_from_dict,
)

#: The lattice's own parameters; the bonded terms add theirs (``rest_angles``, ...).
CORE_PARAMETERS: dict[str, Any] = {
    "k": 1.0,
    "J": None,
    "thickness": None,
    "potentials": [],
    "rest_lengths": None,
}


def sheet_calculator(atoms: Atoms, what: str) -> SheetCalculator:
    """``atoms.calc`` if it is a :class:`SheetCalculator`, else ValueError saying that
    ``what`` (e.g. "lowest_modes") needs one and how to get it."""
    calc = atoms.calc
    if not isinstance(calc, SheetCalculator):
        got = "no calculator" if calc is None else f"a {type(calc).__name__}"
        raise ValueError(f"{what} needs atoms with a SheetCalculator, these have {got} "
                         "(ase_sheet.analysis.state.load_state(path) rebuilds it from a "
                         "stored state)")
    return calc


class SheetCalculator(Calculator):
    r"""Springs, dihedral bending and external terms on a triangulated sheet.

    .. math::

        E = \sum_{\rm bonds} \frac{k}{2}(|r_i - r_j| - \ell_{ij})^2
          + \sum_{\rm hinges} J (1 - \cos(\theta - \theta_0)) + \sum_{\rm terms} U

    with cos theta = n1.n2 for the unit normals of a hinge's two triangles (Seung &
    Nelson 1988; paper Sec. III: theta0 = 0, a sheet flat at rest).  Units are lattice
    units unless chosen otherwise: lengths in a, energies in k a^2.  The sheet's own
    energies are bonded terms (:mod:`ase_sheet.bonded`), the rest external terms
    (:mod:`ase_sheet.terms`).

    Parameters
    ----------
    k
        spring constant, scalar or (B,) per bond (>= 0).
    J
        hinge constant, scalar or (H,) per hinge (>= 0).  Exactly one of J, thickness.
    thickness
        h in lattice units; J = k h^2 / 8 (i.e. h = a sqrt(8 J / k), a = 1).
    potentials
        external terms (:class:`~ase_sheet.RepulsivePotential`, ...), or their
        ``todict()`` forms.
    rest_lengths
        (B,) rest lengths; default: the flat lengths stored in the topology.
    rest_angles
        (H,) rest dihedral angles theta0 (radians, signed as
        :func:`dihedral_angles`) for a sheet curved or folded at rest; default None:
        flat.  :func:`reference_shape` gives both rest arrays of a shape.
    pressure, ...
        the parameters of any other registered bonded term.

    Notes
    -----
    The topology is read from ``atoms.info`` the first time the calculator sees the
    sheet and never enters ``parameters`` (ASE writes ``todict()`` into every frame).

    Results (ASE properties only): ``energy``, ``free_energy`` (= energy, no entropy),
    ``forces`` (N, 3), ``energies`` (N,) per node: half of each spring to each end, a
    quarter of each hinge to each of its four nodes, each node's own external energy;
    ``hessian``: the exact d2E/dr dr, sparse (3N, 3N) (also :meth:`get_hessian` and
    :meth:`hessian_vector_product`).  The split into parts is
    :meth:`get_energy_split`, per-node parts :meth:`get_node_energies`, each term's net
    force :meth:`get_term_forces`: kept beside the results and cleared with them.
    """

    implemented_properties = ["energy", "free_energy", "forces", "energies", "hessian"]
    default_parameters: dict[str, Any] = {**CORE_PARAMETERS, **bonded_parameters()}
    nolabel = True

    def __init__(self, k: float | np.ndarray = 1.0, J: float | np.ndarray | None = None,
                 thickness: float | None = None, potentials=(),
                 rest_lengths: np.ndarray | None = None, **kwargs):
        self.n_evaluations = 0  # energy+force evaluations, for benchmarks
        self._positions: np.ndarray | None = None
        self._template: Atoms | None = None
        self._template_source = None  # the descriptor dict the template was copied from
        self._topo: Topology | None = None
        self._bonded: list = []
        self._names: tuple[str, ...] = ("stretching", "bending")
        self._rows = None
        self._extra: dict = {}  # energy split, node parts, term forces: not ASE properties
        self.terms: list[ExternalTerm] = []
        self._patterns: dict = {}  # each coupling term's last pattern (checked_couplings)
        super().__init__(k=k, J=J, thickness=thickness, potentials=potentials,
                         rest_lengths=rest_lengths, **kwargs)

    @classmethod
    def from_parameters(cls, parameters: dict) -> SheetCalculator:
        """Rebuild from stored parameters (``calc.parameters`` of a trajectory frame,
        ``row.calculator_parameters`` of a db row); other keys are ignored."""
        known = {**CORE_PARAMETERS, **bonded_parameters()}
        return cls(**{k: parameters[k] for k in known if k in parameters})

    def get_default_parameters(self) -> Parameters:
        return Parameters({**CORE_PARAMETERS, **bonded_parameters(), "potentials": []})

    # ----------------------------------------------------------------- parameters
    def set(self, **kwargs):
        """Change parameters; any change discards cached results.

        Setting one of ``J`` / ``thickness`` clears the other.
        """
        known = self.get_default_parameters()
        unknown = sorted(set(kwargs) - set(known))
        if unknown:
            raise TypeError(f"SheetCalculator got unknown parameter(s) {unknown}; "
                            f"it takes {sorted(known)}")
        if kwargs.get("thickness") is not None and "J" not in kwargs:
            kwargs["J"] = None
        if kwargs.get("J") is not None and "thickness" not in kwargs:
            kwargs["thickness"] = None
        terms = None
        if "potentials" in kwargs:
            terms = [term_from_dict(p) for p in kwargs["potentials"]]
            kwargs["potentials"] = [stored_form(t) for t in terms]
        validate_bonded({**known, **self.parameters, **kwargs})
        changed = super().set(**kwargs)
        if changed:
            self.reset()
        if terms is not None:
            if self._topo is not None:
                check_terms(terms, self._topo.n_nodes)
            self.terms = terms
            self._patterns = {}
        p = self.parameters
        self._k = np.atleast_1d(np.asarray(p["k"], dtype=float))
        if p["J"] is None:
            if self._k.size != 1:
                raise ValueError("thickness needs a uniform k; give per-hinge J instead")
            J = J_from_thickness(p["thickness"], k=float(self._k[0]))
        else:
            J = p["J"]
        self._J = np.atleast_1d(np.asarray(J, dtype=float))
        if self._topo is not None:
            self._bind_terms(self._topo)
        return changed

    @property
    def J(self) -> np.ndarray:
        """Hinge constant(s) as set (from J or thickness), (1,) or (H,), energy units
        (on a graded sheet each hinge uses this times its discrete-shells weight)."""
        return self._J

    # ----------------------------------------------------------------- topology
    @property
    def topology(self) -> Topology:
        """The sheet's topology, once the calculator has met the sheet (:meth:`bind`, or
        any calculation)."""
        if self._topo is None:
            raise ValueError("the calculator has not seen a sheet yet: calc.bind(atoms) "
                             "(or any calculation) reads it from the atoms")
        return self._topo

    def bind(self, atoms: Atoms) -> Topology:
        """Read the sheet's topology from ``atoms`` now (its terms checked against it)
        rather than at the first calculation; returns it."""
        return self._bind(atoms)

    def _bind(self, atoms: Atoms) -> Topology:
        topo = self._topo
        desc = atoms.info.get("ase_sheet")
        if topo is None or topo.n_nodes != len(atoms) or not same_sheet(desc, topo.descriptor):
            topo = Topology.from_atoms(atoms)
            check_terms(self.terms, topo.n_nodes)
            self._bind_terms(topo)
            self._topo = topo
            self._patterns = {}
            self._rows = None
        return topo

    def _bind_terms(self, topo: Topology) -> None:
        """Check the constants' sizes against ``topo`` and bind the bonded terms."""
        nb, nh = topo.n_bonds, topo.n_hinges
        for name, arr, n in (("k", self._k, nb), ("J", self._J, nh)):
            if arr.size not in (1, n):
                raise ValueError(f"{name} has {arr.size} values; the sheet needs 1 or {n}")
        rl = self.parameters["rest_lengths"]
        if rl is not None and np.shape(rl) != (nb,):
            raise ValueError(f"rest_lengths must have shape ({nb},), got {np.shape(rl)}")
        rest = topo.rest_lengths if rl is None else np.asarray(rl, dtype=float)
        bonding, self._bonded = bind_terms(topo, self.parameters, self._k, self._J, rest)
        if self.parameters["thickness"] is not None and not bonding.rescaled \
                and np.ptp(rest) > 1e-9 * np.mean(rest):
            # J = k h^2 / 8 is the continuum limit of equilateral triangles only
            raise ValueError(
                "thickness -> J = k h^2 / 8 holds for an equilateral mesh (equal rest "
                f"lengths); these range over {rest.min():.4g}..{rest.max():.4g}: "
                "give J (per hinge) instead")
        self._names = energy_names(self._bonded)

    # ----------------------------------------------------------------- caching
    # ASE keeps ``calc.atoms``, a full copy of the Atoms of the last calculation, and
    # compares every property of it on each call (~0.8 ms at 10k atoms).  Only
    # positions (and the atom count) matter here, so the calculator keeps a copy of the
    # positions and a template of the rest, and builds ``calc.atoms`` only on demand.
    @property
    def atoms(self) -> Atoms | None:
        if self._positions is None or self._template is None:
            return None
        atoms = self._template.copy()
        atoms.positions = self._positions
        return atoms

    @atoms.setter
    def atoms(self, value: Atoms | None) -> None:
        self._positions = None if value is None else value.positions.copy()
        if value is not None:
            self._template, self._template_source = value.copy(), None

    def _remember(self, atoms: Atoms) -> None:
        self._positions = atoms.positions.copy()
        tpl = self._template
        # compare the source's descriptor: the template's own info is a deep copy
        source = atoms.info.get("ase_sheet")
        if tpl is None or len(tpl) != len(atoms) or self._template_source is not source:
            self._template, self._template_source = atoms.copy(), source

    def reset(self) -> None:
        super().reset()
        self._extra = {}

    def check_state(self, atoms: Atoms, tol: float = 1e-15) -> list[str]:
        """Only positions (and the atom count) matter; exact compare.  Cell and pbc are
        ignored: the sheet is never periodic."""
        old = self._positions
        if old is None or len(old) != len(atoms):
            return list(all_changes)
        return [] if np.array_equal(old, atoms.positions) else ["positions"]

    # ----------------------------------------------------------------- evaluation
    def calculate(self, atoms=None, properties=("energy",), system_changes=all_changes):
        atoms = self._given(atoms)
        if "hessian" in properties:  # on top of the energy and forces of the same state
            self.results["hessian"] = self._hessian(atoms)
            return
        self._bind(atoms)
        self.results, self._extra = {}, {}
        self._remember(atoms)
        self.n_evaluations += 1
        pos = self._positions
        want = "energies" in properties
        forces = np.zeros((len(atoms), 3))
        parts = {n: np.zeros(len(atoms)) for n in (*self._names, "potential")} if want else None
        try:
            split, net = self.evaluate(pos, forces, parts)
        except (FloatingPointError, TermError):
            self._fail(atoms)
            raise
        energy = sum(split.values())
        if not np.isfinite(energy):  # NaN/inf positions always poison it: named if so
            self._fail(atoms)
            raise FloatingPointError(f"energy is not finite ({energy}); the state is "
                                     "degenerate: " + degenerate(pos, self._topo))
        self.results.update(energy=energy, free_energy=energy, forces=forces)
        self._extra.update(energy_split=split, term_forces=net)
        if want:
            self.results["energies"] = sum(parts.values())
            self._extra["node_energies"] = parts

    def _given(self, atoms: Atoms | None) -> Atoms:
        if atoms is None:
            atoms = self.atoms
            if atoms is None:
                raise ValueError("no atoms: pass the sheet")
        return atoms

    def _fail(self, atoms: Atoms) -> None:
        self.results, self._extra = {}, {}
        self._positions = None
        checked_positions(atoms)  # NaN or inf positions are the cause: say so

    def evaluate(self, pos: np.ndarray, forces: np.ndarray, parts: dict | None = None):
        """Run the terms on raw arrays (the hot path, no ASE): adds into ``forces``
        (N, 3) and, if ``parts`` is given, each energy's per-node shares into its (N,)
        arrays (keys: the split's names and "potential").

        Returns (energy split {name: value}, external terms' net forces (n_terms, 3)).
        Call after the calculator has seen the sheet once.
        """
        want = parts is not None
        split = dict.fromkeys(self._names, 0.0)
        for term in self._bonded:
            got = term.energy_forces(pos, forces, tuple(parts[n] for n in term.energies)
                                     if parts is not None else (EMPTY,) * len(term.energies),
                                     want)
            for name, e in zip(term.energies, got, strict=True):
                split[name] += e
        split["potential"], net = self._external(
            pos, forces, parts["potential"] if parts is not None else None)
        return split, net

    def _external(self, pos, forces, node_energies):
        """The external terms' energy and net forces; their forces added into ``forces``."""
        if not self.terms:
            return 0.0, np.zeros((0, 3))
        if self._rows is None:  # coordinates and forces as rows (3, N): they vectorise
            self._rows = np.empty((2, 3, len(pos)))
        return external_energy_forces(self.terms, pos, self._rows, forces, node_energies)

    def _ensure(self, atoms: Atoms | None, prop: str, key: str):
        atoms = self._given(atoms)
        self.get_property(prop, atoms)
        return self._extra[key]

    def get_energy_split(self, atoms: Atoms | None = None) -> dict[str, float]:
        """Totals {'stretching', 'bending', ..., 'potential'} (energy units): one per
        name the bonded terms use, 'potential' the external terms'."""
        return dict(self._ensure(atoms, "energy", "energy_split"))

    def get_node_energies(self, atoms: Atoms | None = None) -> dict[str, np.ndarray]:
        """Per-node parts, each (N,), keyed as :meth:`get_energy_split`.

        Stretching: half of each spring to each end (the paper's stretching map).
        """
        return {k: v.copy() for k, v in self._ensure(atoms, "energies", "node_energies").items()}

    def get_stretching_energies(self, atoms: Atoms | None = None) -> np.ndarray:
        """Per-node stretching energy (N,): half of each spring to each end."""
        return self.get_node_energies(atoms)["stretching"]

    def get_term_forces(self, atoms: Atoms | None = None) -> np.ndarray:
        """(n_terms, 3) total force each external term exerts on the sheet."""
        return self._ensure(atoms, "forces", "term_forces").copy()

    # ----------------------------------------------------------------- second order
    def get_hessian(self, atoms: Atoms | None = None):
        """Exact Hessian d2E/dr dr as ``scipy.sparse.csr_matrix`` (3N, 3N), symmetric
        (the ``hessian`` property).  Row/column 3i + c is node i, Cartesian component c.
        """
        return self.get_property("hessian", atoms)

    def _hessian(self, atoms: Atoms):
        if self.check_state(atoms):
            self.calculate(atoms, ["forces"])
        topo = self._bind(atoms)
        pos = self._positions
        assert pos is not None  # calculate() kept them
        pat = pattern_of(topo)
        data = np.zeros(pat.nnz)
        for term in self._bonded:
            term.hessian_values(pos, pat, data)
        couplings = []
        if self.terms:
            blocks = np.zeros((len(atoms), 3, 3))
            for t, term in enumerate(self.terms):
                term.hessian_blocks(pos, blocks)
                c = term.hessian_couplings(pos)
                if not np.isfinite(blocks.sum()) or (
                        c is not None and not np.isfinite(np.sum(c[2]))):
                    raise TermError(f"term {t} ({type(term).__name__}) returned a "
                                    "non-finite Hessian")
                if c is not None:
                    couplings.append(checked_couplings(term, t, c, topo, self._patterns))
            data[pat.node_slots.ravel()] += blocks.ravel()
        hess = pat.matrix(data)
        if couplings:
            hess = hess + coupling_matrix(couplings, 3 * len(atoms))
        return hess

    def hessian_vector_product(self, v: np.ndarray, atoms: Atoms | None = None) -> np.ndarray:
        """H v for v of shape (3N,) or (N, 3); same shape out.  Uses the cached Hessian."""
        v = np.asarray(v, dtype=float)
        return (self.get_hessian(atoms) @ v.ravel()).reshape(v.shape)
