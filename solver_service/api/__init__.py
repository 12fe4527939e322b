"""HTTP routes of the solver service (v1). Thin: parse, hand to :mod:`solver_service.jobs`, return.

The OpenAPI document is served at ``/openapi.json`` (interactive at ``/docs``). A session::

    hermite-heart serve --port 8000 --data-dir ./heart-data --workers 2

    # store a mesh once, then refer to it by id
    hermite-heart template lv-ellipsoid --out lv.json
    curl -s -H 'Content-Type: application/json' --data-binary @lv.json localhost:8000/v1/meshes
    #   -> 201 {"id": "3f…", "url": "/v1/meshes/3f…", "digest": "…", "created": true, …}

    # submit (mesh inline under "mesh", or "mesh_id"); validated before it is queued
    curl -s -H 'Content-Type: application/json' -d @request.json localhost:8000/v1/simulations
    #   -> 202 {"id": "9a…", "url": "/v1/simulations/9a…", "state": "queued", "links": {…}}
    #   -> 422 {"detail": [{"path": "loads[0].face_set", "message": "unknown face set 'endo'; …"}]}

    curl -s localhost:8000/v1/simulations/9a…            # state, progress, failure, attempts, note
    curl -sN localhost:8000/v1/simulations/9a…/events     # server-sent events until a final state
    curl -s localhost:8000/v1/simulations/9a…/result      # solution document (JSON)
    curl -s -H 'Accept: application/x-npz' localhost:8000/v1/simulations/9a…/result > sol.npz
    curl -s localhost:8000/v1/simulations/9a…/result.vtu > sol.vtu      # last state (ParaView)
    curl -s localhost:8000/v1/simulations/9a…/result.xdmf > sol.xdmf    # every load step
    curl -s 'localhost:8000/v1/simulations/9a…/result.xdmf?heavy=hdf5' > sol.zip  # .xdmf + .h5
    curl -s localhost:8000/v1/simulations/9a…/series.csv                 # loads, volumes, probes
    curl -s -X DELETE localhost:8000/v1/simulations/9a…   # cancel (active) or delete (finished)

    # a sweep: the cartesian product of the grid, one job each, with a group status
    curl -s -H 'Content-Type: application/json' \\
         -d '{"request": {…}, "grid": {"loads.0.value": [0.5, 1.0], "materials.0.parameters.mu": [5, 10]}}' \\
         localhost:8000/v1/sweeps
    curl -s localhost:8000/v1/sweeps/<id>                 # counts per state, jobs with their values
    curl -s localhost:8000/v1/sweeps/<id>/summary.csv     # one row per job

An identical request already queued or running gets its own job sharing that solve
(``"shared": true``, ``follows`` in its status); its DELETE withdraws only itself.
Every document limit (solver_service/limits.py) and the cost budget are checked first; refusals are
422 ``{"detail": [{"path", "message"}, …]}``, unexpected errors a 500 with an ``incident`` id.

From Python, :class:`shared.service_client.ServiceClient` does the same (submit, wait with
progress, fetch results). Off loopback (``--host 0.0.0.0``) a token is required and every
request must carry ``Authorization: Bearer <token>``.
"""
