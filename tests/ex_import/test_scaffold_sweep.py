"""Every scaffoldmaker 3-D mesh type (its 'Human 1' options where it has them, else the default),
generated, written by zinc and imported: the volume equals zinc's integral, or the import refuses
it for the stated reason. Minutes in all (the colon alone takes ~50 s to generate): a benchmark,
behind the README's sweep figures."""

import importlib
import pkgutil

import numpy as np
import pytest
from ex_meshes import scaffold_text, zinc_region, zinc_volume

from shared.documents.errors import DocumentError
from shared.formats.ex_reader import import_ex
from shared.numerics.geometry import jacobian_determinants
from shared.numerics.quadrature import gauss_tensor

REFUSED = {  # mesh type -> words of the refusal
    "meshtype_3d_boxnetwork1": "position is not exactly one node's value",
    "meshtype_3d_nerve1": "no 3-D elements",
}


def _mesh_types():
    try:
        import scaffoldmaker.meshtypes as mt
    except ImportError:
        return []
    out = []
    for info in sorted(pkgutil.iter_modules(mt.__path__), key=lambda m: m.name):
        if not info.name.startswith("meshtype_3d"):
            continue
        module = importlib.import_module(f"scaffoldmaker.meshtypes.{info.name}")
        classes = [
            c for c in vars(module).values() if isinstance(c, type) and c.__name__.lower() == info.name
        ]
        if classes:
            out.append((info.name, classes[0].__name__))
    return out


@pytest.mark.benchmark
@pytest.mark.parametrize("module,cls", _mesh_types())
def test_every_scaffold_imports_or_is_refused_for_its_reason(tmp_path, module, cls):
    mesh_type = getattr(importlib.import_module(f"scaffoldmaker.meshtypes.{module}"), cls)
    pset = "Human 1" if "Human 1" in mesh_type.getParameterSetNames() else "Default"
    text = scaffold_text(tmp_path, module, cls, pset)
    if module in REFUSED:
        with pytest.raises(DocumentError, match=REFUSED[module]):
            import_ex(text)
        return
    doc, _ = import_ex(text)
    _context, region = zinc_region(text, tmp_path)
    q = gauss_tensor(4)
    ours = float((np.abs(jacobian_determinants(doc.element_values(), q)) @ q.weights).sum())
    ref = zinc_volume(region, 4)
    assert abs(ours - ref) <= 1e-12 * ref  # measured <= 3.1e-14 (the 15,120-element colon)
