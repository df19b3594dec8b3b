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
stretching energy inside R/2; the ring's normal force split into a
uniform part and the excess at the take-off points; the curvature along the contact
side's generator (theory: 1/r) and the ratio of principal curvatures at the rim.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import cached_property

import numpy as np
from ase import Atoms
from ase.constraints import FixCartesian

from ..analysis.curvature import triangle_curvatures
from ..analysis.state import state_summary
from ..budget import lattice_nodes
from ..constraints import MirrorSymmetry
from ..material import J_from_thickness, bending_modulus
from ..mesh import shapes
from ..mesh.lattice import Topology
from ..outputs import save_figure
from ..terms import RingSupport
from .base import ParameterError, Scene, SceneCheck, parameter, register_scene, scene_of


@register_scene
@dataclass(frozen=True)
class DConeScene(Scene):
    """A disc of radius ``radius`` pushed at its centre by ``depth`` into a ring."""

    name = "dcone"
    summary = "a d-cone: a disc pushed at its centre into a circular ring"
    log_parameters = frozenset({"thickness", "depth"})
    starts = ("cone",)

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

    def validate(self) -> None:
        super().validate()
        if not self.support + self.tube < self.radius:
            raise ParameterError("support", "dcone: the ring (support + tube) must lie "
                                 f"inside the disc (radius {self.radius})")

    @property
    def J(self) -> float:
        return J_from_thickness(self.thickness, k=self.k)

    @cached_property
    def mesh(self) -> Atoms:
        return shapes.disc(self.radius, spacing=self.spacing)

    def estimated_nodes(self) -> float:
        return lattice_nodes(math.pi * self.radius**2, self.spacing)

    def centre(self) -> int:
        return int(np.argmin(np.linalg.norm(self.mesh.positions[:, :2], axis=1)))

    def ring(self) -> RingSupport:
        return RingSupport((0.0, 0.0, -self.tube), self.support, tube=self.tube,
                           stiffness=self.stiffness)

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
        c = self.centre()
        atoms.set_constraint([MirrorSymmetry.from_atoms(self.mesh, pin="center"),
                              FixCartesian(c, mask=(False, False, True))])
        self.apply(atoms)
        return atoms

    def apply(self, atoms: Atoms) -> None:
        """A new depth moves the held centre (and scales every height by the change);
        thickness, ring and k change in place; a new radius or spacing needs a new sheet."""
        old = atoms.info.get(self.name)
        if isinstance(old, dict):
            for key in ("radius", "spacing"):
                if key in old and old[key] != getattr(self, key):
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
        spacing would exceed the ring's tube radius."""
        if 2 * self.spacing > self.tube:
            return None
        return self.replace(spacing=2 * self.spacing)

    def prolong(self, coarse: Atoms) -> Atoms:
        """This disc with ``coarse``'s shape (a state of :meth:`coarser`) interpolated
        linearly at its nodes (:func:`~ase_sheet.mesh.shapes.interpolate`), mirror-symmetric,
        the centre at -depth."""
        flat = scene_of(coarse).mesh
        atoms = self.build()
        # through the constraints: an image node takes its master's mirror image (the
        # extrapolation beyond the coarse disc's edge need not be symmetric), the
        # centre and the pin keep their held coordinates
        atoms.set_positions(shapes.interpolate(
            flat.positions, Topology.from_atoms(flat).triangles, coarse.positions,
            self.mesh.positions))
        return atoms

    def todict(self) -> dict:
        return {**asdict(self), "J": self.J}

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
        es = ne["stretching"][axis]
        r_core = float("nan")
        for i in range(2, len(axis) - 1):
            if es[i] > es[i - 1] and es[i] >= es[i + 1]:
                y0, y1, y2 = es[i - 1], es[i], es[i + 1]
                den = y0 - 2 * y1 + y2
                shift = 0.5 * (y0 - y2) / den if den < 0 else 0.0
                r_core = float(flat[axis[i], 0] + shift * self.spacing)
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
                self.spacing / self.support),
            "core_radius": r_core, "core_radius_half": r_half,
            "ring_uniform_force_per_degree": uniform,
            "ring_takeoff_excess_ratio": (total - const) / const if const > 0 else float("nan"),
            **gen,
        }
        out["_fields"] = {"flat": flat, "triangles": topo.triangles,
                          "stretching": ne["stretching"], "z": p[:, 2], "contact": f,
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
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        f = m["_fields"]
        x, y = f["flat"][:, 0], f["flat"][:, 1]
        fig, axs = plt.subplots(1, 3, figsize=(15, 4.4))
        tc = axs[0].tripcolor(x, y, f["triangles"], f["z"], shading="gouraud")
        fig.colorbar(tc, ax=axs[0], label="z (a)")
        axs[0].add_patch(plt.Circle((0, 0), self.support, fill=False, color="w", ls="--"))
        tc = axs[1].tripcolor(x, y, f["triangles"], np.log10(f["stretching"] + 1e-300),
                              shading="gouraud")
        fig.colorbar(tc, ax=axs[1], label="log10 stretching energy per node (k a^2)")
        lim = 0.4 * self.support
        axs[1].set_xlim(-lim, lim)
        axs[1].set_ylim(-lim, lim)
        for ax in axs[:2]:
            ax.set_aspect("equal")
            ax.set_xlabel("x (a)")
            ax.set_ylabel("y (a)")
        on = f["contact"] > 0
        axs[2].plot(np.abs(f["theta"][on]), f["contact"][on], ".")
        half = 0.5 * m["dcone"]["lifted_angle"]
        axs[2].axvspan(0, half, color="0.9", label=f"lifted: {2 * half:.1f} deg")
        axs[2].set_xlabel("|azimuth| (deg)")
        axs[2].set_ylabel("ring contact force per node (k a)")
        axs[2].legend()
        d, st = m["dcone"], m["state"]
        fig.suptitle(f"d-cone R = {self.support:g} a, d/R = {d['depth_over_R']:.3g}, h/R = "
                     f"{d['h_over_R']:.3g}, spacing {self.spacing:g}: F = {d['force']:.4g} k a,"
                     f" R_c = {d['core_radius']:.2f} a; fmax {st['fmax']:.1e}")
        fig.tight_layout()
        path = f"{stem}_dcone.png"
        save_figure(fig, path, dpi=90)
        plt.close(fig)
        return [path]
