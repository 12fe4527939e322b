"""A corpus of bad inputs against the real server: every one is a 4xx with a message, never a 500.

Each case asserts the exact status and, for a document error (422), the exact field path
(``*`` at the end: a prefix, for sweep points, whose paths carry the grid values). Classes
(issue 14): deep types, huge numbers, nesting, sizes and counts over the limits, the cost
budget, physical inconsistencies, encodings, NPZ edge cases, ids, routes and methods. No
response may carry a traceback or a server path.
"""

from __future__ import annotations

import io
import json
import zipfile

import httpx
import numpy as np
import pytest
from service_process import ROOT, inflation_request

JSON = {"Content-Type": "application/json"}


def _req(**changes):
    d = inflation_request()
    for k, v in changes.items():
        if v is _DROP:
            d.pop(k)
        else:
            d[k] = v
    return d


_DROP = object()


def _inverted():
    # Mirror the mesh (x -> -x, values and derivatives alike): every element keeps its shape
    # but its local frame turns left-handed, det(dX/dxi) < 0 at every Gauss point.
    d = inflation_request()
    par = np.asarray(d["mesh"]["parameters"])
    par[:, 0] *= -1.0
    d["mesh"]["parameters"] = par.tolist()
    return d


def _mesh_change(key, value):
    d = inflation_request()
    if value is _DROP:
        d["mesh"].pop(key)
    else:
        d["mesh"][key] = value
    return d


def _nested(path, value):
    d = inflation_request()
    node = d
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return d


def _npz_with_nan_metadata():
    # shared.dumps_npz refuses NaN, so patch the archive's JSON entry by hand.
    import io

    from shared.documents.document_files import dumps_npz

    d = inflation_request()
    d["metadata"] = {"x": "PLACEHOLDER"}
    with np.load(io.BytesIO(dumps_npz(d))) as z:
        entries = {k: z[k] for k in z.files}
    entries["__document__"] = np.asarray(str(entries["__document__"]).replace('"PLACEHOLDER"', "NaN"))
    buf = io.BytesIO()
    np.savez(buf, **entries)
    return buf.getvalue()


def _body(doc):
    return json.dumps(doc).encode()


# (name, method, url, body bytes or None, headers, expected status, expected path fragment or None)
CASES = [
    ("not json", "POST", "/v1/simulations", b"{not json", JSON, 422, "$"),
    ("json array", "POST", "/v1/simulations", b"[1, 2]", JSON, 422, "$"),
    ("empty body", "POST", "/v1/simulations", b"", JSON, 422, "$"),
    ("wrong format", "POST", "/v1/simulations", _body(_req(format="something-else")), JSON, 422, "format"),
    ("wrong version", "POST", "/v1/simulations", _body(_req(version=99)), JSON, 422, "version"),
    ("missing version", "POST", "/v1/simulations", _body(_req(version=_DROP)), JSON, 422, "version"),
    ("missing materials", "POST", "/v1/simulations", _body(_req(materials=_DROP)), JSON, 422, "materials"),
    (
        "unknown material",
        "POST",
        "/v1/simulations",
        _body(_req(materials=[{"model": "unobtainium", "parameters": {}}])),
        JSON,
        422,
        "materials[0].model",
    ),
    (
        "NaN pressure",
        "POST",
        "/v1/simulations",
        _body(inflation_request()).replace(b'"value": 0.5', b'"value": NaN'),
        JSON,
        422,
        "loads[0].value",
    ),
    (
        "infinite coordinate",
        "POST",
        "/v1/simulations",
        _body(inflation_request()).replace(b'"parameters": [[', b'"parameters": [[1e999, ', 1),
        JSON,
        422,
        "mesh.parameters[0][0]",
    ),
    (
        "unknown face set",
        "POST",
        "/v1/simulations",
        _body(_nested(["loads", 0, "face_set"], "no_such_surface")),
        JSON,
        422,
        "loads[0].face_set",
    ),
    (
        "unknown node set",
        "POST",
        "/v1/simulations",
        _body(_req(constraints=[{"node_set": "nowhere", "components": [0]}])),
        JSON,
        422,
        "constraints[0].node_set",
    ),
    ("inverted element", "POST", "/v1/simulations", _body(_inverted()), JSON, 422, "mesh.parameters"),
    (
        "element out of range",
        "POST",
        "/v1/simulations",
        _body(_mesh_change("elements", [[0, 1, 2, 3, 4, 5, 6, 10**6]])),
        JSON,
        422,
        "mesh.elements[0][7]",
    ),
    (
        "mesh missing field",
        "POST",
        "/v1/simulations",
        _body(_mesh_change("elements", _DROP)),
        JSON,
        422,
        "mesh.elements",
    ),
    ("mesh and mesh_id", "POST", "/v1/simulations", _body(_req(mesh_id="0" * 32)), JSON, 422, "mesh"),
    (
        "malformed mesh_id",
        "POST",
        "/v1/simulations",
        _body(_req(mesh=_DROP, mesh_id="../../etc/passwd")),
        JSON,
        422,
        "mesh_id",
    ),
    (
        "unknown mesh_id",
        "POST",
        "/v1/simulations",
        _body(_req(mesh=_DROP, mesh_id="ab" * 16)),
        JSON,
        422,
        "mesh_id",
    ),
    ("unknown field", "POST", "/v1/simulations", _body(_req(colour="red")), JSON, 422, "$.colour"),
    (
        "zero load steps",
        "POST",
        "/v1/simulations",
        _body(_req(load_steps={"count": 0})),
        JSON,
        422,
        "load_steps.count",
    ),
    (
        "string where number",
        "POST",
        "/v1/simulations",
        _body(_nested(["loads", 0, "value"], "lots")),
        JSON,
        422,
        "loads[0].value",
    ),
    ("text/plain body", "POST", "/v1/simulations", b"hello", {"Content-Type": "text/plain"}, 415, None),
    (
        "garbage npz",
        "POST",
        "/v1/simulations",
        b"PK\x03\x04garbage",
        {"Content-Type": "application/x-npz"},
        422,
        "$",
    ),
    (
        "NaN in NPZ metadata",
        "POST",
        "/v1/simulations",
        _npz_with_nan_metadata(),
        {"Content-Type": "application/x-npz"},
        422,
        "metadata.x",
    ),
    ("huge body", "POST", "/v1/simulations", b" " * (9 * 1024 * 1024), JSON, 413, None),
    (
        "bad reuse flag",
        "POST",
        "/v1/simulations?reuse=perhaps",
        _body(inflation_request()),
        JSON,
        422,
        "query.reuse",
    ),
    (
        "mesh with NaN",
        "POST",
        "/v1/meshes",
        _body(inflation_request()["mesh"]).replace(b"[[", b"[[NaN, ", 1),
        JSON,
        422,
        "parameters[0][0]",
    ),
    ("mesh of wrong format", "POST", "/v1/meshes", _body({"format": "x"}), JSON, 422, "format"),
    ("short id", "GET", "/v1/simulations/abc", None, {}, 422, "path.job_id"),
    ("uppercase id", "GET", "/v1/simulations/" + "A" * 32, None, {}, 422, "path.job_id"),
    ("path-like id", "GET", "/v1/simulations/..%2F..%2F..%2Fetc%2Fpasswd", None, {}, None, None),
    ("dot-dot id", "GET", "/v1/simulations/../../etc/passwd", None, {}, None, None),
    ("unknown id", "GET", "/v1/simulations/" + "0" * 32, None, {}, 404, None),
    ("unknown id result", "GET", "/v1/simulations/" + "0" * 32 + "/result.vtu", None, {}, 404, None),
    ("unknown id delete", "DELETE", "/v1/simulations/" + "0" * 32, None, {}, 404, None),
    ("unknown mesh", "GET", "/v1/meshes/" + "1" * 32, None, {}, 404, None),
    ("unknown sweep", "GET", "/v1/sweeps/" + "2" * 32, None, {}, 404, None),
    (
        "sweep bad path",
        "POST",
        "/v1/sweeps",
        _body({"request": inflation_request(), "grid": {"loads.0.pressure": [0.1, 0.2]}}),
        JSON,
        422,
        "grid.loads.0.pressure",
    ),
    (
        "sweep too big",
        "POST",
        "/v1/sweeps",
        _body({"request": inflation_request(), "grid": {"loads.0.value": list(range(1, 300))}}),
        JSON,
        422,
        "grid",
    ),
    (
        "sweep grid not lists",
        "POST",
        "/v1/sweeps",
        _body({"request": inflation_request(), "grid": {"loads.0.value": 3}}),
        JSON,
        422,
        "grid.loads.0.value",
    ),
    (
        "sweep unknown field",
        "POST",
        "/v1/sweeps",
        _body({"request": inflation_request(), "gird": {"loads.0.value": [0.1]}}),
        JSON,
        422,
        "gird",
    ),
    (
        "sweep invalid point",
        "POST",
        "/v1/sweeps",
        _body({"request": inflation_request(), "grid": {"loads.0.value": [0.1, "x"]}}),
        JSON,
        422,
        "grid[1]*",
    ),
]


# ---------------------------------------------------------------------- issue 14 classes
NPZ = {"Content-Type": "application/x-npz"}
BIG_INT = "9" * 5000


def _deep(depth, leaf=1, kind="list"):
    text = json.dumps(leaf)
    for _ in range(depth):
        text = f"[{text}]" if kind == "list" else f'{{"a": {text}}}'
    return text


def _with_raw(field, raw_json):
    """The inflation request with ``field`` (top level) set to raw JSON text."""
    d = inflation_request()
    d[field] = "__RAW__"
    return json.dumps(d).replace('"__RAW__"', raw_json).encode()


def _mesh_raw(field, raw_json):
    d = inflation_request()
    d["mesh"][field] = "__RAW__"
    return json.dumps(d).replace('"__RAW__"', raw_json).encode()


def _npz(entries, *, compress=True):
    buf = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buf, **entries)
    return buf.getvalue()


def _npz_request(**replace):
    """The inflation request's NPZ encoding, with some entries replaced (None: removed)."""
    from shared.documents.document_files import dumps_npz

    with np.load(io.BytesIO(dumps_npz(inflation_request()))) as z:
        entries = {k: z[k] for k in z.files}
    for k, v in replace.items():
        if v is None:
            entries.pop(k, None)
        else:
            entries[k] = v
    return _npz(entries)


def _npz_header_lie():
    # A .npy entry whose header declares 10^9 x 3 floats but stores three.
    good = _npz_request()
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(good)) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info))
        buf = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            buf, {"descr": "<f8", "fortran_order": False, "shape": (10**9, 3)}
        )
        dst.writestr("huge.npy", buf.getvalue() + np.zeros(3).tobytes())
    return out.getvalue()


def _zip_of(files):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, data in files.items():
            zf.writestr(name, data)
    return buf.getvalue()


def _npz_pickled():
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        arr = io.BytesIO()
        np.save(arr, np.array([{"a": 1}], dtype=object), allow_pickle=True)
        zf.writestr("evil.npy", arr.getvalue())
        doc = io.BytesIO()
        np.save(doc, np.asarray(json.dumps({"format": "hermite-heart-simulation-request"})))
        zf.writestr("__document__.npy", doc.getvalue())
    return buf.getvalue()


def _npz_many_entries(n):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        small = io.BytesIO()
        np.save(small, np.zeros(1))
        for i in range(n):
            zf.writestr(f"e{i}.npy", small.getvalue())
    return buf.getvalue()


def _npz_bomb():
    # 48 MiB of zeros deflate to ~50 kB; the test service's max_npz_bytes is 32 MiB.
    return _npz({"__document__": np.asarray("{}"), "zeros": np.zeros(6 * 1024 * 1024)})


def _big_mesh_request(**changes):
    from shared.documents.document_files import to_jsonable
    from shared.templates import lv_ellipsoid

    d = inflation_request()
    d["mesh"] = to_jsonable(lv_ellipsoid(circumferential=24, longitudinal=16, transmural=4).to_dict())
    d.update(changes)
    return d


def _flat_cavity():
    d = inflation_request()
    d["mesh"]["cavities"] = {"lv": "base"}  # the base is a plane: it bounds nothing
    return d


def _many_sets():
    d = inflation_request()
    d["mesh"]["node_sets"] = {f"s{i}": [0] for i in range(257)}
    return d


SIM = "/v1/simulations"
ID = "0" * 32
CASES += [
    # huge numbers: digits at parse time, values against the limits
    ("5000-digit integer", "POST", SIM, _with_raw("metadata", '{"n": ' + BIG_INT + "}"), JSON, 422, "$"),
    ("21-digit load count", "POST", SIM, _body(_req(load_steps={"count": 10**20})), JSON, 422, "$"),
    ("load count 10^9", "POST", SIM, _body(_req(load_steps={"count": 10**9})), JSON, 422, "load_steps.count"),
    (
        "max_cuts 10^6",
        "POST",
        SIM,
        _body(_req(load_steps={"count": 2, "max_cuts": 10**6})),
        JSON,
        422,
        "load_steps.max_cuts",
    ),
    (
        "quadrature 10^15",
        "POST",
        SIM,
        _body(_req(quadrature={"order": 10**15})),
        JSON,
        422,
        "quadrature.order",
    ),
    ("quadrature 10^20", "POST", SIM, _body(_req(quadrature={"order": 10**20})), JSON, 422, "$"),
    (
        "newton 10^9",
        "POST",
        SIM,
        _body(_req(solver={"max_iterations": 10**9})),
        JSON,
        422,
        "solver.max_iterations",
    ),
    (
        "probe at 1e999",
        "POST",
        SIM,
        _body(_req(probes=[{"name": "p", "point": [0, 0, 0]}])).replace(
            b'"point": [0, 0, 0]', b'"point": [1e999, 0, 0]'
        ),
        JSON,
        422,
        "probes[0].point[0]",
    ),
    (
        "Infinity token",
        "POST",
        SIM,
        _body(inflation_request()).replace(b'"value": 0.5', b'"value": -Infinity'),
        JSON,
        422,
        "loads[0].value",
    ),
    (
        "over the cost budget",
        "POST",
        SIM,
        _body(_big_mesh_request(load_steps={"count": 10_000})),
        JSON,
        422,
        "load_steps.count",
    ),
    # nesting
    (
        "metadata 600 lists deep",
        "POST",
        SIM,
        _with_raw("metadata", '{"x": ' + _deep(600) + "}"),
        JSON,
        422,
        "$",
    ),
    ("metadata 900 dicts deep", "POST", SIM, _with_raw("metadata", _deep(900, kind="dict")), JSON, 422, "$"),
    ("metadata 10 deep", "POST", SIM, _with_raw("metadata", _deep(10, kind="dict")), JSON, 422, "metadata"),
    (
        "mesh metadata 10 deep",
        "POST",
        SIM,
        _mesh_raw("metadata", _deep(10, kind="dict")),
        JSON,
        422,
        "mesh.metadata",
    ),
    ("loads 40 deep", "POST", SIM, _with_raw("loads", _deep(40)), JSON, 422, "$"),
    (
        "parameters 4-d",
        "POST",
        SIM,
        _body(_mesh_change("parameters", [[[row]] for row in inflation_request()["mesh"]["parameters"]])),
        JSON,
        422,
        "mesh.parameters",
    ),
    # deep and wrong types
    (
        "materials an object",
        "POST",
        SIM,
        _body(_req(materials={"model": "neo_hookean"})),
        JSON,
        422,
        "materials",
    ),
    ("load a list", "POST", SIM, _body(_req(loads=[[1, 2]])), JSON, 422, "loads[0]"),
    (
        "probe point a string",
        "POST",
        SIM,
        _body(_req(probes=[{"name": "p", "point": "centre"}])),
        JSON,
        422,
        "probes[0].point",
    ),
    (
        "components of bools",
        "POST",
        SIM,
        _body(_req(constraints=[{"face_set": "base", "components": [True]}])),
        JSON,
        422,
        "constraints[0].components",
    ),
    ("n_nodes a string", "POST", SIM, _body(_mesh_change("n_nodes", "12")), JSON, 422, "mesh.n_nodes"),
    ("n_nodes a float", "POST", SIM, _body(_mesh_change("n_nodes", 1e9)), JSON, 422, "mesh.n_nodes"),
    # sizes and counts: declared against actual, and against the limits
    ("n_nodes 10^9", "POST", SIM, _body(_mesh_change("n_nodes", 10**9)), JSON, 422, "mesh.n_nodes"),
    (
        "n_nodes beyond parameters",
        "POST",
        SIM,
        _body(_mesh_change("n_nodes", 50_000)),
        JSON,
        422,
        "mesh.n_nodes",
    ),
    (
        "parameter_node too short",
        "POST",
        SIM,
        _body(_mesh_change("parameter_node", [0])),
        JSON,
        422,
        "mesh.parameter_node",
    ),
    (
        "50001 elements",
        "POST",
        SIM,
        _body(_mesh_change("elements", [[0] * 8] * 50_001)),
        JSON,
        422,
        "mesh.elements",
    ),
    (
        "1025 probes",
        "POST",
        SIM,
        _body(_req(probes=[{"name": f"p{i}", "point": [0, 0, 0]} for i in range(1025)])),
        JSON,
        422,
        "probes",
    ),
    (
        "65 materials",
        "POST",
        SIM,
        _body(_req(materials=[{"model": "neo_hookean", "parameters": {"mu": 1}}] * 65)),
        JSON,
        422,
        "materials",
    ),
    ("257 node sets", "POST", SIM, _body(_many_sets()), JSON, 422, "mesh.node_sets"),
    (
        "5000-character face set",
        "POST",
        SIM,
        _body(_nested(["loads", 0, "face_set"], "f" * 5000)),
        JSON,
        422,
        "loads[0].face_set",
    ),
    (
        "300-character probe name",
        "POST",
        SIM,
        _body(_req(probes=[{"name": "p" * 300, "point": [0, 0, 0]}])),
        JSON,
        422,
        "probes[0].name",
    ),
    (
        "metadata of 80 kB",
        "POST",
        SIM,
        _body(_req(metadata={f"k{i}": "x" * 4000 for i in range(20)})),
        JSON,
        422,
        "metadata",
    ),
    # physical consistency, refused at submission
    (
        "fibre parallel to sheet",
        "POST",
        SIM,
        _body(_req(fibres={"rule": "uniform", "fibre": [1, 0, 0], "sheet": [-3, 0, 0]})),
        JSON,
        422,
        "fibres.sheet",
    ),
    (
        "zero sheet",
        "POST",
        SIM,
        _body(_req(fibres={"rule": "uniform", "fibre": [1, 0, 0], "sheet": [0, 0, 0]})),
        JSON,
        422,
        "fibres.sheet",
    ),
    (
        "degenerate helix",
        "POST",
        SIM,
        _body(_req(fibres={"rule": "land-helix", "endo": [7, 17], "epi": [7, 17]})),
        JSON,
        422,
        "fibres",
    ),
    ("no constraints", "POST", SIM, _body(_req(constraints=[])), JSON, 422, "constraints"),
    (
        "base fixed in z only",
        "POST",
        SIM,
        _body(_req(constraints=[{"face_set": "base", "components": [2]}])),
        JSON,
        422,
        "constraints",
    ),
    ("flat cavity", "POST", SIM, _body(_flat_cavity()), JSON, 422, "mesh.cavities.lv"),
    # encodings
    ("UTF-16 JSON", "POST", SIM, json.dumps(inflation_request()).encode("utf-16"), JSON, 422, "$"),
    ("UTF-8 with BOM", "POST", SIM, b"\xef\xbb\xbf" + _body(inflation_request()), JSON, 422, "$"),
    (
        "latin-1 byte",
        "POST",
        SIM,
        _body(_req(metadata={"who": "PLACEHOLDER"})).replace(b"PLACEHOLDER", b"Jos\xe9"),
        JSON,
        422,
        "$",
    ),
    (
        "overlong UTF-8",
        "POST",
        SIM,
        _body(_req(metadata={"who": "PLACEHOLDER"})).replace(b"PLACEHOLDER", b"\xc0\xaf"),
        JSON,
        422,
        "$",
    ),
    ("+json media type", "POST", SIM, b"[]", {"Content-Type": "application/merge-patch+json"}, 422, "$"),
    # NPZ edge cases
    (
        "NPZ null document",
        "POST",
        SIM,
        _npz_request(__document__=np.asarray("null")),
        NPZ,
        422,
        "__document__",
    ),
    (
        "NPZ list document",
        "POST",
        SIM,
        _npz_request(__document__=np.asarray("[1, 2]")),
        NPZ,
        422,
        "__document__",
    ),
    ("NPZ numeric document", "POST", SIM, _npz_request(__document__=np.arange(3)), NPZ, 422, "__document__"),
    ("NPZ without document", "POST", SIM, _npz_request(__document__=None), NPZ, 422, "$"),
    (
        "NPZ deep document",
        "POST",
        SIM,
        _npz({"__document__": np.asarray(_deep(500))}),
        NPZ,
        422,
        "__document__",
    ),
    (
        "NPZ huge integer",
        "POST",
        SIM,
        _npz({"__document__": np.asarray('{"n": ' + BIG_INT + "}")}),
        NPZ,
        422,
        "__document__",
    ),
    ("NPZ object array", "POST", SIM, _npz_pickled(), NPZ, 422, "evil"),
    ("NPZ header lies", "POST", SIM, _npz_header_lie(), NPZ, 422, "huge"),
    ("NPZ text entry", "POST", SIM, _zip_of({"notes.txt": b"hi"}), NPZ, 422, "$"),
    (
        "NPZ structured dtype",
        "POST",
        SIM,
        _npz_request(extra=np.zeros(2, dtype=[("a", "<f8"), ("b", "<i4")])),
        NPZ,
        422,
        "extra",
    ),
    (
        "NPZ group clash",
        "POST",
        SIM,
        _npz_request(**{"version/x": np.arange(2)}),
        NPZ,
        422,
        "version/x",
    ),
    ("NPZ 5000 entries", "POST", SIM, _npz_many_entries(5000), NPZ, 422, "$"),
    ("NPZ zip bomb", "POST", SIM, _npz_bomb(), NPZ, 422, "$"),
    # sweeps and meshes share the limits
    (
        "sweep point over a limit",
        "POST",
        "/v1/sweeps",
        _body({"request": inflation_request(), "grid": {"load_steps.count": [2, 10**9]}}),
        JSON,
        422,
        "grid[1]*",
    ),
    (
        "sweep request too deep",
        "POST",
        "/v1/sweeps",
        _body({"request": _req(metadata=json.loads(_deep(10, kind="dict"))), "grid": {"loads.0.value": [1]}}),
        JSON,
        422,
        "request.metadata",
    ),
    (
        "mesh upload n_nodes 10^9",
        "POST",
        "/v1/meshes",
        _body({**inflation_request()["mesh"], "n_nodes": 10**9}),
        JSON,
        422,
        "n_nodes",
    ),
    (
        "mesh upload long set name",
        "POST",
        "/v1/meshes",
        _body({**inflation_request()["mesh"], "node_sets": {"n" * 300: [0]}}),
        JSON,
        422,
        "node_sets",
    ),
    (
        "mesh upload NPZ null document",
        "POST",
        "/v1/meshes",
        _npz({"__document__": np.asarray("null")}),
        NPZ,
        422,
        "__document__",
    ),
    # ids, routes, methods
    ("id with newline", "GET", f"{SIM}/{ID}%0A", None, {}, 422, "path.job_id"),
    ("bad mesh id", "GET", "/v1/meshes/xyz", None, {}, 422, "path.mesh_id"),
    ("bad sweep id", "GET", "/v1/sweeps/" + "g" * 32, None, {}, 422, "path.sweep_id"),
    ("list limit 0", "GET", f"{SIM}?limit=0", None, {}, 422, "query.limit"),
    ("list limit 10^30", "GET", f"{SIM}?limit=" + "1" + "0" * 30, None, {}, 422, "query.limit"),
    ("list bad state", "GET", f"{SIM}?state=exploded", None, {}, 422, "query.state[0]"),
    ("PUT simulations", "PUT", SIM, b"{}", JSON, 405, None),
    ("PATCH a job", "PATCH", f"{SIM}/{ID}", b"{}", JSON, 405, None),
    ("POST healthz", "POST", "/healthz", b"{}", JSON, 405, None),
    ("DELETE a mesh", "DELETE", "/v1/meshes/" + ID, None, {}, 405, None),
    ("unknown sub-route", "GET", f"{SIM}/{ID}/nothing", None, {}, 404, None),
    ("unknown id series", "GET", f"{SIM}/{ID}/series.csv", None, {}, 404, None),
]


# ---------------------------------------------------------------------- issue 26
def _beat_with(path, value):
    import copy
    import sys

    sys.path.insert(0, str(ROOT / "examples"))
    from beat_lv import beat_request

    doc = copy.deepcopy(beat_request((4, 1, 1), beats=1, prerun_beats=1))
    node = doc
    *parents, last = path.split(".")
    for part in parents:
        node = node.setdefault(part, {})
    node[last] = value
    return _body(doc)


def _beat_one_cavity():
    import sys

    sys.path.insert(0, str(ROOT / "examples"))
    from beat_lv import beat_request

    doc = beat_request((4, 1, 1), beats=1, prerun_beats=1)
    doc["beat"]["fe_chambers"] = {"lv": "lv", "rv": "lv"}
    return _body(doc)


def _big_json():
    from hostile import big_json

    return big_json(7 * 1024 * 1024)  # over the 1 MiB inline size: decoded in a helper process


CASES += [
    # finding 5: extreme but finite beat values, accepted before and died in the worker
    *[
        (
            f"beat {path} = {value:g}",
            "POST",
            SIM,
            _beat_with(f"beat.{path}", value),
            JSON,
            422,
            f"beat.{path}",
        )
        for path, value in [
            ("circulation.initial_state.p_sa", -1e6),
            ("circulation.parameters.resistances.sys", 1e-300),
            ("circulation.parameters.total_volume", 1e300),
            ("active.sigma_scale", 1e300),
            ("circulation.parameters.lv.eact", 1e300),
            ("circulation.parameters.heart_rate", 1e4),
        ]
    ],
    ("beat lv and rv on one cavity", "POST", SIM, _beat_one_cavity(), JSON, 422, "beat.fe_chambers.rv"),
    # finding 3: a big body is refused from a helper process (the event loop stays free)
    ("7 MB JSON body", "POST", SIM, _big_json(), JSON, 422, None),
    # finding 4: Last-Event-ID values that are no event id
    (
        "Last-Event-ID superscript",
        "GET",
        f"{SIM}/{ID}/events",
        None,
        {"Last-Event-ID": "²".encode()},
        400,
        None,
    ),
    ("Last-Event-ID beyond int64", "GET", f"{SIM}/{ID}/events", None, {"Last-Event-ID": "9" * 30}, 400, None),
    # finding 8: header fields
    ("200 header fields", "GET", "/healthz", None, {f"x-h{i}": "v" for i in range(200)}, 431, None),
    # (a 1 MB header is refused by the h11 parser with a plain-text 400: test_request_edges.py)
]

LEAKS = ("Traceback", 'File "', str(ROOT), "site-packages", "/tmp/", '.py"', ".py'")


def _path_matches(expected, items):
    if expected.endswith("*"):
        return any(str(i["path"]).startswith(expected[:-1]) for i in items)
    return any(i["path"] == expected for i in items)


def test_the_corpus_is_large_enough():
    assert len(CASES) >= 60
    assert len({c[0] for c in CASES}) == len(CASES)  # names are ids


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_a_4xx_with_a_message(service, case):
    name, method, url, body, headers, status, path = case
    r = httpx.request(method, service.url + url, content=body, headers=headers, timeout=120)
    assert 400 <= r.status_code < 500, (name, r.status_code, r.text[:500])
    if status is not None:
        assert r.status_code == status, (name, r.text[:500])
    for leak in LEAKS:
        assert leak not in r.text, (name, leak, r.text[:500])
    detail = r.json()["detail"]
    assert detail, name
    if isinstance(detail, list):
        assert all(item["message"] for item in detail)
    if path is not None:
        assert isinstance(detail, list), (name, detail)
        assert _path_matches(path, detail), (name, path, detail)
    # The service is still up and answering.
    assert httpx.get(service.url + "/healthz").status_code == 200
