"""ASE plugin entry point (group ``ase.ioformats``).

ASE loads every ``ase.ioformats`` entry point whenever ``ase.io`` or ``ase.db`` is
imported.  Loading this one imports :mod:`ase_sheet`, which registers
:class:`~ase_sheet.MirrorSymmetry` with ``ase.constraints``; that is what lets
``ase.io.read`` rebuild the constraint from a frame ASE's own writers filled with it (the
package's own frames keep it in ``atoms.info``, for ASE without ase_sheet:
:func:`ase_sheet.constraints.portable`).  The format itself is a real one: a Wavefront
OBJ export of the sheet's triangles, for viewing in ParaView, Blender or MeshLab
(``ase.io.write('sheet.obj', atoms, format='sheet-obj')``).
"""

from ase.utils.plugins import ExternalIOFormat

sheet_obj = ExternalIOFormat(
    desc="ase_sheet triangulated sheet as Wavefront OBJ (write only)",
    code="1F",
    module="ase_sheet.io",
)
