"""The developable cone: a disc pushed at its centre into a circular ring.

Cerda, Chaieb, Melo & Mahadevan, Nature 401, 46 (1999); Cerda & Mahadevan, Proc. R.
Soc. A 461, 671 (2005); Liang & Witten, Phys. Rev. E 71, 016612 (2005) (paper Sec. II).
A disc of radius ``radius`` rests on a ring of radius ``support`` (a torus whose
cross-section has radius ``tube``, top at z = 0: :class:`~ase_sheet.RingSupport`); its
centre node is held at z = -``depth`` (displacement control: the pushing force is that
node's reaction, which the ring's net force balances).  Beyond a small depth the cone
buckles: a sector lifts off the ring.  Mirror symmetry y -> -y through the lifted
sector's axis (+x) is imposed, and the start lifts that sector so that the relaxation
does not land on the axisymmetric or a two-fold state.

Measurements: the pushing force; the lifted sector's angle (between the contact nodes
nearest the +x axis on either side); the core radius R_c (the crescent's distance from
the tip: the stretching maximum on the lifted axis) and the radius holding half the
stretching energy inside R/2; the ring's normal force split into a uniform part and
the excess at the take-off points; the curvature along the contact
side's generator (theory: 1/r) and the ratio of principal curvatures at the rim.

A graded sheet puts the resolution where the physics is: the annulus |r - R| <
``ring_band`` where the sheet meets the ring and the disc r < ``core`` about the tip
refined to ``spacing``/2, and ``levels`` - 1 times more inside them (each level's
regions two of the last level's spacings inside its own), by
:func:`~ase_sheet.mesh.refinement.refine`; the ring then acts per area (node weights
:func:`~ase_sheet.mesh.refinement.area_weights`), so that refining changes no physics.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import cached_property
from typing import cast

import numpy as np
from ase import Atoms
from ase.constraints import FixCartesian

from ..analysis.curvature import triangle_curvatures
from ..analysis.fields import peak_position
from ..analysis.state import state_summary
from ..budget import lattice_nodes
from ..constraints import MirrorSymmetry
from ..material import J_from_thickness, bending_modulus
from ..mesh import shapes
from ..mesh.lattice import Topology
from ..mesh.refinement import area_weights, refine
from ..terms import RingSupport
from .base import ParameterError, Scene, SceneCheck, parameter, register_scene, scene_of
from .dcone_figure import draw_state


@register_scene
@dataclass(frozen=True)
class DConeScene(Scene):
    """A disc of radius ``radius`` pushed at its centre by ``depth`` into a ring."""

    name = "dcone"
    summary = "a d-cone: a disc pushed at its centre into a circular ring"
    log_parameters = frozenset({"thickness", "depth"})
    starts = ("cone",)
    in_place = frozenset({"depth", "support", "thickness", "tube", "stiffness", "k"})

    radius: float = parameter(24.0, "disc radius R_p (a)", minimum=2.0)
    support: float = parameter(16.0, "ring radius R (a), below the disc's", minimum=1.0)
    depth: float = parameter(1.6, "the centre's depth d below the ring's top (a)",
                             minimum=0.0)
    thickness: float = parameter(0.1, "h (a); J = k h^2 / 8", minimum=0.0)
    tube: float = parameter(1.0, "radius of the ring's cross-section (a)", minimum=0.0)
    stiffness: float = parameter(20.0, "the ring's contact stiffness (k)", minimum=0.0)
    spacing: float = parameter(1.0, "the mesh's lattice spacing (a)", minimum=0.0)
    lift: float = parameter(0.5, "start: the lifted sector's height at the ring, in d",
                            minimum=0.0)
    k: float = parameter(1.0, "spring constant (k)", minimum=0.0)
    # a graded sheet: the annulus at the ring and the disc at the tip at spacing/2
    # (/4, ... for more levels); 0 and 0 keep the uniform lattice
    ring_band: float = parameter(0.0, "half-width (a) of the annulus |r - R| < ring_band "
                                 "refined where the sheet meets the ring (0: none)",
                                 minimum=0.0, exclusive=False)
    core: float = parameter(0.0, "radius (a) of the disc about the tip refined (0: none)",
                            minimum=0.0, exclusive=False)
    levels: int = parameter(1, "refinement levels in the annulus and the core disc "
                            "(spacing/2, /4, ...), each two of the last level's spacings "
                            "inside the last", minimum=1, exclusive=False)

    def validate(self) -> None:
        if isinstance(self.levels, bool) or not isinstance(self.levels, (int, np.integer)):
            raise ParameterError("levels", f"dcone: levels must be an integer, got "
                                 f"{self.levels!r}")
        super().validate()
        if not self.support + self.tube < self.radius:
            raise ParameterError("support", "dcone: the ring (support + tube) must lie "
                                 f"inside the disc (radius {self.radius})")
        if not (self.ring_band or self.core):
            if self.levels != 1:
                raise ParameterError("levels", "dcone: levels needs a refined region "
                                     "(ring_band or core > 0)")
            return
        if self.ring_band and not self.support + self.ring_band <= self.radius - 2 * self.spacing:
            raise ParameterError("ring_band", "dcone: the refined annulus must stay two "
                                 f"spacings inside the disc (ring_band <= "
                                 f"{self.radius - 2 * self.spacing - self.support:g} a)")
        for name in ("ring_band", "core"):
            size = getattr(self, name)
            last = size - self._shrink(self.levels - 1)
            finest = self.spacing / 2 ** (self.levels - 1)
            if size and not last >= finest:
                raise ParameterError(name, f"dcone: {self.levels} levels leave the "
                                     f"innermost {name} {last:g} a, below its level's spacing "
                                     f"{finest:g} a")

    def _shrink(self, level: int) -> float:
        """How far (a) level ``level``'s regions lie inside the first's: two spacings of
        each level before it."""
        return sum(2 * self.spacing / 2**j for j in range(1, level + 1))

    @property
    def graded(self) -> bool:
        return bool(self.ring_band or self.core)

    def regions(self) -> list[tuple[float, float]]:
        """Each level's (annulus half-width, core radius) in a, outermost first (0: that
        region not refined); [] on the uniform lattice."""
        if not self.graded:
            return []
        out = []
        for level in range(self.levels):
            d = self._shrink(level)
            out.append((max(self.ring_band - d, 0.0) if self.ring_band else 0.0,
                        max(self.core - d, 0.0) if self.core else 0.0))
        return out

    @property
    def ring_spacing(self) -> float:
        """The lattice spacing (a) where the sheet meets the ring."""
        return self.spacing / 2**self.levels if self.ring_band else self.spacing

    @property
    def core_spacing(self) -> float:
        """The lattice spacing (a) at the tip."""
        return self.spacing / 2**self.levels if self.core else self.spacing

    @property
    def J(self) -> float:
        return J_from_thickness(self.thickness, k=self.k)

    @cached_property
    def mesh(self) -> Atoms:
        """The flat disc, refined in the annulus and the core disc on a graded sheet
        (both symmetric about y = 0, so :class:`MirrorSymmetry` applies)."""
        sheet = shapes.disc(self.radius, spacing=self.spacing)
        R = self.support
        for band, core in self.regions():
            sheet = refine(sheet, lambda c, w=band, r0=core: (
                (np.abs(np.hypot(c[:, 0], c[:, 1]) - R) < w)
                | (np.hypot(c[:, 0], c[:, 1]) < r0)))
        return sheet

    @cached_property
    def node_weights(self) -> np.ndarray | None:
        """(N,) each node's share of the flat area in units of a node at ``spacing``
        on a graded disc (the ring's per-area weights); None on the uniform disc."""
        return area_weights(self.mesh, self.spacing) if self.graded else None

    def estimated_nodes(self) -> float:
        """The disc's nodes and those each level adds (three per node of its regions at
        the spacing before)."""
        n = lattice_nodes(math.pi * self.radius**2, self.spacing)
        for level, (band, core) in enumerate(self.regions()):
            area = 4 * math.pi * self.support * band + math.pi * core**2
            n += 3 * lattice_nodes(area, self.spacing / 2**level)
        return n

    def centre(self) -> int:
        return int(np.argmin(np.linalg.norm(self.mesh.positions[:, :2], axis=1)))

    def ring(self) -> RingSupport:
        """The ring; per area on a graded sheet (a node's weight its share of the flat
        area in units of a node at ``spacing``)."""
        return RingSupport((0.0, 0.0, -self.tube), self.support, tube=self.tube,
                           stiffness=self.stiffness, weights=self.node_weights)

    def terms(self) -> list:
        return [self.ring()]

    def build(self, start: str | None = None) -> Atoms:
        """The cone z = -d (1 - r/R) with the sector about +x lifted by ``lift`` d
        (r/R)^2 cos^8(theta/2); the centre held at -d, mirror symmetry, x pinned."""
        if start not in (None, "cone"):
            raise ValueError(f"dcone: start must be 'cone', got {start!r}")
        atoms = self.mesh.copy()
        p = atoms.positions
        r = np.hypot(p[:, 0], p[:, 1])
        theta = np.arctan2(p[:, 1], p[:, 0])
        R, d = self.support, self.depth
        p[:, 2] = -d * (1 - r / R) + self.lift * d * (r / R) ** 2 * np.cos(theta / 2) ** 8
        atoms.positions = p
        atoms.set_constraint([MirrorSymmetry.from_atoms(self.mesh, pin="center"),
                              FixCartesian(self.centre(), mask=(False, False, True))])
        self.apply(atoms)
        return atoms

    def apply(self, atoms: Atoms) -> None:
        """A new depth moves the held centre (and scales every height by the change);
        thickness, ring and k change in place; a new radius, spacing or grading needs a
        new sheet."""
        old = atoms.info.get(self.name)
        if isinstance(old, dict):
            for key in ("radius", "spacing", "ring_band", "core", "levels"):
                if old.get(key, type(self).__dataclass_fields__[key].default) != getattr(
                        self, key):
                    raise ValueError(f"dcone: {key} changes the mesh; build a new sheet")
        if len(atoms) != len(self.mesh):
            raise ValueError(f"dcone: {len(atoms)} atoms, the scene's disc has {len(self.mesh)}")
        c = self.centre()
        p = atoms.positions
        present = -float(p[c, 2])
        if present > 0 and present != self.depth:
            p[:, 2] *= self.depth / present
        p[c, 2] = -self.depth
        atoms.set_positions(p, apply_constraint=False)
        super().apply(atoms)

    # a coarser level needs the ring's cross-section resolved: measured at tube 1 a,
    # spacing 1 (the default scene) is the coarsest the d-cone study uses
    coarse_levels = 2

    def coarser(self) -> DConeScene | None:
        """The same disc on a mesh of twice the spacing (k and J unchanged: the
        equilateral lattice's moduli do not depend on the spacing), or None when the
        spacing would exceed the ring's tube radius; a graded scene's is its uniform
        sheet."""
        if self.graded:
            return self.replace(ring_band=0.0, core=0.0, levels=1)
        if 2 * self.spacing > self.tube:
            return None
        return self.replace(spacing=2 * self.spacing)

    def prolong(self, coarse: Atoms) -> Atoms:
        """This disc with ``coarse``'s shape (a state of :meth:`coarser`) interpolated
        linearly at its nodes (:func:`~ase_sheet.mesh.shapes.interpolate`), mirror-symmetric,
        the centre at -depth."""
        flat = cast(DConeScene, scene_of(coarse)).mesh
        atoms = self.build()
        # through the constraints: an image node takes its master's mirror image (the
        # extrapolation beyond the coarse disc's edge need not be symmetric), the
        # centre and the pin keep their held coordinates
        atoms.set_positions(shapes.interpolate(
            flat.positions, Topology.from_atoms(flat).triangles, coarse.positions,
            self.mesh.positions))
        return atoms

    def todict(self) -> dict:
        d = {**asdict(self), "J": self.J}
        if not self.graded:  # the uniform lattice: stored states as they were
            for key in ("ring_band", "core", "levels"):
                del d[key]
        return d

    # ---- measurements ------------------------------------------------------------------
    def _contact(self, atoms: Atoms):
        """(contact force per node (N,), azimuth in degrees (N,), the take-off angle:
        the smallest |azimuth| of a node touching the ring (1e-3 of the largest
        contact force), None where nothing touches)."""
        p = atoms.positions
        f = self.ring().contact_forces(p)
        theta = np.degrees(np.arctan2(p[:, 1], p[:, 0]))
        if not f.max() > 0:
            return f, theta, None
        return f, theta, float(np.abs(theta[f > 1e-3 * f.max()]).min())

    def check(self, atoms: Atoms, **_) -> SceneCheck:
        """A d-cone: the ring touched, and a sector about +x lifted off it."""
        _, _, take_off = self._contact(atoms)
        if take_off is None:
            return SceneCheck(False, "the sheet does not touch the ring")
        if take_off < 1e-9:
            return SceneCheck(False, "no sector about +x is lifted (axisymmetric or "
                              "buckled elsewhere)", branch=True, details={"lifted": 0.0})
        lifted = 2.0 * take_off
        return SceneCheck(True, f"a d-cone: a {lifted:.1f} degree sector lifted off the ring",
                          details={"lifted": lifted})

    def measure(self, atoms: Atoms, **_) -> dict:
        """State summary plus ``dcone``: force F (k a) and F R / kappa, the lifted angle
        (degrees), the crescent's distance R_c (a) and the half-stretching radius
        (a), the ring force's take-off excess over its
        uniform part, the generator's curvature exponent and the rim's ratio of
        principal curvatures."""
        out = state_summary(atoms, self.todict())
        kappa = bending_modulus(self.J)
        c = self.centre()
        force = float(atoms.get_forces(apply_constraint=False)[c, 2])  # = dE/d(depth)
        p = atoms.positions
        flat = self.mesh.positions
        f, theta, take_off = self._contact(atoms)
        if take_off is None:  # nothing touches: no contact measurements
            take_off = float("nan")
        # the ring's normal force: uniform part from the contact arc away from the
        # take-off points (binned per 10 degrees), the rest is the take-off excess
        a_abs = np.abs(theta)
        arc = 180.0 - take_off
        bins = (np.arange(take_off + 20.0, 180.0 + 1e-9, 10.0) if math.isfinite(take_off)
                else np.zeros(0))
        per_deg = [f[(a_abs >= lo) & (a_abs < lo + 10.0)].sum() / (2 * 10.0)
                   for lo in bins[:-1]]
        uniform = float(np.median(per_deg)) if per_deg else float("nan")
        topo = Topology.from_atoms(atoms)
        total = float(f.sum())
        const = uniform * 2 * arc
        # the crescent: the first local maximum of the stretching on the lifted axis
        # (+x) beyond the tip's own peak, refined by a parabola through its neighbours;
        # NaN where the lattice does not separate it from the tip
        ne = atoms.calc.get_node_energies(atoms)
        tol = 1e-9 * self.spacing
        axis = np.flatnonzero((np.abs(flat[:, 1]) < tol) & (flat[:, 0] > -tol)
                              & (flat[:, 0] < 0.5 * self.support))
        axis = axis[np.argsort(flat[axis, 0])]
        # per area on a graded sheet (a refined node holds less of it)
        es = ne["stretching"][axis] / (nw[axis] if (nw := self.node_weights) is not None else 1)
        xs = flat[axis, 0]
        r_core = float("nan")
        for i in range(2, len(axis) - 1):
            if es[i] > es[i - 1] and es[i] >= es[i + 1]:
                r_core = peak_position(xs[i - 1:i + 2], es[i - 1:i + 2])
                break
        # where stretching concentrates: the radius holding half of the stretching
        # energy inside R/2 (the ring's contact zone left out)
        r_flat = np.hypot(flat[:, 0], flat[:, 1])
        inside = np.flatnonzero(r_flat < 0.5 * self.support)
        order = inside[np.argsort(r_flat[inside])]
        cum = np.cumsum(ne["stretching"][order])
        r_half = float(r_flat[order[np.searchsorted(cum, 0.5 * cum[-1])]])
        gen = self._generator_curvature(atoms, topo, r_core)
        out["dcone"] = {
            "force": force, "force_R_over_kappa": force * self.support / kappa,
            "ring_force": float(atoms.calc.get_term_forces(atoms)[0, 2]),
            "depth_over_R": self.depth / self.support, "h_over_R": self.thickness / self.support,
            "lifted_angle": 2.0 * take_off, "angle_resolution": math.degrees(
                self.ring_spacing / self.support),
            "core_radius": r_core, "core_radius_half": r_half,
            "ring_uniform_force_per_degree": uniform,
            "ring_takeoff_excess_ratio": (total - const) / const if const > 0 else float("nan"),
            **gen,
        }
        # the map shows a density on a graded disc (a refined node holds less area)
        w = self.node_weights if self.graded else 1.0
        out["_fields"] = {"flat": flat, "triangles": topo.triangles,
                          "stretching": ne["stretching"] / w, "z": p[:, 2], "contact": f,
                          "theta": theta}
        return out

    def _generator_curvature(self, atoms: Atoms, topo: Topology, r_core: float) -> dict:
        """Slope of log |largest principal curvature| against log r along the contact
        side's generator (-x axis, |y| < spacing), from 2 R_c to 0.8 R, and the ratio
        k_small / k_large (signed) there at the rim (|r - R| < 1.5 spacing)."""
        cv = triangle_curvatures(atoms)
        cen = self.mesh.positions[topo.triangles].mean(axis=1)
        x, y = cen[:, 0], cen[:, 1]
        r = np.hypot(x, y)
        big = np.where(np.abs(cv.k1) >= np.abs(cv.k2), cv.k1, cv.k2)
        small = np.where(np.abs(cv.k1) >= np.abs(cv.k2), cv.k2, cv.k1)
        axis = cv.valid & (x < 0) & (np.abs(y) < self.spacing)
        inner = 2 * r_core if np.isfinite(r_core) else 0.2 * self.support
        sel = axis & (r > inner) & (r < 0.8 * self.support)
        slope = float("nan")
        if sel.sum() >= 3:
            slope = float(np.polyfit(np.log(r[sel]), np.log(np.abs(big[sel])), 1)[0])
        rim = axis & (np.abs(r - self.support) < 1.5 * self.spacing)
        ratio = float(np.median(small[rim] / big[rim])) if rim.any() else float("nan")
        return {"generator_curvature_slope": slope, "rim_curvature_ratio": ratio}

    def record(self, m: dict) -> dict:
        d = m["dcone"]
        keys = ("force", "lifted_angle", "core_radius", "core_radius_half",
                "ring_takeoff_excess_ratio",
                "generator_curvature_slope", "rim_curvature_ratio")
        return {**super().record(m), **{k: float(d[k]) for k in keys}}

    def headline(self, m: dict) -> str:
        d = m["dcone"]
        return (f"F {d['force']:.4g} k a, lifted {d['lifted_angle']:.1f} deg, "
                f"R_c {d['core_radius']:.2f} a")

    def describe(self, m: dict) -> list[str]:
        d = m["dcone"]
        return [
            f"pushing force F = {d['force']:.6g} k a (ring: {d['ring_force']:.6g}); "
            f"F R / kappa = {d['force_R_over_kappa']:.4g} at d/R = {d['depth_over_R']:.4g}",
            f"lifted sector {d['lifted_angle']:.1f} deg (+- {d['angle_resolution']:.1f}: "
            "one spacing on the ring)",
            f"crescent on the lifted axis at {d['core_radius']:.2f} a from the tip; half the "
            f"stretching inside R/2 lies within {d['core_radius_half']:.2f} a",
            f"ring force: take-off excess / uniform part = {d['ring_takeoff_excess_ratio']:.3f}",
            f"generator curvature ~ r^{d['generator_curvature_slope']:.3f} (theory -1); "
            f"rim k_small/k_large = {d['rim_curvature_ratio']:.3f}",
        ]

    def figures(self, m: dict, stem) -> list[str]:
        return [draw_state(m, stem, self.support, self.spacing, per_area=self.graded)]
