"""The stretching ridge: a rectangular sheet held in a frame bent through an angle.

Lobkovsky's "minimal ridge" (A. E. Lobkovsky, Phys. Rev. E 53, 3750 (1996); Lobkovsky
et al., Science 270, 1482 (1995)): the boundary of a ``length`` x ``width`` sheet is
held on a frame folded along the sheet's midline y = 0 by ``angle`` alpha (each half
turned by alpha/2 about the x axis), so the sheet must fold between the frame's two
creased ends, the vertices at (+-X/2, 0).  The fold cannot stay sharp (its bending
energy would diverge as the lattice is refined); it rounds into a ridge that bulges
into the fold and is stretched along its length.  Asymptotically (X/h -> inf, alpha
small) the ridge's energy is E ~ kappa alpha^(7/3) (X/h)^(1/3), its bending energy five
times its stretching energy, and its width and sag scale as h^(1/3) X^(2/3).

Why this and not the "boat" of the Science paper (two 60-degree wedges cut out and
joined, :func:`ase_sheet.mesh.shapes.boat`): with free edges the boat's ridge is one
feature among the cones' bending around each vertex and the free edges' curl, so its
energy cannot be read off a sheet of a few thousand nodes; the frame leaves only the
ridge (and the vertices' cores).

The boundary nodes' positions are fixed on the frame (slopes free); mirror symmetry
y -> -y is imposed (:class:`~ase_sheet.MirrorSymmetry`).  Lengths in the lattice unit
(``spacing`` is the mesh's: halving it keeps the continuum sheet, since the lattice's
moduli do not depend on the spacing).

A graded sheet (``band`` > 0) puts the resolution where the ridge is: the strip
|y| < ``band`` about the ridge line, which runs into both vertices, refined to
``spacing``/2, and ``band_levels`` - 1 narrower strips inside it to /4, /8, ...
(:func:`~ase_sheet.mesh.refinement.refine`); the frame, the far field and the scene's
physics are unchanged (the graded sheet's continuum is the lattice's on every level).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import cached_property

import numpy as np
from ase import Atoms
from ase.constraints import FixAtoms

from ..analysis.state import state_summary
from ..bonded.rest_angles import dihedral_angles
from ..budget import lattice_nodes
from ..constraints import MirrorSymmetry
from ..material import J_from_thickness, bending_modulus
from ..mesh import shapes
from ..mesh.lattice import Topology
from ..mesh.refinement import area_weights, refine
from ..outputs import save_figure
from .base import ParameterError, Scene, SceneCheck, parameter, register_scene, scene_of


def fold(flat: np.ndarray, angle: float) -> np.ndarray:
    """Positions (N, 3) of flat nodes (N, 3) on the frame: each half y > 0, y < 0 turned
    by ``angle``/2 about the x axis, into z > 0 (a V opening upwards)."""
    x, y = flat[:, 0], flat[:, 1]
    half = 0.5 * angle
    return np.stack([x, y * math.cos(half), np.abs(y) * math.sin(half)], axis=1)


@register_scene
@dataclass(frozen=True)
class RidgeScene(Scene):
    """A ``length`` x ``width`` sheet held in a frame folded by ``angle`` (minimal ridge)."""

    name = "ridge"
    summary = "a stretching ridge: a sheet held in a frame folded through an angle"
    log_parameters = frozenset({"thickness", "angle"})
    starts = ("fold",)
    # apply() turns the frame to a new angle
    in_place = frozenset({"angle", "thickness", "k"})

    length: float = parameter(48.0, "ridge length X between the vertices (a)", minimum=4.0)
    width: float = parameter(48.0, "sheet width across the ridge (a)", minimum=4.0)
    angle: float = parameter(1.0, "the frame's bending angle alpha (rad), 0 < alpha < pi",
                             minimum=0.0)
    thickness: float = parameter(0.025, "h (a); J = k h^2 / 8", minimum=0.0)
    spacing: float = parameter(1.0, "the mesh's lattice spacing (a)", minimum=0.0)
    k: float = parameter(1.0, "spring constant (k)", minimum=0.0)
    # a graded sheet: the strip about the ridge line at spacing/2 (/4, ... for more
    # levels, each inside the previous: band_inner); 0 keeps the uniform lattice
    band: float = parameter(0.0, "half-width (a) of the strip |y| < band about the ridge "
                            "line refined to spacing/2 (0: the uniform lattice)",
                            minimum=0.0, exclusive=False)
    band_levels: int = parameter(1, "refinement levels in the strip (spacing/2, /4, ...), "
                                 "each inside the previous (half-widths: band_inner)",
                                 minimum=1, exclusive=False)
    band_inner: float | None = parameter(None, "half-width (a) of the innermost level's "
                                         "strip; the levels' half-widths evenly spaced "
                                         "from band to it", minimum=0.0, exclusive=False,
                                         default_text="each level half the previous")

    def validate(self) -> None:
        if isinstance(self.band_levels, bool) or not isinstance(self.band_levels,
                                                                (int, np.integer)):
            raise ParameterError("band_levels", "ridge: band_levels must be an integer, "
                                 f"got {self.band_levels!r}")
        super().validate()
        if not self.angle < math.pi:
            raise ParameterError("angle", f"ridge: angle must be below pi, got {self.angle}")
        if self.length / self.spacing < 4 or self.width / self.spacing < 4:
            raise ParameterError("spacing", "ridge: the sheet needs at least 4 spacings "
                                 "each way")
        if not self.band:
            if self.band_inner is not None:
                raise ParameterError("band_inner", "ridge: band_inner needs a refined "
                                     "strip (band > 0)")
            return
        most = 0.5 * self.width - 2 * self.spacing
        if not self.band <= most:
            raise ParameterError("band", "ridge: the refined strip must stay two spacings "
                                 f"inside the frame (band <= {most:g} a), got {self.band:g}")
        if self.band_inner is not None and not self.band_inner <= self.band:
            raise ParameterError("band_inner", "ridge: the innermost strip must lie inside "
                                 f"the outermost (band_inner {self.band_inner:g} <= band "
                                 f"{self.band:g})")
        widths = self.band_widths
        for k, w in enumerate(widths):
            coarse = self.spacing / 2**k  # the spacing this level refines
            inside = widths[k - 1] - 2 * 2 * coarse if k else math.inf
            if not (w >= coarse and w <= inside):
                raise ParameterError(
                    "band_inner" if self.band_inner is not None else "band_levels",
                    f"ridge: level {k + 1}'s strip (half-width {w:g} a) must be at least "
                    f"one spacing ({coarse:g} a) wide and {4 * coarse:g} a inside the "
                    "previous level's strip")

    @property
    def band_widths(self) -> tuple[float, ...]:
        """Each level's strip half-width (a), outermost first: from ``band`` to
        ``band_inner`` evenly, or halving (``band_inner`` None); () on the uniform lattice."""
        if not self.band:
            return ()
        n, w = int(self.band_levels), float(self.band)
        if self.band_inner is None or n == 1:
            return tuple(w / 2**level for level in range(n))
        step = (w - float(self.band_inner)) / (n - 1)
        return tuple(w - step * level for level in range(n))

    @property
    def ridge_spacing(self) -> float:
        """The lattice spacing (a) along the ridge line: ``spacing``, halved per level."""
        return self.spacing / 2 ** len(self.band_widths)

    @property
    def J(self) -> float:
        return J_from_thickness(self.thickness, k=self.k)

    @cached_property
    def mesh(self) -> Atoms:
        """The flat sheet (rest state): x along the ridge, bonds along x; refined in
        the strips about the ridge line on a graded sheet (symmetric in y, so
        :class:`MirrorSymmetry` applies)."""
        sheet = shapes.rectangle(self.length, self.width, spacing=self.spacing)
        for w in self.band_widths:
            sheet = refine(sheet, lambda c, w=w: np.abs(c[:, 1]) < w)
        return sheet

    def estimated_nodes(self) -> float:
        """The rectangle's nodes and those each strip adds (three per node of the strip
        at the spacing before)."""
        n = lattice_nodes(self.length * self.width, self.spacing)
        for k, w in enumerate(self.band_widths):
            n += 3 * lattice_nodes(self.length * 2 * w, self.spacing / 2**k)
        return n

    def terms(self) -> list:
        return []  # the frame is a constraint, not a term

    def build(self, start: str | None = None) -> Atoms:
        """The sheet folded sharply along y = 0 (the frame's shape everywhere), its
        boundary held there."""
        if start not in (None, "fold"):
            raise ValueError(f"ridge: start must be 'fold', got {start!r}")
        atoms = self.mesh.copy()
        atoms.positions = fold(self.mesh.positions, self.angle)
        atoms.set_constraint([FixAtoms(shapes.boundary_nodes(atoms)),
                              MirrorSymmetry.from_atoms(self.mesh)])
        self.apply(atoms)
        return atoms

    def apply(self, atoms: Atoms) -> None:
        """A new thickness or k in place; a new angle turns each half (frame and sheet)
        from the frame's present angle, read off its nodes (a continuation's predictor
        may have moved them), and puts the frame exactly at the new angle; a new
        length, width, spacing or strip needs a new sheet."""
        old = atoms.info.get(self.name)
        if isinstance(old, dict):
            for key in ("length", "width", "spacing", "band", "band_levels", "band_inner"):
                if old.get(key, type(self).__dataclass_fields__[key].default) != getattr(
                        self, key):
                    raise ValueError(f"ridge: {key} changes the mesh; build a new sheet")
        flat = self.mesh.positions
        if len(atoms) != len(flat):
            raise ValueError(f"ridge: {len(atoms)} atoms, the scene's sheet has {len(flat)}")
        frame = shapes.boundary_nodes(self.mesh)
        p = atoms.positions
        off = frame[np.abs(flat[frame, 1]) > 1e-9 * self.spacing]
        present = 2.0 * float(np.median(np.arctan2(p[off, 2], np.abs(p[off, 1]))))
        turn = 0.5 * (self.angle - present)
        if turn != 0.0:  # each half turns about the x axis; the ridge line stays
            half = np.abs(flat[:, 1]) > 1e-9 * self.spacing
            side = np.sign(flat[half, 1])
            c, s = math.cos(turn), math.sin(turn)
            y, z = p[half, 1].copy(), p[half, 2].copy()
            p[half, 1] = c * y - side * s * z
            p[half, 2] = side * s * y + c * z
        p[frame] = fold(flat[frame], self.angle)
        atoms.set_positions(p, apply_constraint=False)
        super().apply(atoms)

    def prolong(self, coarse: Atoms) -> Atoms:
        """This sheet (frame, symmetry, calculator as :meth:`build` makes them) with the
        shape of ``coarse``, a state of the same frame on a coarser or differently
        graded sheet, interpolated quadratically at its nodes
        (:func:`~ase_sheet.mesh.shapes.interpolate`); the frame exactly at the angle."""
        src = scene_of(coarse)
        assert isinstance(src, RidgeScene), src
        for key in ("length", "width", "angle"):
            if getattr(src, key) != getattr(self, key):
                raise ValueError(f"ridge: prolong needs the same {key} ({getattr(src, key)!r}"
                                 f" vs {getattr(self, key)!r})")
        flat = src.mesh
        atoms = self.build()
        atoms.set_positions(shapes.interpolate(
            flat.positions, Topology.from_atoms(flat).triangles, coarse.positions,
            self.mesh.positions, order=2))
        self.apply(atoms)
        return atoms

    def todict(self) -> dict:
        d = {**asdict(self), "J": self.J}
        if not d["band"]:  # the uniform lattice: stored states as they were
            for key in ("band", "band_levels", "band_inner"):
                del d[key]
        elif d["band_inner"] is None:
            del d["band_inner"]
        return d

    # ---- measurements ------------------------------------------------------------------
    def check(self, atoms: Atoms, **_) -> SceneCheck:
        """A ridge: the midpoint bulges into the fold (sag > 0)."""
        sag = float(atoms.positions[self._midpoint(), 2])
        if sag > 0:
            return SceneCheck(True, f"midpoint sag {sag:.4g} a into the fold",
                              details={"sag": sag})
        return SceneCheck(False, f"the midpoint sits {sag:.4g} a on the outer side "
                          "of the frame's crease (an inverted ridge)", branch=True,
                          details={"sag": sag})

    def _midpoint(self) -> int:
        return int(np.argmin(np.linalg.norm(self.mesh.positions[:, :2], axis=1)))

    def measure(self, atoms: Atoms, **_) -> dict:
        """State summary plus ``ridge``: the energy over kappa (all, and in the middle
        half |x| <= X/4), bending / stretching over
        the sheet, over the middle half (|x| <= X/4) and across the midpoint (|x| <=
        spacing/2), the midpoint's sag (a) and the ridge's radius of curvature there."""
        out = state_summary(atoms, self.todict())
        flat = self.mesh.positions
        x, y = flat[:, 0], flat[:, 1]
        ne = atoms.calc.get_node_energies(atoms)
        tol = 1e-9 * self.spacing
        s = self.ridge_spacing  # the lattice's spacing along the ridge line

        def ratio(mask):
            return float(ne["bending"][mask].sum() / ne["stretching"][mask].sum())

        topo = Topology.from_atoms(atoms)
        theta = dihedral_angles(atoms)
        hy = y[topo.hinges[:, :2]]
        hx = x[topo.hinges[:, :2]].mean(axis=1)
        on = np.flatnonzero(np.all(np.abs(hy) < tol, axis=1))
        near = on[np.abs(hx[on]) <= np.abs(hx[on]).min() + tol]
        theta_mid = float(np.abs(theta[near]).mean())
        split = out["state"]["energy_split"]
        kappa = bending_modulus(self.J)
        mid = self._midpoint()
        line = np.flatnonzero(np.abs(y) < tol)
        line = line[np.argsort(x[line])]
        cross = np.flatnonzero(np.abs(x) <= 0.5 * s + tol)
        cross = cross[np.argsort(y[cross])]
        out["ridge"] = {
            "X_over_h": self.length / self.thickness,
            "energy_over_kappa": float(out["state"]["energy"] / kappa),
            # the ridge away from the vertices' cores and the frame's corners
            "energy_middle_over_kappa": float(
                (ne["bending"] + ne["stretching"])[np.abs(x) <= self.length / 4 + tol].sum()
                / kappa),
            "bending_over_stretching": float(split["bending"] / split["stretching"]),
            "bending_over_stretching_middle": ratio(np.abs(x) <= self.length / 4 + tol),
            # a strip of the coarse lattice's spacing, whatever the grading (a strip of
            # the ridge's spacing would weigh the coarse far field's nodes as wide)
            "bending_over_stretching_midpoint": ratio(np.abs(x) <= 0.5 * self.spacing + tol),
            "sag": float(atoms.positions[mid, 2]),
            # a bend theta between triangles whose centroids are spacing/sqrt(3) apart
            "radius_mid": float(s / (math.sqrt(3.0) * theta_mid)),
            "ridge_spacing": s,
            "theta_mid": theta_mid,
        }
        # the maps show densities: per node of the coarsest lattice's area
        w = area_weights(self.mesh, self.spacing) if self.band else 1.0
        out["_profiles"] = {
            "ridge_x": x[line], "ridge_z": atoms.positions[line, 2],
            "cross_y": y[cross], "cross_z": atoms.positions[cross, 2],
            "flat": flat, "triangles": topo.triangles,
            "stretching": ne["stretching"] / w, "bending": ne["bending"] / w,
        }
        return out

    def record(self, m: dict) -> dict:
        r = m["ridge"]
        keys = ("energy_over_kappa", "energy_middle_over_kappa", "bending_over_stretching",
                "bending_over_stretching_middle", "sag", "radius_mid")
        return {**super().record(m), **{k: float(r[k]) for k in keys}}

    def headline(self, m: dict) -> str:
        r = m["ridge"]
        return (f"E/kappa {r['energy_over_kappa']:.4g}, B/S middle "
                f"{r['bending_over_stretching_middle']:.3f}, sag {r['sag']:.4f} a")

    def describe(self, m: dict) -> list[str]:
        r = m["ridge"]
        return [
            f"X/h = {r['X_over_h']:.4g}: E/kappa = {r['energy_over_kappa']:.5g}",
            f"bending / stretching: {r['bending_over_stretching']:.3f} (sheet), "
            f"{r['bending_over_stretching_middle']:.3f} (middle half, |x| <= X/4), "
            f"{r['bending_over_stretching_midpoint']:.3f} (across the midpoint); "
            "asymptotic theory 5",
            f"midpoint sag {r['sag']:.5f} a, ridge radius of curvature {r['radius_mid']:.3f} a",
        ]

    def figures(self, m: dict, stem) -> list[str]:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        p = m["_profiles"]
        fig, axs = plt.subplots(1, 3, figsize=(14, 4.2))
        for ax, key in zip(axs[:2], ("stretching", "bending"), strict=True):
            tc = ax.tripcolor(p["flat"][:, 0], p["flat"][:, 1], p["triangles"],
                              np.log10(p[key] + 1e-300), shading="gouraud")
            per = "per node" if not self.band else "per node area"
            fig.colorbar(tc, ax=ax, label=f"log10 {key} energy {per} (k a^2)")
            ax.set_aspect("equal")
            ax.set_xlabel("x (a), along the ridge")
            ax.set_ylabel("y (a)")
        ax = axs[2]
        ax.plot(p["ridge_x"], p["ridge_z"], ".-", label="ridge line z(x), y = 0")
        ax.plot(p["cross_y"], p["cross_z"], ".-", label="cross-section z(y), x = 0")
        ax.set_xlabel("x or y (a)")
        ax.set_ylabel("z (a)")
        ax.legend()
        r, st = m["ridge"], m["state"]
        fig.suptitle(f"ridge X/h = {r['X_over_h']:.4g}, alpha = {m['scene']['angle']:.3g}: "
                     f"B/S middle {r['bending_over_stretching_middle']:.3f}; "
                     f"fmax {st['fmax']:.1e}")
        fig.tight_layout()
        path = f"{stem}_ridge.png"
        save_figure(fig, path, dpi=90)
        plt.close(fig)
        return [path]
