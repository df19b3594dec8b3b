"""Mirror-symmetry projection of per-node vectors (forces, momenta) in place.

NumPy's row gather/scatter costs ~0.3 ms at side 60 (more than the force kernels'
ASE overhead budget); this loop costs a few microseconds.
"""

from numba import njit

from . import JIT


@njit(**JIT)
def project_mirror(vec, pairs, plane, pin):
    """Replace master/image rows by their symmetric part; zero y on the plane and x
    of ``pin`` (if >= 0).  Returns the removed x component at ``pin``."""
    for p in range(pairs.shape[0]):
        m = pairs[p, 0]
        s = pairs[p, 1]
        x = 0.5 * (vec[m, 0] + vec[s, 0])
        y = 0.5 * (vec[m, 1] - vec[s, 1])
        z = 0.5 * (vec[m, 2] + vec[s, 2])
        vec[m, 0] = x
        vec[m, 1] = y
        vec[m, 2] = z
        vec[s, 0] = x
        vec[s, 1] = -y
        vec[s, 2] = z
    for q in range(plane.shape[0]):
        vec[plane[q], 1] = 0.0
    removed = 0.0
    if pin >= 0:
        removed = vec[pin, 0]
        vec[pin, 0] = 0.0
    return removed


@njit(**JIT)
def mirror_positions(pos, pairs, plane):
    """Set every image to the mirror of its master and y = 0 on the plane."""
    for p in range(pairs.shape[0]):
        m = pairs[p, 0]
        s = pairs[p, 1]
        pos[s, 0] = pos[m, 0]
        pos[s, 1] = -pos[m, 1]
        pos[s, 2] = pos[m, 2]
    for q in range(plane.shape[0]):
        pos[plane[q], 1] = 0.0
