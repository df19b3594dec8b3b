"""SheetCalculator: the ASE face of the Seung–Nelson spring/hinge lattice."""

from __future__ import annotations

import math
import numbers
import weakref
from typing import Any

import numpy as np
from ase import Atoms
from ase.calculators.calculator import Calculator, PropertyNotImplementedError, all_changes

from .graded_moduli import graded_moduli, is_graded
from .hessian import block_slots, pattern_of
from .kernels.elastic import elastic_energy_forces
from .kernels.hinges import hinge_hessian
from .kernels.membrane import membrane_energy_forces, membrane_hessian
from .kernels.potentials import add_rows, to_rows
from .kernels.rest_hinges import dihedral_angles as _dihedral_angles
from .kernels.rest_hinges import rest_hinge_energy_forces, rest_hinge_hessian
from .kernels.springs import spring_hessian
from .lattice import Topology
from .material import J_from_thickness
from .terms import ExternalTerm, term_from_dict

_EMPTY = np.zeros(0)


class SheetCalculator(Calculator):
    r"""Springs, dihedral bending and external terms on a triangulated sheet.

    .. math::

        E = \sum_{\rm bonds} \frac{k}{2}(|r_i - r_j| - \ell_{ij})^2
          + \sum_{\rm hinges} J (1 - \cos(\theta - \theta_0)) + \sum_{\rm terms} U

    with cos theta = n1.n2 for the unit normals of a hinge's two triangles (Seung &
    Nelson 1988; paper Sec. III: theta0 = 0, a sheet flat at rest).  Units are lattice
    units unless chosen otherwise: lengths in a, energies in k a^2.

    Parameters
    ----------
    k : spring constant, scalar or (B,) per bond (>= 0).
    J : hinge constant, scalar or (H,) per hinge (>= 0).  Exactly one of J, thickness.
    thickness : h in lattice units; J = k h^2 / 8 (i.e. h = a sqrt(8 J / k), a = 1).
    potentials : external terms (:class:`~ase_sheet.RepulsivePotential`, ...), or their
        ``todict()`` forms.
    rest_lengths : (B,) rest lengths; default: the flat lengths stored in the topology.
    rest_angles : (H,) rest dihedral angles theta0 (radians, signed as
        :func:`dihedral_angles`) for a sheet curved or folded at rest; default None:
        flat (theta0 = 0, the flat kernel alone).  :func:`reference_shape` gives both
        rest arrays of a shape.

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
    default_parameters: dict[str, Any] = {
        "k": 1.0,
        "J": None,
        "thickness": None,
        "potentials": [],
        "rest_lengths": None,
        "rest_angles": None,
    }
    nolabel = True

    def __init__(
        self,
        k: float | np.ndarray = 1.0,
        J: float | np.ndarray | None = None,
        thickness: float | None = None,
        potentials=(),
        rest_lengths: np.ndarray | None = None,
        rest_angles: np.ndarray | None = None,
        **kwargs,
    ):
        self.n_evaluations = 0  # energy+force evaluations, for benchmarks
        self._atoms: Atoms | None = None
        self._positions: np.ndarray | None = None
        self._template: Atoms | None = None
        self._template_source = None  # the descriptor dict the template was copied from
        self._topo: Topology | None = None
        self._scratch = None
        self._extra: dict = {}  # energy split, node parts, term forces: not ASE properties
        self.terms: list[ExternalTerm] = []
        super().__init__(
            k=k,
            J=J,
            thickness=thickness,
            potentials=potentials,
            rest_lengths=rest_lengths,
            rest_angles=rest_angles,
            **kwargs,
        )

    @classmethod
    def from_parameters(cls, parameters: dict) -> SheetCalculator:
        """Rebuild from stored parameters (``calc.parameters`` of a trajectory frame,
        ``row.calculator_parameters`` of a db row); other keys are ignored."""
        return cls(**{k: parameters[k] for k in cls.default_parameters if k in parameters})

    # ----------------------------------------------------------------- parameters
    def set(self, **kwargs):
        """Change parameters; any change discards cached results.

        Setting one of ``J`` / ``thickness`` clears the other.
        """
        unknown = sorted(set(kwargs) - set(self.default_parameters))
        if unknown:
            raise TypeError(
                f"SheetCalculator got unknown parameter(s) {unknown}; "
                f"it takes {sorted(self.default_parameters)}"
            )
        if kwargs.get("thickness") is not None and "J" not in kwargs:
            kwargs["J"] = None
        if kwargs.get("J") is not None and "thickness" not in kwargs:
            kwargs["thickness"] = None
        terms = None
        if "potentials" in kwargs:
            terms = [term_from_dict(p) for p in kwargs["potentials"]]
            kwargs["potentials"] = [_stored_form(t) for t in terms]
        self._validate({**self.parameters, **kwargs})
        changed = super().set(**kwargs)
        if changed:
            self.reset()
        if terms is not None:
            if self._topo is not None:
                _check_terms(terms, self._topo.n_nodes)
            self.terms = terms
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
            self._check_sizes(self._topo)
        self._derive()
        return changed

    def _derive(self) -> None:
        """The per-bond k, hinge constants and closure membrane in use: the parameters
        as given, except on a graded sheet (:mod:`ase_sheet.graded_moduli`), where k and
        a single J are the lattice's constants and each bond keeps its share of k, each
        hinge J times its discrete-shells weight, and the closure triangles get the
        lattice's membrane."""
        topo = self._topo
        kb, J, self._graded = self._k, self._J, None
        if topo is not None and is_graded(topo):
            if self._k.size != 1:
                raise ValueError("on a graded sheet k is one number (the lattice's spring "
                                 "constant): the closure triangles' membrane is built from it")
            if self.parameters["rest_lengths"] is not None:
                raise ValueError("a graded sheet's membrane is built from its flat rest "
                                 "lengths: rest_lengths cannot be replaced on it")
            gm = _graded_of(topo)
            kb = self._k[0] * gm.bond_share
            if self._J.size == 1:
                J = self._J[0] * gm.hinge_weight
            self._graded = gm
        self._kb = kb
        self._bend = _bending_split(J, self.parameters["rest_angles"])

    @staticmethod
    def _validate(p: dict) -> None:
        if (p.get("J") is None) == (p.get("thickness") is None):
            raise ValueError("give exactly one of J and thickness")
        k = _numbers("k", p["k"])
        if not np.all(np.isfinite(k)) or np.any(k < 0):
            raise ValueError(f"k must be finite and >= 0, got {p['k']!r}")
        if p.get("J") is not None:
            J = _numbers("J", p["J"])
            if not np.all(np.isfinite(J)) or np.any(J < 0):
                raise ValueError(f"J must be finite and >= 0, got {p['J']!r}")
        else:
            h = p["thickness"]
            if isinstance(h, bool) or not isinstance(h, numbers.Real) or not (
                math.isfinite(h) and h > 0
            ):
                raise ValueError(f"thickness must be a positive number (a), got {h!r}")
            if not np.all(k > 0):
                # J = k h^2 / 8 would silently be 0: a sheet with no bending stiffness
                raise ValueError("thickness needs k > 0 (J = k h^2 / 8); give J instead")
        if p.get("rest_angles") is not None:
            theta0 = _numbers("rest_angles", p["rest_angles"])
            if np.ndim(p["rest_angles"]) != 1 or not np.all(np.isfinite(theta0)):
                raise ValueError("rest_angles must be finite angles (radians), one per hinge")

    @property
    def J(self) -> np.ndarray:
        """Hinge constant(s) as set (from J or thickness), (1,) or (H,), energy units
        (on a graded sheet each hinge uses this times its discrete-shells weight)."""
        return self._J

    # ----------------------------------------------------------------- topology
    @property
    def topology(self) -> Topology:
        if self._topo is None:
            raise ValueError("the calculator has not seen a sheet yet")
        return self._topo

    def _bind(self, atoms: Atoms) -> Topology:
        topo = self._topo
        desc = atoms.info.get("ase_sheet")
        if topo is None or topo.n_nodes != len(atoms) or not _same(desc, topo.descriptor):
            topo = Topology.from_atoms(atoms)
            self._check_sizes(topo)
            self._check_terms(topo.n_nodes)
            self._topo = topo
            self._scratch = None
            self._derive()
        return topo

    def _check_sizes(self, topo: Topology) -> None:
        nb, nh = topo.n_bonds, topo.n_hinges
        for name, arr, n in (("k", self._k, nb), ("J", self._J, nh)):
            if arr.size not in (1, n):
                raise ValueError(f"{name} has {arr.size} values; the sheet needs 1 or {n}")
        rl = self.parameters["rest_lengths"]
        if rl is not None and np.shape(rl) != (nb,):
            raise ValueError(f"rest_lengths must have shape ({nb},), got {np.shape(rl)}")
        ra = self.parameters["rest_angles"]
        if ra is not None and np.shape(ra) != (nh,):
            raise ValueError(f"rest_angles must have shape ({nh},), got {np.shape(ra)}")
        if self.parameters["thickness"] is not None and not is_graded(topo):
            rest = self._rest(topo)
            if np.ptp(rest) > 1e-9 * np.mean(rest):
                # J = k h^2 / 8 is the continuum limit of equilateral triangles only
                raise ValueError(
                    "thickness -> J = k h^2 / 8 holds for an equilateral mesh (equal rest "
                    f"lengths); these range over {rest.min():.4g}..{rest.max():.4g}: "
                    "give J (per hinge) instead"
                )

    def _check_terms(self, n_nodes: int) -> None:
        _check_terms(self.terms, n_nodes)

    def _rest(self, topo: Topology) -> np.ndarray:
        rl = self.parameters["rest_lengths"]
        return topo.rest_lengths if rl is None else np.asarray(rl, dtype=float)

    # ----------------------------------------------------------------- caching
    # ASE keeps ``calc.atoms``, a full copy of the Atoms of the last calculation, and
    # compares every property of it on each call (~0.8 ms at 10k atoms with copy and
    # compare).  Only positions (and the atom count) matter here, so the calculator
    # keeps a copy of the positions and a template of the rest, and builds
    # ``calc.atoms`` only when someone asks for it.
    @property
    def atoms(self) -> Atoms | None:
        if self._atoms is None and self._positions is not None:
            atoms = self._template.copy()
            atoms.positions = self._positions
            self._atoms = atoms
        return self._atoms

    @atoms.setter
    def atoms(self, value: Atoms | None) -> None:
        self._atoms = value
        self._positions = None if value is None else value.positions.copy()
        if value is not None:
            self._template = value
            self._template_source = None

    def _remember(self, atoms: Atoms) -> None:
        self._atoms = None
        self._positions = atoms.positions.copy()
        tpl = getattr(self, "_template", None)
        # the template's own info is a deep copy: compare the source's descriptor (the
        # copy's never matched, so every evaluation copied the Atoms, ~1 ms at 11k nodes)
        source = atoms.info.get("ase_sheet")
        if tpl is None or len(tpl) != len(atoms) or self._template_source is not source:
            self._template = atoms.copy()
            self._template_source = source

    def reset(self) -> None:
        super().reset()
        self._extra = {}

    def check_state(self, atoms: Atoms, tol: float = 1e-15) -> list[str]:
        """Only positions (and the atom count) matter to this calculator; exact compare.

        Cell and pbc are ignored: the sheet is never periodic.
        """
        old = self._positions
        if old is None or len(old) != len(atoms):
            return list(all_changes)
        if not np.array_equal(old, atoms.positions):
            return ["positions"]
        return []

    def get_property(self, name, atoms=None, allow_calculation=True):
        """As :meth:`ase.calculators.calculator.Calculator.get_property`, without the
        full ``atoms.copy()`` per call."""
        if name not in self.implemented_properties:
            raise PropertyNotImplementedError(f"{name} property not implemented")
        if atoms is None:
            atoms = self.atoms
            if atoms is None:
                raise ValueError("no atoms: pass the sheet")
        elif self.check_state(atoms):
            self.results, self._extra = {}, {}
        if name not in self.results:
            if not allow_calculation:
                return None
            if name == "hessian":
                self.results["hessian"] = self._hessian(atoms)
            else:
                self.calculate(atoms, [name], [])
        result = self.results[name]
        return result.copy() if isinstance(result, np.ndarray) else result

    # ----------------------------------------------------------------- evaluation
    def calculate(self, atoms=None, properties=("energy",), system_changes=all_changes):
        if atoms is None:
            atoms = self.atoms
            if atoms is None:
                raise ValueError("no atoms: pass the sheet")
        self._bind(atoms)
        self.results, self._extra = {}, {}
        self._remember(atoms)
        self.n_evaluations += 1
        pos = self._positions
        want = "energies" in properties
        n = len(atoms)
        forces = np.zeros((n, 3))
        if want:
            e_s, e_b, e_p = np.zeros(n), np.zeros(n), np.zeros(n)
        else:
            e_s = e_b = e_p = _EMPTY
        try:
            es, eb, ep, net = self.evaluate(pos, forces, e_s, e_b, e_p, want)
        except (FloatingPointError, TermError):
            self.results, self._extra = {}, {}
            self._positions = None
            _checked_positions(atoms)  # NaN or inf positions are the cause: say so
            raise
        energy = es + eb + ep
        if not np.isfinite(energy):
            # NaN/inf positions always poison the energy; name them if that is the cause
            self.results, self._extra = {}, {}
            self._positions = None
            _checked_positions(atoms)
            raise FloatingPointError(
                f"energy is not finite ({energy}); the state is degenerate: "
                + _degenerate(pos, self._topo)
            )
        self.results["energy"] = energy
        self.results["free_energy"] = energy
        self.results["forces"] = forces
        self._extra["energy_split"] = {"stretching": es, "bending": eb, "potential": ep}
        self._extra["term_forces"] = net
        if want:
            self.results["energies"] = e_s + e_b + e_p
            self._extra["node_energies"] = {"stretching": e_s, "bending": e_b, "potential": e_p}

    def evaluate(self, pos, forces, e_s, e_b, e_p, want: bool):
        """Run the kernels on raw arrays (the hot path, no ASE): adds into ``forces``
        (N, 3) and, if ``want``, per-node parts into ``e_s, e_b, e_p`` (N,).

        Returns (stretching, bending, potential, term net forces (n_terms, 3)).
        Call after the calculator has seen the sheet once.
        """
        topo = self._topo
        if self._scratch is None:
            nt, n = len(topo.triangles), topo.n_nodes
            self._scratch = (np.empty((nt, 4)), np.empty((nt, 3)), np.empty((2, 3, n)))
        normals, gsum, rows = self._scratch
        es, eb = elastic_energy_forces(
            pos,
            topo.triangles,
            topo.triangle_bonds,
            self._kb,
            self._rest(topo),
            topo.hinges,
            topo.hinge_triangles,
            self._bend[0],
            normals,
            gsum,
            forces,
            e_s,
            e_b,
            want,
        )
        gm = self._graded
        if gm is not None and len(gm.triangles):
            es += membrane_energy_forces(pos, gm.triangles, gm.coefficients, gm.areas,
                                         float(self._k[0]), forces, e_s, want)
        if self._bend[1] is not None:
            eb += rest_hinge_energy_forces(pos, topo.hinges, self._bend[1], self._bend[2],
                                           forces, e_b, want)
        ep = 0.0
        net = np.zeros((len(self.terms), 3))
        if self.terms:
            pos_t, forces_t = rows
            to_rows(pos, pos_t)
            forces_t.fill(0.0)
            for t, term in enumerate(self.terms):
                if term.provides_net_force:
                    e = term.energy_forces(pos_t, forces_t, e_p if want else None)
                    net[t] = term.net_force
                else:  # the term's net force: what it added to the running sum
                    before = forces_t.sum(axis=1)
                    e = term.energy_forces(pos_t, forces_t, e_p if want else None)
                    net[t] = forces_t.sum(axis=1) - before
                if not math.isfinite(e):  # the state at the term's singularity
                    raise FloatingPointError(f"term {t} ({type(term).__name__}) returned "
                                             f"a non-finite energy ({e})")
                # a NaN anywhere in its forces makes their sum NaN: one check per term
                if not (np.isfinite(net[t]).all()
                        and (not term.provides_net_force or np.isfinite(forces_t.sum()))):
                    raise TermError(f"term {t} ({type(term).__name__}) returned non-finite "
                                    f"forces (net {net[t]}) with a finite energy ({e})")
                ep += e
            add_rows(forces, forces_t)
        return es, eb, ep, net

    def _ensure(self, atoms: Atoms | None, prop: str, key: str):
        if atoms is None:
            atoms = self.atoms
            if atoms is None:
                raise ValueError("no atoms: pass the sheet")
        self.get_property(prop, atoms)
        return self._extra[key]

    def get_energy_split(self, atoms: Atoms | None = None) -> dict[str, float]:
        """Totals {'stretching', 'bending', 'potential'} (energy units)."""
        return dict(self._ensure(atoms, "energy", "energy_split"))

    def get_node_energies(self, atoms: Atoms | None = None) -> dict[str, np.ndarray]:
        """Per-node {'stretching', 'bending', 'potential'} energies, each (N,).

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
        pat = pattern_of(topo)
        data = np.zeros(pat.nnz)
        spring_hessian(pos, topo.bonds, self._kb, self._rest(topo), pat.bond_slots, data)
        gm = self._graded
        if gm is not None and len(gm.triangles):
            membrane_hessian(pos, gm.triangles, gm.coefficients, gm.areas, float(self._k[0]),
                             _membrane_slots(topo, pat, gm), data)
        hinge_hessian(pos, topo.hinges, self._bend[0], pat.hinge_slots, data)
        if self._bend[1] is not None:
            rest_hinge_hessian(pos, topo.hinges, self._bend[1], pat.hinge_slots, data)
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
                    couplings.append(c)
            data[pat.node_slots.ravel()] += blocks.ravel()
        hess = pat.matrix(data)
        if couplings:
            hess = hess + _coupling_matrix(couplings, 3 * len(atoms))
        return hess

    def hessian_vector_product(self, v: np.ndarray, atoms: Atoms | None = None) -> np.ndarray:
        """H v for v of shape (3N,) or (N, 3); same shape out.  Uses the cached Hessian."""
        v = np.asarray(v, dtype=float)
        return (self.get_hessian(atoms) @ v.ravel()).reshape(v.shape)


_GRADED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _graded_of(topo: Topology):
    """graded_moduli(topo), once per topology (a study builds a calculator per point)."""
    gm = _GRADED.get(topo)
    if gm is None:
        gm = _GRADED[topo] = graded_moduli(topo)
    return gm


def _membrane_slots(topo: Topology, pat, gm) -> np.ndarray:
    """(9 G, 9) Hessian slots of the closure triangles' node-pair blocks, once per
    topology."""
    slots = _SLOTS.get(topo)
    if slots is None:
        tri = gm.triangles
        slots = _SLOTS[topo] = block_slots(pat, np.repeat(tri, 3, axis=1).ravel(),
                                           np.tile(tri, (1, 3)).ravel())
    return slots


_SLOTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _bending_split(J: np.ndarray, rest_angles) -> tuple:
    """(J c0, J s0, J (1 - c0)) for J (1 - cos(theta - theta0)) = J c0 (1 - cos theta)
    + J (1 - c0) - J s0 sin theta; (J, None, None) for a sheet flat at rest."""
    if rest_angles is None:
        return J, None, None
    theta0 = np.asarray(rest_angles, dtype=float)
    return (J * np.cos(theta0), J * np.sin(theta0),
            2.0 * J * np.sin(0.5 * theta0) ** 2)  # 1 - cos without cancellation


def dihedral_angles(atoms: Atoms) -> np.ndarray:
    """Signed dihedral angle (radians) of each hinge of a sheet, (H,): 0 where the two
    triangles are coplanar, the sign fixed by the hinge's orientation."""
    topo = Topology.from_atoms(atoms)
    pos = np.ascontiguousarray(atoms.positions, dtype=float)
    return _dihedral_angles(pos, topo.hinges)


def reference_shape(atoms: Atoms) -> dict[str, np.ndarray]:
    """``{"rest_lengths": (B,), "rest_angles": (H,)}`` that make the sheet's current
    shape the unstressed one: ``SheetCalculator(J=..., **reference_shape(curved))``."""
    topo = Topology.from_atoms(atoms)
    pos = np.ascontiguousarray(atoms.positions, dtype=float)
    lengths = np.linalg.norm(pos[topo.bonds[:, 1]] - pos[topo.bonds[:, 0]], axis=1)
    return {"rest_lengths": lengths, "rest_angles": _dihedral_angles(pos, topo.hinges)}


def _coupling_matrix(couplings: list, n: int):
    """The sum of terms' (rows, cols, values) node-coupling blocks as a CSR (n, n)."""
    import scipy.sparse as sp

    rows = np.concatenate([np.asarray(c[0], dtype=np.int64) for c in couplings])
    cols = np.concatenate([np.asarray(c[1], dtype=np.int64) for c in couplings])
    vals = np.concatenate([np.asarray(c[2], dtype=float) for c in couplings])
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))


def _numbers(name: str, value) -> np.ndarray:
    """``value`` as a float array, or a ValueError that names the parameter."""
    if isinstance(value, str | bytes):
        raise ValueError(f"{name} must be a number or an array of numbers, got {value!r}")
    try:
        return np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or an array of numbers, got {value!r}") from None


def _same(desc: dict | None, ref: dict) -> bool:
    if desc is None:
        return False
    if desc is ref:
        return True
    if desc.get("lattice") != ref.get("lattice"):
        return False
    if desc.get("lattice") == "hexagonal":
        return desc["side"] == ref["side"] and desc["spacing"] == ref["spacing"]
    return np.array_equal(desc["triangles"], ref["triangles"])


def _degenerate(pos: np.ndarray, topo: Topology) -> str:
    """Which nodes make a state degenerate: coincident ends of a bond, or the corners
    of a triangle with no area (its normal, and so its hinges, undefined)."""
    d = np.linalg.norm(pos[topo.bonds[:, 1]] - pos[topo.bonds[:, 0]], axis=1)
    tri = topo.triangles
    n = np.cross(pos[tri[:, 1]] - pos[tri[:, 0]], pos[tri[:, 2]] - pos[tri[:, 0]])
    area = np.linalg.norm(n, axis=1)
    parts = []
    if np.any(d == 0):
        pairs = topo.bonds[d == 0][:10].tolist()
        parts.append(f"coincident nodes {pairs}")
    if np.any(area == 0):
        corners = tri[area == 0][:10].tolist()
        parts.append(f"triangles with zero area at nodes {corners}")
    return "; ".join(parts) or "no coincident nodes or flat triangles found"


def _check_terms(terms, n_nodes: int) -> None:
    for t, term in enumerate(terms):
        try:
            term.check_nodes(n_nodes)
        except ValueError as exc:
            raise ValueError(f"term {t} ({type(term).__name__}): {exc}") from None


def _stored_form(term: ExternalTerm) -> dict:
    """``term.todict()``, checked: the class's name and module and JSON-ready keyword
    arguments (what ASE writes into every frame and row), or ValueError saying what is
    wrong, so a state never goes out that cannot be read back."""
    from ase.io.jsonio import encode

    cls = type(term)
    d = term.todict()
    what = f"{cls.__name__}.todict()"
    if not isinstance(d, dict) or set(d) != {"name", "module", "kwargs"}:
        raise ValueError(f"{what} must return self.term_dict(**kwargs) (keys name, module, "
                         f"kwargs), got {d!r}")
    if (d["name"], d["module"]) != (cls.__name__, cls.__module__):
        raise ValueError(f"{what} names {d['module']}.{d['name']}, not its own class "
                         f"{cls.__module__}.{cls.__name__}")
    if not isinstance(d["kwargs"], dict):
        raise ValueError(f"{what}: kwargs must be a dict, got {d['kwargs']!r}")
    try:
        encode(d)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} is not JSON-ready (ASE stores it in every frame): "
                         f"{exc}") from None
    return d


class TermError(ValueError):
    """An external term that returned non-finite forces with a finite energy, or a
    non-finite Hessian: a fault of the term, never taken for a degenerate step (a
    non-finite energy is a FloatingPointError naming the term)."""


class NonFinitePositions(ValueError):
    """Positions that are NaN or inf (bad input, or an optimiser that diverged)."""


def _checked_positions(atoms: Atoms) -> np.ndarray:
    pos = np.ascontiguousarray(atoms.positions, dtype=float)
    ok = np.isfinite(pos)
    if not ok.all():
        bad = np.flatnonzero(~ok.all(axis=1))
        raise NonFinitePositions(f"positions are NaN or inf at nodes {bad[:10].tolist()}")
    return pos
