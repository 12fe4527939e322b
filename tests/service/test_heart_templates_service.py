"""The service accepts the biventricular and four-chamber meshes (with nodal fibres) as mesh documents."""

from __future__ import annotations

import pytest

from shared.physiology.fibres import with_template_fibres
from shared.templates import TEMPLATES


@pytest.mark.parametrize("name", ["biventricular", "four-chamber"])
def test_post_heart_template(client, name):
    doc = with_template_fibres(TEMPLATES[name]())
    mesh_id = client.upload_mesh(doc.to_dict())
    assert isinstance(mesh_id, str) and len(mesh_id) == 32
    assert client.upload_mesh(doc.to_dict()) == mesh_id  # content-addressed: the same document again
