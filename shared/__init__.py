"""Numpy-only core shared by the solver service and the Blender add-on.

Imports only numpy and the standard library (checked by
``tests/contract/test_import_boundaries.py``), and only relative imports inside the
package, so it can be copied into the add-on and run in Blender's bundled Python.
"""

from .documents.errors import DocumentError, UnsupportedVersion
from .documents.mesh_document import FORMAT, PARAMETER_LABELS, MeshDocument

__all__ = ["FORMAT", "PARAMETER_LABELS", "DocumentError", "MeshDocument", "UnsupportedVersion"]
