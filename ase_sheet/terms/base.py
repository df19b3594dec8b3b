"""The external-term contract: :class:`ExternalTerm`, its stored form and checks."""

from __future__ import annotations

import base64
import math
import numbers
import zlib
from abc import ABC, abstractmethod
from inspect import isabstract
from typing import Any

import numpy as np
import scipy.sparse as sp
from ase.io.jsonio import encode

from ..faults import TermError
from ..kernels.potentials import add_rows, to_rows
from ..trust import named_module

_REGISTRY: dict[tuple[str, str], type] = {}


def register_term(cls: type) -> type:
    """Class decorator: make ``cls`` rebuildable from its ``todict()`` even where its
    module cannot be imported by name (importable modules need no registration)."""
    _REGISTRY[(cls.__module__, cls.__name__)] = cls
    return cls


def term_from_dict(d: dict[str, Any]) -> ExternalTerm:
    """The term a ``todict()`` describes: ``{"name", "module", "kwargs"}`` (a
    description without "module", as stored before it existed, is looked up by name).
    The module is imported only as :mod:`ase_sheet.trust` allows: a file never
    chooses what code runs (:class:`~ase_sheet.trust.UntrustedModule` says how to
    allow one)."""
    if isinstance(d, ExternalTerm):
        return d
    if not isinstance(d, dict) or not isinstance(d.get("name"), str) \
            or not isinstance(d.get("kwargs"), dict):
        raise ValueError(f"not an ase_sheet term description: {d!r}")
    name, module = d["name"], d.get("module")
    cls = _REGISTRY.get((module, name)) if module else next(
        (c for (_, n), c in _REGISTRY.items() if n == name), None)
    if cls is None and module:
        cls = getattr(named_module(module, f"term {name!r}"), name, None)
        cls = _REGISTRY.get((module, name), cls)  # its import may have registered it
    if not (isinstance(cls, type) and issubclass(cls, ExternalTerm)) or isabstract(cls):
        raise ValueError(f"not an ase_sheet term description: {d!r}")
    try:
        return cls(**d["kwargs"])
    except TypeError as exc:  # arguments that do not fit the class
        raise ValueError(f"term {name!r}: its stored arguments do not fit: {exc}") from exc


class ExternalTerm(ABC):
    """An external field on the sheet's nodes (energy units; lengths in a).

    Write the three abstract methods.  ``energy_forces`` gets coordinates as rows,
    ``pos_t`` (3, N) (x, y, z), adds -dU/dr into rows ``forces_t`` (3, N) (contiguous
    rows vectorise) and, if ``node_energies`` is given, each node's energy into it (N,);
    it returns U.  ``hessian_blocks`` adds d2U/dr_i dr_i into ``blocks`` (N, 3, 3).
    ``todict`` returns ``self.term_dict(**kwargs)``: the keyword arguments that rebuild
    the term.  A term that couples nodes (U depends on r_i and r_j together) also
    overrides ``hessian_couplings``: its d2U/dr_i dr_j blocks for i != j as sparse
    triplets (rows, cols, values) indexing the (3N, 3N) Hessian (row 3i + c).  The
    calculator computes the term's net force on the sheet
    (``calc.get_term_forces()``); a term whose kernel already sums it may set
    ``provides_net_force = True`` and keep it in ``self.net_force`` (3,).

    Two declarations say what its couplings may be (checked at every Hessian,
    :func:`checked_couplings`): ``couples_distant`` for couplings between nodes that
    share no bond (a tether between distant parts, a self-contact), ``changing_pattern``
    for couplings that come and go with the state (a contact: Newton then analyses its
    factorisation again when the pattern grows, and recycles it while it does not).
    """

    provides_net_force: bool = False
    couples_distant: bool = False
    changing_pattern: bool = False

    @abstractmethod
    def energy_forces(
        self, pos_t: np.ndarray, forces_t: np.ndarray, node_energies: np.ndarray | None
    ) -> float:
        """Return U; add forces into ``forces_t`` (3, N), node energies into (N,)."""

    @abstractmethod
    def hessian_blocks(self, positions: np.ndarray, blocks: np.ndarray) -> None:
        """Add d2U/dr_i dr_i into ``blocks`` (N, 3, 3); ``positions`` (N, 3)."""

    @abstractmethod
    def todict(self) -> dict[str, Any]:
        """``self.term_dict(**kwargs)`` with the arguments that rebuild this term."""

    def check_nodes(self, n_nodes: int) -> None:
        """Raise ValueError if this term does not fit a sheet of ``n_nodes`` nodes (node
        indices beyond it, per-node arrays of another length); the calculator calls it
        when it meets a sheet.  Default: any sheet fits."""
        return None

    def hessian_couplings(self, positions: np.ndarray):
        """Off-diagonal node blocks d2U/dr_i dr_j (i != j) as (rows, cols, values) of
        the (3N, 3N) Hessian, or None (default: the term acts on each node alone)."""
        return None

    def term_dict(self, **kwargs) -> dict[str, Any]:
        """The stored form: class name, its module and JSON-ready ``kwargs``."""
        cls = type(self)
        return {"name": cls.__name__, "module": cls.__module__, "kwargs": kwargs}


#: Key of a packed array in a term's stored form (:func:`pack_array`).
PACKED = "float64_zlib_base64"


def pack_array(values: np.ndarray) -> dict[str, Any]:
    """A float array's JSON-ready stored form, bit-exact: its float64 bytes compressed
    (zlib) in base64.  A graded sheet's per-area weights take a few hundred distinct
    values, so they pack ~30x smaller than a list of numbers (each of a scene's six
    potentials stores its own)."""
    raw = np.ascontiguousarray(values, dtype="<f8").tobytes()
    return {PACKED: base64.b64encode(zlib.compress(raw, 6)).decode("ascii"),
            "size": int(np.size(values))}


def unpack_array(stored) -> np.ndarray:
    """The array :func:`pack_array` stored, or ``stored`` itself as floats (a list: the
    form written before packing existed).  The packed bytes are inflated only up to the
    size the record claims: a crafted record cannot make a small file a huge array."""
    if isinstance(stored, dict) and PACKED in stored:
        size = stored.get("size")
        if isinstance(size, bool) or not isinstance(size, int) or size < 0:
            raise ValueError(f"a packed array needs its size (a count >= 0), got {size!r}")
        try:
            inflate = zlib.decompressobj()
            raw = inflate.decompress(base64.b64decode(stored[PACKED]), 8 * size + 1)
        except (zlib.error, ValueError, TypeError) as exc:
            raise ValueError(f"a packed array that does not decode: {exc}") from None
        if len(raw) != 8 * size or inflate.unconsumed_tail or not inflate.eof:
            held = "more" if len(raw) > 8 * size else f"{len(raw) / 8:g}"
            raise ValueError(f"a packed array of {size} numbers holds {held}")
        return np.frombuffer(raw, dtype="<f8").astype(float)
    return np.array(stored, dtype=float)


#: Numbers a sheet of N nodes may store in one array: per node, per coordinate, per bond
#: or hinge (about 3N each), with room to spare.
PACKED_PER_NODE = 10


def check_packed(record, limit: int, where: str = "the record") -> None:
    """Refuse (ValueError) any packed array in ``record`` (nested dicts and lists, e.g.
    a calculator's parameters) that claims more than ``limit`` numbers: checked before
    anything is inflated (a sheet of N nodes stores per-node or per-bond values)."""
    stack = [record]
    while stack:
        item = stack.pop()
        if isinstance(item, dict):
            if PACKED in item:
                size = item.get("size")
                if not isinstance(size, int) or isinstance(size, bool) or not 0 <= size <= limit:
                    raise ValueError(f"{where}: a packed array claims {size!r} numbers; "
                                     f"this sheet stores at most {limit}")
                continue
            stack.extend(item.values())
        elif isinstance(item, (list, tuple)):
            stack.extend(item)


def node_indices(nodes) -> np.ndarray:
    """``nodes`` (an index or a list of them) as an int64 array, or ValueError naming
    what is not a node index (a float, a bool, a number past int64)."""
    flat = np.atleast_1d(np.asarray(nodes, dtype=object)).ravel()
    if any(isinstance(i, bool) or not isinstance(i, numbers.Integral) for i in flat) \
            or any(not -2**63 <= int(i) < 2**63 for i in flat):
        raise ValueError(f"nodes must be an index or a list of indices, got {nodes!r}")
    return np.atleast_1d(np.asarray(nodes, dtype=np.int64))


def _checked_vector(name: str, value, unit: bool = False) -> np.ndarray:
    v = np.array(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    if unit:
        norm = float(np.linalg.norm(v))
        if norm == 0:
            raise ValueError(f"{name} must not be zero")
        if abs(norm - 1.0) > 1e-15:  # a stored unit vector reads back bit for bit
            v = v / norm
    v.flags.writeable = False
    return v


def _real(name: str, value) -> float:
    """``value`` as a float if it is a real number (not a string, not a bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
    return float(value)


def _checked_positive(name: str, value) -> float:
    value = _real(name, value)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return value


def _checked_weights(weights) -> np.ndarray | None:
    """Per-node weights (N,) of a one-body term (plain or packed, :func:`pack_array`),
    read-only; None stays None (1 on every node)."""
    if weights is None:
        return None
    w = unpack_array(weights)
    if w.ndim != 1 or not np.all(np.isfinite(w)) or (w < 0).any():
        raise ValueError("weights must be one finite number >= 0 per node")
    w.flags.writeable = False
    return w


def node_block_triplets(a: np.ndarray, b: np.ndarray, blocks: np.ndarray):
    """(rows, cols, values) placing ``blocks`` (M, 3, 3) at node pairs (a[m], b[m]) of a
    (3N, 3N) matrix (row 3 a + c, column 3 b + d)."""
    a, b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
    c = np.arange(3)
    rows = (3 * a[:, None, None] + c[None, :, None]) + 0 * c[None, None, :]
    cols = (3 * b[:, None, None] + c[None, None, :]) + 0 * c[None, :, None]
    return rows.ravel(), cols.ravel(), np.asarray(blocks, dtype=float).ravel()


def checked_couplings(term: ExternalTerm, index: int, couplings, topology,
                      seen: dict) -> tuple:
    """``couplings`` (rows, cols, values) of term ``index`` if they keep its declarations,
    else :class:`~ase_sheet.faults.TermError`: node pairs that share no bond of
    ``topology`` only with ``couples_distant``, a pattern other than its last one's
    (kept in ``seen``) only with ``changing_pattern``."""
    rows = np.asarray(couplings[0], dtype=np.int64)
    cols = np.asarray(couplings[1], dtype=np.int64)
    name = f"term {index} ({type(term).__name__})"
    if not term.couples_distant:
        i, j = rows // 3, cols // 3
        off = i != j
        n = topology.n_nodes
        keys = np.minimum(i[off], j[off]) * n + np.maximum(i[off], j[off])
        bonds = topology.bonds[:, 0] * n + topology.bonds[:, 1]
        if not np.isin(keys, bonds).all():
            raise TermError(f"{name} couples nodes that share no bond: declare "
                            "couples_distant = True on its class")
    if not term.changing_pattern:
        pattern = (len(rows), zlib.crc32(np.ascontiguousarray(rows).data),
                   zlib.crc32(np.ascontiguousarray(cols).data))
        if seen.setdefault(index, pattern) != pattern:
            raise TermError(f"{name}'s Hessian couplings changed their pattern: declare "
                            "changing_pattern = True on its class")
    return couplings


def check_terms(terms, n_nodes: int) -> None:
    for t, term in enumerate(terms):
        try:
            term.check_nodes(n_nodes)
        except ValueError as exc:
            raise ValueError(f"term {t} ({type(term).__name__}): {exc}") from None


def stored_form(term: ExternalTerm) -> dict:
    """``term.todict()``, checked: the class's name and module and JSON-ready keyword
    arguments (what ASE writes into every frame and row), or ValueError saying what is
    wrong, so a state never goes out that cannot be read back."""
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


def coupling_matrix(couplings: list, n: int):
    """The sum of terms' (rows, cols, values) node-coupling blocks as a CSR (n, n)."""
    rows = np.concatenate([np.asarray(c[0], dtype=np.int64) for c in couplings])
    cols = np.concatenate([np.asarray(c[1], dtype=np.int64) for c in couplings])
    vals = np.concatenate([np.asarray(c[2], dtype=float) for c in couplings])
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))


def external_energy_forces(terms: list, pos: np.ndarray, rows: np.ndarray, forces: np.ndarray,
                           node_energies: np.ndarray | None) -> tuple[float, np.ndarray]:
    """Sum ``terms`` at positions ``pos`` (N, 3): their forces added into ``forces`` (N,
    3), node energies into ``node_energies`` (N,) if given; ``rows`` (2, 3, N) scratch.
    Returns (energy, each term's net force (n_terms, 3)); a term's non-finite energy is
    a FloatingPointError, its non-finite forces a TermError, both naming it."""
    ep = 0.0
    net = np.zeros((len(terms), 3))
    if not terms:
        return ep, net
    pos_t, forces_t = rows
    to_rows(pos, pos_t)
    forces_t.fill(0.0)
    for t, term in enumerate(terms):
        if term.provides_net_force:
            e = term.energy_forces(pos_t, forces_t, node_energies)
            net[t] = term.net_force
        else:  # the term's net force: what it added to the running sum
            before = forces_t.sum(axis=1)
            e = term.energy_forces(pos_t, forces_t, node_energies)
            net[t] = forces_t.sum(axis=1) - before
        what = f"term {t} ({type(term).__name__})"
        if not math.isfinite(e):  # the state at the term's singularity
            raise FloatingPointError(f"{what} returned a non-finite energy ({e})")
        # a NaN anywhere in its forces makes their sum NaN: one check per term
        if not (np.isfinite(net[t]).all()
                and (not term.provides_net_force or np.isfinite(forces_t.sum()))):
            raise TermError(f"{what} returned non-finite forces (net {net[t]}) with a "
                            f"finite energy ({e})")
        ep += e
    add_rows(forces, forces_t)
    return ep, net
