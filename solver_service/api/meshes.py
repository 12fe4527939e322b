"""``/v1/meshes``: store a mesh once, then refer to it by ``mesh_id`` in simulation requests."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, Request, Response
from starlette.concurrency import run_in_threadpool

from shared.documents.document_files import dumps_npz
from shared.documents.mesh_document import MeshDocument
from solver_service.limits import Limits, check_mesh

from ..jobs.store import JobStore
from .body import JSON_BODY, read_document
from .dependencies import IdPath, LimitsDep, StoreDep, WritableStoreDep
from .schemas import ErrorBody, MeshAccepted

router = APIRouter(prefix="/v1/meshes", tags=["meshes"])


def _store_mesh(data: dict[str, Any], store: JobStore, limits: Limits) -> MeshAccepted:
    check_mesh(data, limits)  # sizes and declared counts before any array is converted
    doc = MeshDocument.from_dict(data)
    mesh_id, created = store.add_mesh(doc.digest(), dumps_npz(doc.to_dict()))
    return MeshAccepted(
        id=mesh_id,
        url=f"/v1/meshes/{mesh_id}",
        digest=doc.digest(),
        created=created,
        n_elements=doc.n_elements,
        n_nodes=doc.n_nodes,
    )


@router.post(
    "",
    status_code=201,
    response_model=MeshAccepted,
    responses={422: {"model": ErrorBody}, 413: {"model": ErrorBody}},
    openapi_extra={"requestBody": JSON_BODY},
)
async def upload_mesh(
    request: Request, response: Response, store: WritableStoreDep, limits: LimitsDep
) -> MeshAccepted:
    """Validate and store a mesh document (JSON or NPZ); an identical mesh keeps its id (200)."""
    data = await read_document(request, limits, check="mesh")
    accepted = await run_in_threadpool(_store_mesh, data, store, limits)
    if not accepted.created:
        response.status_code = 200
    response.headers["Location"] = accepted.url
    return accepted


@router.get("/{mesh_id}", responses={404: {"model": ErrorBody}, 200: {"content": {"application/x-npz": {}}}})
def download_mesh(mesh_id: IdPath, store: StoreDep) -> Response:
    """The stored mesh document (NPZ encoding)."""
    blob = store.mesh_bytes(mesh_id)
    if blob is None:
        raise HTTPException(404, f"no mesh with id {mesh_id}")
    return Response(blob, media_type="application/x-npz")
