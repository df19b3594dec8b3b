"""MirrorSymmetry: the xz-plane mirror constraint of the paper (Sec. III).

Nodes with y > 0 are masters, nodes with y < 0 their images (x, -y, z), nodes on
y = 0 are masters with y held at 0.  Optionally the x coordinate of one on-axis node
is pinned, which removes the rigid x-translation that mirror symmetry leaves free.

How forces are mapped
---------------------
``adjust_forces`` replaces the forces by their orthogonal projection onto the space
of mirror-symmetric displacements: a master and its image both get
``(f_m + R f_s) / 2`` (and its mirror), with R = diag(1, -1, 1); on-plane nodes lose
their y component, the pinned node its x component.  This is the gradient of the
energy restricted to symmetric states, written in the full 3N coordinates, so every
ASE optimiser (line searches, L-BFGS curvature pairs, FIRE velocities) stays exactly
inside the symmetric subspace and sees a consistent function.  In master coordinates
q (the free components of the masters) the generalised force is ``-dE/dq = f_m + R f_s``,
i.e. twice the projected force on an off-plane master.

What ``fmax`` means: for a mirror-invariant energy (every term symmetric, as in the
crescent scene) a symmetric state has ``f_s = R f_m`` exactly, so the projected force
*is* the physical force on each node with the constrained components removed; ``fmax``
is then the largest physical residual force on any node.  For an asymmetric load it is
the largest symmetric part, half the generalised master force.

Serialisation: importing :mod:`ase_sheet` (which ``ase.io`` and ``ase.db`` do through
the ``ase.ioformats`` entry point) registers this class with ``ase.constraints`` so
that ``dict2constraint`` can rebuild it from ``.traj`` files and db rows.
"""

from __future__ import annotations

import ase.constraints as _ase_constraints
import numpy as np
from ase import Atoms
from ase.constraints import FixConstraint

_REFLECT = np.array([1.0, -1.0, 1.0])


class MirrorSymmetry(FixConstraint):
    """Mirror symmetry through the xz plane, with an optional pinned x.

    Parameters
    ----------
    pairs
        (M, 2) int, rows (master, image), master with y > 0.
    plane
        (P,) int, nodes on y = 0.
    pin
        index of an on-plane node whose x is held fixed, or None.
    natoms
        number of atoms the constraint was built for (checked on use).

    Notes
    -----
    Build it from a sheet with :meth:`from_atoms`.  After every ``adjust_forces`` the
    pin's reaction (the x force the pin exerts on the sheet, energy/length) is in
    :attr:`pin_reaction`.
    """

    def __init__(self, pairs, plane, pin: int | None = None, natoms: int | None = None):
        pairs = np.ascontiguousarray(np.asarray(pairs, dtype=np.int64).reshape(-1, 2))
        plane = np.ascontiguousarray(np.asarray(plane, dtype=np.int64).ravel())
        used = np.concatenate([pairs.ravel(), plane])
        if len(np.unique(used)) != len(used):
            raise ValueError("a node appears more than once in MirrorSymmetry pairs/plane")
        if pin is not None:
            pin = int(pin)
            if pin not in set(plane.tolist()):
                raise ValueError(f"the pinned node {pin} must lie on the mirror plane y = 0")
        pairs.flags.writeable = False
        plane.flags.writeable = False
        self.pairs = pairs
        self.plane = plane
        self.pin = pin
        self.natoms = None if natoms is None else int(natoms)
        self.pin_reaction = 0.0

    @classmethod
    def from_atoms(
        cls, atoms: Atoms, pin: int | str | None = None, tol: float = 1e-8
    ) -> MirrorSymmetry:
        """Pair every node with its mirror image (to ``tol`` in length units).

        ``pin``: None, an on-plane index, or ``"center"`` (the on-plane node nearest
        the origin).  Raises ``ValueError`` naming nodes that have no image.
        """
        pos = atoms.get_positions()
        on = np.flatnonzero(np.abs(pos[:, 1]) <= tol)
        up = np.flatnonzero(pos[:, 1] > tol)
        down = np.flatnonzero(pos[:, 1] < -tol)
        problems = []
        if len(up) != len(down):
            problems.append(f"{len(up)} nodes with y > 0 but {len(down)} with y < 0")
        from scipy.spatial import cKDTree

        pairs = np.empty((len(up), 2), dtype=np.int64)
        if len(down):
            tree = cKDTree(pos[down])
            dist, k = tree.query(pos[up] * _REFLECT)
            pairs[:, 0] = up
            pairs[:, 1] = down[k]
            lonely = up[dist > tol]
            if lonely.size:
                problems.append(f"nodes without a mirror image: {lonely[:10].tolist()}")
            taken = np.setdiff1d(down, pairs[dist <= tol, 1])
            if taken.size:
                problems.append(f"nodes with y < 0 without a master: {taken[:10].tolist()}")
        elif len(up):
            problems.append(f"nodes without a mirror image: {up[:10].tolist()}")
        if problems:
            raise ValueError(
                "the lattice is not mirror symmetric about y = 0: " + "; ".join(problems)
            )
        if isinstance(pin, str):
            if pin != "center":
                raise ValueError(f"pin must be None, an index or 'center', got {pin!r}")
            pin = int(on[np.argmin(np.linalg.norm(pos[on], axis=1))])
        return cls(pairs, on, pin=pin, natoms=len(atoms))

    # ----------------------------------------------------------------- ASE protocol
    def _check(self, n: int) -> None:
        if self.natoms is not None and n != self.natoms:
            raise ValueError(f"MirrorSymmetry was built for {self.natoms} atoms, not {n}")

    def get_removed_dof(self, atoms: Atoms) -> int:
        return 3 * len(self.pairs) + len(self.plane) + (1 if self.pin is not None else 0)

    def adjust_positions(self, atoms: Atoms, new: np.ndarray) -> None:
        self._check(len(new))
        if new.dtype != np.float64 or not new.flags.c_contiguous:
            m, s = self.pairs[:, 0], self.pairs[:, 1]
            new[s] = new[m] * _REFLECT
            new[self.plane, 1] = 0.0
        else:
            from .kernels.symmetry import mirror_positions  # numba only when used

            mirror_positions(new, self.pairs, self.plane)
        if self.pin is not None:
            new[self.pin, 0] = atoms.positions[self.pin, 0]

    def adjust_forces(self, atoms: Atoms, forces: np.ndarray) -> None:
        self._check(len(forces))
        pin = -1 if self.pin is None else self.pin
        if forces.dtype != np.float64 or not forces.flags.c_contiguous:
            m, s = self.pairs[:, 0], self.pairs[:, 1]
            sym = 0.5 * (forces[m] + forces[s] * _REFLECT)
            forces[m] = sym
            forces[s] = sym * _REFLECT
            forces[self.plane, 1] = 0.0
            removed = 0.0
            if pin >= 0:
                removed = float(forces[pin, 0])
                forces[pin, 0] = 0.0
        else:
            from .kernels.symmetry import project_mirror  # numba only when used

            removed = project_mirror(forces, self.pairs, self.plane, pin)
        if pin >= 0:
            self.pin_reaction = -float(removed)

    def adjust_momenta(self, atoms: Atoms, momenta: np.ndarray) -> None:
        # Symmetric momenta stay symmetric; the pin has no x momentum.
        self.adjust_forces(atoms, momenta)

    def get_indices(self) -> np.ndarray:
        return np.concatenate([self.pairs.ravel(), self.plane])

    def index_shuffle(self, atoms: Atoms, ind) -> None:
        """Renumber for ``atoms[ind]``; refuses (ValueError) a selection that splits a
        mirror pair, rather than letting ASE drop the constraint silently."""
        n = len(atoms)
        ind = np.arange(n)[ind]
        new_of = np.full(n, -1, dtype=np.int64)
        new_of[ind] = np.arange(len(ind))
        p = new_of[self.pairs]
        kept = (p >= 0).all(axis=1)
        split = (p >= 0).any(axis=1) & ~kept
        if split.any():
            raise ValueError(
                "this selection separates mirror pairs (masters "
                f"{self.pairs[split, 0][:10].tolist()}); remove the MirrorSymmetry "
                "constraint first (atoms.set_constraint())"
            )
        if self.pin is not None and new_of[self.pin] < 0:
            raise ValueError("this selection removes the pinned node; remove the constraint first")
        self.pairs = np.ascontiguousarray(p[kept])
        self.plane = np.ascontiguousarray(new_of[self.plane][new_of[self.plane] >= 0])
        self.pairs.flags.writeable = False
        self.plane.flags.writeable = False
        self.pin = None if self.pin is None else int(new_of[self.pin])
        self.natoms = len(ind)

    def todict(self) -> dict:
        return {
            "name": "MirrorSymmetry",
            "kwargs": {
                "pairs": self.pairs.tolist(),
                "plane": self.plane.tolist(),
                "pin": self.pin,
                "natoms": self.natoms,
            },
        }

    def copy(self) -> MirrorSymmetry:
        return self.__deepcopy__({})

    def __deepcopy__(self, memo) -> MirrorSymmetry:
        # The index arrays are read-only and only ever replaced, never edited, so
        # copies share them: ASE deep-copies constraints on every calculator call.
        new = object.__new__(MirrorSymmetry)
        new.__dict__.update(self.__dict__)
        return new

    # ----------------------------------------------------------------- helpers
    @property
    def masters(self) -> np.ndarray:
        """All master nodes (off-plane masters, then on-plane nodes)."""
        return np.concatenate([self.pairs[:, 0], self.plane])

    def max_asymmetry(self, positions) -> float:
        """Largest |r_image - R r_master| and |y| on the plane (length units), of an
        (N, 3) array or an Atoms."""
        positions = np.asarray(getattr(positions, "positions", positions), dtype=float)
        m, s = self.pairs[:, 0], self.pairs[:, 1]
        d = np.abs(positions[s] - positions[m] * _REFLECT).max(initial=0.0)
        return float(max(d, np.abs(positions[self.plane, 1]).max(initial=0.0)))

    def __repr__(self) -> str:
        return (
            f"MirrorSymmetry({len(self.pairs)} pairs, {len(self.plane)} on plane, pin={self.pin})"
        )


#: ``atoms.info`` key (``data`` key of a store row) of the constraints plain ASE cannot
#: rebuild, as their ``todict()``: a frame the package writes keeps them here, not in
#: its constraints, so that ASE without ase_sheet reads every frame.
PORTABLE_KEY = "ase_sheet_constraints"


def portable(atoms: Atoms) -> Atoms:
    """What to write for ``atoms``: itself when ASE alone can rebuild every constraint,
    else a copy (sharing the calculator and its results) whose constraints are ASE's
    own and whose ``info[PORTABLE_KEY]`` holds the others' ``todict()``."""
    own = [c for c in atoms.constraints if isinstance(c, MirrorSymmetry)]
    if not own:
        return atoms
    out = atoms.copy()
    out.set_constraint([c for c in atoms.constraints if not isinstance(c, MirrorSymmetry)])
    out.info[PORTABLE_KEY] = [c.todict() for c in own]
    out.calc = atoms.calc
    return out


def restore(atoms: Atoms, kept: list | None = None) -> Atoms:
    """Put back, first, the constraints :func:`portable` kept (``kept``, default
    ``atoms.info[PORTABLE_KEY]``, which is removed); ``atoms`` itself."""
    if kept is None:
        kept = atoms.info.pop(PORTABLE_KEY, None)
    if kept:
        for d in kept:
            if not (isinstance(d, dict) and d.get("name") == "MirrorSymmetry"):
                raise ValueError(f"not a stored ase_sheet constraint: {d!r}")
        try:
            mirrors = [MirrorSymmetry(**d["kwargs"]) for d in kept]
        except (TypeError, KeyError) as exc:
            raise ValueError(f"a stored MirrorSymmetry does not fit: {exc}") from None
        atoms.set_constraint(mirrors + list(atoms.constraints))
    return atoms


def register() -> None:
    """Make ``ase.constraints.dict2constraint`` know MirrorSymmetry (idempotent).

    ASE has no constraint registry: ``dict2constraint`` looks names up in
    ``ase.constraints.__all__`` and the module's globals.
    """
    if "MirrorSymmetry" not in _ase_constraints.__all__:
        _ase_constraints.__all__.append("MirrorSymmetry")
    setattr(_ase_constraints, "MirrorSymmetry", MirrorSymmetry)  # noqa: B010  (ASE's namespace)


register()
