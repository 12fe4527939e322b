"""Behaviour dump: reference outputs of the code on PYTHONPATH, dumped or compared bitwise.

Issue 27 split the long modules (EX import, templates, fibres, simulation request, R1,
reproduction) with their behaviour unchanged; this is the proof, rerunnable on any later refactor.
Parts: ``templates`` (every template at every resolution and geometry, plus extra options: control
mesh, derived heart mesh, template fibres), ``fibres`` (frame-interpolation kernels), ``ex`` (every
EX text the ``tests/ex_import`` suite imports, recorded by :mod:`benchmarks.ex_inputs_plugin`),
``r1`` (0D runs, periodic pre-run, implicit steps) and ``requests`` (the jafari2019 meshes and
request JSONs, their parse, and one bad input per request validator). Arrays compare by dtype,
shape and bytes, floats by their bytes, everything else by repr; an exception is a result too.

usage::

    # record the EX corpus once (from the reference tree):
    PYTHONPATH=<ref>:benchmarks pytest -p ex_inputs_plugin tests/ex_import
    PYTHONPATH=<ref> python benchmarks/behaviour_dump.py dump [DIR] [parts]
    PYTHONPATH=<new> python benchmarks/behaviour_dump.py compare [DIR] [parts]

``DIR`` defaults to ``$BEHAVIOUR_DUMP_DIR`` or ``/tmp/behaviour_ref``; ``parts`` is a comma list
(default all); ``FILES_ONLY=biventricular,...`` limits the templates compared. The exit status is
1 when anything differs. Known noise: the jafari2019 infarct region's ``fraction`` and
``wall_volume_mm3`` differ in the last bit between runs of the same code now and then (multithreaded
BLAS reductions; the 79d5c7e tree against its own dump shows it too).
"""

# ruff: noqa: B023  (each lambda is called at once by guarded(), inside its loop iteration)
import dataclasses
import json
import pickle
import sys
from pathlib import Path

import numpy as np


def flat(obj, key, out):
    if isinstance(obj, np.ndarray):
        out[key] = ("nd", str(obj.dtype), obj.shape, obj.tobytes())
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out[key + ".__class__"] = type(obj).__name__
        for f in dataclasses.fields(obj):
            flat(getattr(obj, f.name), f"{key}.{f.name}", out)
    elif isinstance(obj, dict):
        out[key + ".__keys__"] = repr(list(obj.keys()))
        for k, v in obj.items():
            flat(v, f"{key}[{k!r}]", out)
    elif isinstance(obj, (list, tuple)):
        out[key + ".__len__"] = (type(obj).__name__, len(obj))
        for i, v in enumerate(obj):
            flat(v, f"{key}[{i}]", out)
    elif isinstance(obj, (float, np.floating)):
        out[key] = ("f", type(obj).__name__, np.float64(obj).tobytes())
    elif hasattr(obj, "_asdict"):
        flat(obj._asdict(), key, out)
    else:
        out[key] = repr(obj)


def guarded(fn, key, out):
    try:
        flat(fn(), key, out)
    except Exception as e:
        out[key + ".__error__"] = f"{type(e).__name__}: {e}"


def templates(out):
    from shared.physiology import fibres
    from shared.templates import CONTROL_TEMPLATES, TEMPLATES, template_control_mesh
    from shared.templates.resolution import GEOMETRIES, RESOLUTIONS, resolution_options

    cases = []
    for name in TEMPLATES:
        cases.append((name, "builder-default", {}))
        for level in RESOLUTIONS.get(name, {}):
            for geom in GEOMETRIES.get(name, {None: None}):
                opts = resolution_options(name, level, geom) if geom else resolution_options(name, level)
                cases.append((name, f"{level}/{geom}", opts))
    cases.append(("biventricular", "k2-uniform", {"k": 2, "rows": 2}))
    cases.append(("biventricular", "k2-regular", {"k": 2, "rows": 2, "insertion": "regular"}))
    cases.append(
        ("biventricular", "k3-regular", {"k": 3, "rows": 4, "insertion": "regular", "rv_depth": 20.0})
    )
    cases.append(("biventricular", "k5-junction", {"k": 5, "rows": 5, "insertion_band": 12.0}))
    cases.append(
        ("four-chamber", "k4-orifices", {"k": 4, "rows_v": 5, "rows_a": 4, "orifices": ["svc", "pv_1"]})
    )
    cases.append(("biventricular", "k3-insertion-none", {"k": 3, "rows": 3, "insertion_band": None}))
    import os

    only = os.environ.get("FILES_ONLY")
    for name, tag, opts in cases:
        if only and name not in only.split(","):
            continue
        key = f"template[{name}][{tag}]"
        print(key, flush=True)
        guarded(lambda: TEMPLATES[name](**opts), key + ".doc", out)
        guarded(lambda: template_control_mesh(name, **opts), key + ".control", out)
        if name in CONTROL_TEMPLATES:
            guarded(lambda: fibres.with_template_fibres(TEMPLATES[name](**opts)), key + ".fibres", out)
    try:
        from shared.templates.aha import wall_regions
    except ImportError:
        from shared.templates.biventricular import wall_regions

    c = template_control_mesh("biventricular")
    guarded(lambda: wall_regions(c.nodes, c.hexes, 58.0, 18.0, 65.0), "wall_regions", out)


def fibre_kernels(out):
    try:
        from shared.physiology import frame_interpolation as fibres
    except ImportError:
        from shared.physiology import fibres

    rng = np.random.default_rng(7)

    def skew(w):
        z = np.zeros(w.shape[:-1])
        return np.stack(
            [
                np.stack([z, -w[..., 2], w[..., 1]], -1),
                np.stack([w[..., 2], z, -w[..., 0]], -1),
                np.stack([-w[..., 1], w[..., 0], z], -1),
            ],
            -2,
        )

    R = fibres.so3_exp(skew(rng.normal(size=(20, 3))))
    flat(R, "so3_exp", out)
    flat(fibres.so3_log(R), "so3_log", out)
    nodal = fibres.so3_exp(skew(rng.normal(size=(30, 3))))
    elements = rng.integers(0, 30, size=(10, 8))
    xi = rng.random((5, 3))
    flat(fibres.align(nodal[elements], nodal[elements[:, :1]]), "align", out)
    flat(fibres.trilinear_weights(xi), "trilinear", out)
    guarded(lambda: fibres.interpolate_frames(nodal, elements, xi), "interp.none", out)
    guarded(lambda: fibres.interpolate_frames(nodal, elements, xi, axis=[0.1, 0.2, 1.0]), "interp.axis", out)
    guarded(
        lambda: fibres.interpolate_frames_at(nodal, elements, [1, 3, 5, 7, 9], xi, axis=[0, 0, 1.0]),
        "interp.at",
        out,
    )


def ex_import(out, ref):
    from shared.formats.ex_reader import import_ex

    inputs = pickle.loads((Path(ref) / "ex_inputs.pkl").read_bytes())
    for i, (text, source, field) in enumerate(inputs):

        def one():
            doc, rep = import_ex(text, source, field)
            return doc, rep, rep.to_dict(), rep.format_text(), doc.to_dict()

        guarded(one, f"ex[{i}]", out)


def r1(out):
    from solver_service.circulation import R1Parameters, implicit_step, initial_state, run
    from solver_service.circulation.r1 import run_to_periodic, state_from_volumes

    for hr in (75.0, 60.0):
        p = (
            R1Parameters(heart_rate=hr)
            if "heart_rate" in {f.name for f in dataclasses.fields(R1Parameters)}
            else R1Parameters()
        )
        guarded(lambda: run(p, beats=3), f"r1.run[{hr}].be", out)
        guarded(lambda: run(p, beats=3, scheme="rk4"), f"r1.run[{hr}].rk4", out)
    p = R1Parameters()
    guarded(lambda: run_to_periodic(p, max_beats=30), "r1.periodic", out)
    st = initial_state(p)
    for i, fe in enumerate(
        [None, {"lv": 3.0}, {"rv": 5.0, "lv": 3.0}, {"lv": 3.0, "rv": 2.0, "la": 8.0, "ra": 4.0}]
    ):
        guarded(lambda: implicit_step(st, 1e-3, 1e-3, p, fe), f"r1.step[{i}]", out)
    guarded(lambda: state_from_volumes(st.volumes * 1.01, 0.2, p), "r1.from_volumes", out)


def requests(out):
    from shared.documents.simulation_request import SimulationRequest
    from solver_service.reproduction import jafari2019
    from solver_service.reproduction.protocol import jafari_request

    INFARCT_SET = "infarct"

    import dataclasses
    import tempfile

    # the idealised templates (the four-chamber default until 2026-12-25); a tree older than the
    # anatomy option (2026-12-24) has them as its only meshes
    fields = {f.name for f in dataclasses.fields(jafari2019.Options)}
    idealised = {"anatomy": "idealised"} if "anatomy" in fields else {}
    with tempfile.TemporaryDirectory() as d:
        for mesh_name in ("biventricular", "four-chamber"):
            opts = jafari2019.Options(out=Path(d), mesh=mesh_name, **idealised)
            mesh, region, info = jafari2019.prepare(opts)
            flat(region, f"jafari[{mesh_name}].region", out)
            flat(info, f"jafari[{mesh_name}].unload_info", out)
            for case, kw in (("healthy", {}), ("infarct", {"infarct_set": INFARCT_SET})):
                req = jafari_request(mesh, label=case, beats=7, prerun_beats=10, fit="first-beat", **kw)
                out[f"jafari[{mesh_name}][{case}].json"] = json.dumps(req, sort_keys=True, default=repr)
                guarded(lambda: SimulationRequest.from_dict(req), f"simreq[{mesh_name}][{case}]", out)

            # bad inputs: the error messages are behaviour too (one per section validator)
            def put(path, value):
                def edit(d):
                    *head, last = path
                    for key in head:
                        d = d[key]
                    d[last] = value

                return edit

            bad_edits = [
                put(("beat", "beats"), 0),
                put(("material",), {"name": "x"}),
                put(("loads",), [{"kind": "?"}]),
                put(("constraints",), [{"kind": "valve-plane"}]),
                put(("fibres",), {"rule": 3}),
                put(("materials",), [{"model": "neo_hookean", "parameters": {}}]),
                put(("beat", "active", "c_update"), "x"),
                put(("beat", "circulation", "fit"), "y"),
                put(("solver",), {"rtol": -1}),
                put(("constraints",), [{"type": "valve_plane", "node_set": "a", "motion": "z"}]),
                put(("fibres",), {"rule": "nodal", "axis": [0, 0, 0]}),
                put(("probes",), [{"name": "p", "point": [1, 2]}]),
                put(("beat", "activation"), [{"onset_s": 5.0}]),
                put(("beat", "fe_chambers"), {"xx": "lv"}),
                put(("beat", "active", "parameters"), {"sigma_act": -1.0}),
                put(("incompressibility",), {"method": "penalty", "bulk_modulus": 0}),
            ]
            import copy

            for j, edit in enumerate(bad_edits):
                bad = copy.deepcopy(req)
                edit(bad)
                guarded(lambda: SimulationRequest.from_dict(bad), f"simreq-bad[{mesh_name}][{j}]", out)


def main():
    mode = sys.argv[1]
    import os

    ref = Path(
        sys.argv[2] if len(sys.argv) > 2 else os.environ.get("BEHAVIOUR_DUMP_DIR", "/tmp/behaviour_ref")
    )
    ref.mkdir(parents=True, exist_ok=True)
    parts = sys.argv[3].split(",") if len(sys.argv) > 3 else ["templates", "fibres", "ex", "r1", "requests"]
    out = {}
    for part in parts:
        {
            "templates": templates,
            "fibres": fibre_kernels,
            "ex": lambda o: ex_import(o, ref),
            "r1": r1,
            "requests": requests,
        }[part](out)
        print("done", part, flush=True)
    if mode == "dump":
        (ref / f"ref_{'_'.join(parts)}.pkl").write_bytes(pickle.dumps(out))
        print(f"dumped {len(out)} keys")
        return
    want = {}
    for f in ref.glob("ref_*.pkl"):
        want.update(pickle.loads(f.read_bytes()))
    prefixes = {
        "templates": ("template[", "wall_regions"),
        "fibres": ("so3", "align", "trilinear", "interp"),
        "ex": ("ex[",),
        "r1": ("r1.",),
        "requests": ("jafari[", "simreq"),
    }
    want = {k: v for k, v in want.items() if any(k.startswith(p) for part in parts for p in prefixes[part])}
    import os

    if os.environ.get("FILES_ONLY"):
        names = os.environ["FILES_ONLY"].split(",")
        want = {
            k: v
            for k, v in want.items()
            if not k.startswith("template[") or any(k.startswith(f"template[{n}]") for n in names)
        }
    missing = sorted(set(want) - set(out))
    extra = sorted(set(out) - set(want))
    diff = sorted(k for k in set(want) & set(out) if want[k] != out[k])
    errors = [k for k in out if k.endswith(".__error__")]
    print(
        f"compared {len(want)} keys: {len(diff)} differ, {len(missing)} missing, {len(extra)} extra; "
        f"{len(errors)} recorded errors"
    )
    for k in (diff + missing + extra)[:30]:
        print("  ", k, str(want.get(k))[:150], "|", str(out.get(k))[:150])
    sys.exit(1 if diff or missing or extra else 0)


if __name__ == "__main__":
    main()
