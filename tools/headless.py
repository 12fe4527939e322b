"""Drive the Hermite Heart add-on without a user interface.

Usable both ways (``../shared/docs/ecosystem.md`` §(c) "Background / command line")::

    blender --background --factory-startup --python tools/headless.py --python-exit-code 1 -- COMMAND ...
    python tools/headless.py COMMAND ...            # with the bpy wheel installed

Commands (each opens/saves .blend files; lengths mm, pressures kPa):

``template NAME --out F.blend``                 new scene holding a template (control mesh where
                                                subdivision is available)
``export F.blend --out DOC.json [--derived]``   the (control) mesh document of the scene's mesh object,
                                                or the heart-mesh document derived from it
``derive F.blend [--out G.blend]``              derive the Hermite mesh and build the smooth preview
``simulate F.blend --url URL [--out G.blend]``  submit a passive inflation, wait, load the states as
                                                shape keys and the PV image, save
``load-result F.blend SOL.json [--out G.blend]``  shape keys from a solution document file
``run F.blend --url URL [--out G.blend]``       derive + simulate + save (the panel's protocol:
                                                a passive inflation unless the scene says heartbeat)
``beat --template T --resolution R --beats N --out F.blend [--url URL]``
                                                a heartbeat the way the panel runs it: template at a
                                                resolution, Derive, Simulate (heartbeat, the panel's
                                                defaults), load; EF and work per chamber as custom
                                                properties and in ``F.metrics.json`` / ``.csv``; without
                                                --url a local service is started (data kept beside F)
``update-hexes | fit --target OBJ | regularise | quality F.blend``  the modelling operators (issue 15)
``extrude-wall F.blend --object OBJ --thickness T``  a control mesh from a quad surface object

Long commands (``simulate``, ``run``, ``beat``) show the job's progress on stderr: a tqdm bar on a
terminal (beat, time in the cycle, phase, Newton iteration, cavity p/V, ETA), one line per beat
in a log. Ctrl-C cancels the job on the service, loads its converged part, saves and exits 130.

The add-on is used as it ships: ``tools/build_extension.py`` stages it (with ``shared/`` inside)
in a temporary folder, which is put on ``sys.path`` and enabled through ``addon_utils``.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import bpy

TOOLS = Path(__file__).resolve().parent
ROOT = TOOLS.parent
for _path in (TOOLS, ROOT):  # build_extension, and solver_service's progress display
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))
import build_extension  # noqa: E402

from solver_service.interrupt import EXIT_INTERRUPTED, StopOnInterrupt  # noqa: E402
from solver_service.progress import RunProgress  # noqa: E402


def enable_addon():
    """Stage and enable the add-on once per process; returns its package module."""
    import addon_utils

    name = build_extension.PACKAGE
    # Inside a Blender that has the extension installed (bl_ext.<repo>.hermite_heart), use it:
    # a second, staged copy would register the same class names.
    for key in bpy.context.preferences.addons.keys():
        if key == name or key.endswith(f".{name}"):
            return sys.modules[key]
    stage = Path(tempfile.mkdtemp(prefix="hermite-heart-addon-"))
    # The staged copy is this process's alone: remove it when the process ends (every headless
    # run used to leave one behind in the temporary folder).
    atexit.register(shutil.rmtree, stage, ignore_errors=True)
    build_extension.stage(stage)
    sys.path.insert(0, str(stage))
    module = addon_utils.enable(name, default_set=True, handle_error=None)
    if module is None:
        raise RuntimeError(f"could not enable the staged add-on in {stage}")
    return module


def _new_scene() -> None:
    bpy.ops.wm.read_homefile(use_empty=True)


def _open(path: Path) -> None:
    if not path.is_file():
        raise SystemExit(f"error: no such .blend file: {path}")
    bpy.ops.wm.open_mainfile(filepath=str(path))


def _save(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(path.resolve()))
    print(f"saved {path}")
    return path


def heart_object(name: str | None = None) -> bpy.types.Object:
    """The named object, or the scene's first control/heart mesh object."""
    if name:
        obj = bpy.data.objects.get(name)
        if obj is None:
            raise SystemExit(f"error: no object named {name!r}")
    else:
        found = [o for o in bpy.context.scene.objects if o.get("hermite_kind") in ("control", "mesh")]
        if not found:
            raise SystemExit("error: the scene has no Hermite Heart mesh object (run 'template' first)")
        obj = found[0]
    for other in bpy.context.view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    return obj


def _check(result: set[str], what: str) -> None:
    if result != {"FINISHED"}:
        raise SystemExit(f"error: {what} failed: {bpy.context.scene.hermite_heart.job_message or result}")


def cmd_template(args) -> int:
    enable_addon()
    _new_scene()
    s = bpy.context.scene.hermite_heart
    s.circumferential, s.longitudinal, s.transmural = args.circumferential, args.longitudinal, args.transmural
    _check(bpy.ops.heart.new_template(template=args.name), "template")
    _save(args.out)
    return 0


def cmd_export(args) -> int:
    enable_addon()
    _open(args.blend)
    obj = heart_object(args.object)
    if args.derived:  # the heart-mesh document of the last Derive (what the solver gets)
        from hermite_heart import derive_step, mesh_bridge
        from hermite_heart.shared.documents import document_files

        doc = derive_step.derived_document(obj, mesh_bridge.document_from_object(obj))
        document_files.save(doc.to_dict(), args.out)
    else:
        _check(bpy.ops.heart.export_document(filepath=str(args.out.resolve())), "export")
    print(f"wrote {args.out}")
    return 0


def _derive(name: str | None) -> None:
    obj = heart_object(name)
    if obj.get("hermite_kind") == "control":
        _check(bpy.ops.heart.derive(), "derive")
        print(f"quality: {bpy.context.scene.hermite_heart.quality}")
    _check(bpy.ops.heart.preview(), "preview")


def cmd_derive(args) -> int:
    enable_addon()
    _open(args.blend)
    bpy.context.scene.hermite_heart.resolution = args.resolution
    heart_object(args.object)
    _derive(args.object)
    _save(args.out or args.blend)
    return 0


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@contextlib.contextmanager
def local_service(data_dir: Path, log_path: Path | None = None) -> Iterator[str]:
    """``hermite-heart serve`` on a free loopback port for the block; yields its URL.

    Its own session, so a Ctrl-C at the terminal reaches this process only (which then cancels
    the job through the service) and not the service. Jobs and results stay in ``data_dir``.
    """
    data_dir.mkdir(parents=True, exist_ok=True)
    log_path = log_path or data_dir / "service.log"
    port = _free_port()
    with log_path.open("a") as log:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "solver_service",
                "serve",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--data-dir",
                str(data_dir),
                "--workers",
                "1",
                "--log-level",
                "warning",
            ],
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60.0
        while True:
            try:
                urllib.request.urlopen(f"{url}/healthz", timeout=1.0).read()
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise SystemExit(f"error: the service did not start; see {log_path}") from None
                time.sleep(0.2)
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _set_preferences(url: str, token: str = "", timeout_s: float = 60.0):
    module = enable_addon()
    prefs = module.preferences.get(bpy.context)
    prefs.service_url, prefs.token, prefs.timeout_s = url, token or "", timeout_s
    return prefs


def follow(stream=None) -> int:
    """Submit the panel's request for the active object (or follow its running job) through
    ``heart.simulate``, show the job's progress until it ends, load it with ``heart.load_job``.

    Ctrl-C cancels the job on the service; its converged part is loaded all the same. Returns 0,
    or :data:`EXIT_INTERRUPTED` (130) after a Ctrl-C.
    """
    from hermite_heart.service_client import shown_state
    from hermite_heart.sim_operators import client_from_preferences

    s = bpy.context.scene.hermite_heart
    _check(bpy.ops.heart.simulate(wait=False), "simulate")
    job = s.job_id
    heartbeat = s.protocol == "heartbeat"
    print(f"job {job}{': ' + s.job_message if s.job_message else ''}", file=stream or sys.stderr)
    bar = RunProgress(
        beats=s.beats if heartbeat else 0,
        cycle_s=60.0 / s.heart_rate if heartbeat else 0.0,
        label=job[:8],
        stream=stream or sys.stderr,
    )
    client = client_from_preferences(bpy.context)
    shown = [""]
    cancel_sent = [False]
    with StopOnInterrupt("cancelling the job; its converged part will be loaded") as stop:

        def note(st: dict) -> None:
            state = shown_state(st)
            if stop.requested() and not cancel_sent[0] and state != "reconnecting":
                client.cancel(job)
                cancel_sent[0] = True
            if state != shown[0] and state in ("resuming", "reconnecting"):
                bar.note(f"{state}: {st.get('note') or ''}".rstrip(": "))
            shown[0] = state
            bar.update(st.get("progress"))

        try:
            final = client.wait(job, poll_s=0.5, on_status=note, reconnect_s=300.0)
        finally:
            bar.close()
    print(f"job {job[:12]}: {final['state']}", file=stream or sys.stderr)
    try:
        _check(bpy.ops.heart.load_job(job_id=job), "load")
    except SystemExit:
        if stop.requested():
            print("interrupted before a state converged: nothing to load", file=sys.stderr)
            return EXIT_INTERRUPTED
        raise
    return EXIT_INTERRUPTED if stop.requested() else 0


def _simulate(args) -> int:
    _set_preferences(args.url, args.token, args.timeout)
    s = bpy.context.scene.hermite_heart
    s.pressure_kpa, s.steps, s.frame_step = args.pressure, args.steps, args.frame_step
    s.fixed_face_set = args.fixed_face_set
    heart_object(args.object)
    code = follow()
    print(
        f"job {s.job_id}: {s.job_state}; states keyed from frame {bpy.context.scene.frame_start} "
        f"to {bpy.context.scene.frame_end}"
    )
    return code


def cmd_simulate(args) -> int:
    enable_addon()
    _open(args.blend)
    code = _simulate(args)
    _save(args.out or args.blend)
    return code


def cmd_load_result(args) -> int:
    enable_addon()
    _open(args.blend)
    heart_object(args.object)
    _check(bpy.ops.heart.load_result(filepath=str(args.solution.resolve())), "load-result")
    _save(args.out or args.blend)
    return 0


def cmd_run(args) -> int:
    enable_addon()
    _open(args.blend)
    bpy.context.scene.hermite_heart.resolution = args.resolution
    heart_object(args.object)
    _derive(args.object)
    code = _simulate(args)
    _save(args.out or args.blend)
    return code


METRIC_KEYS = ("ef", "edv", "esv", "peak_pressure", "edp", "work_kpa_ml", "work_mmhg_ml")


def beat_metrics(solution: dict) -> list[dict]:
    """One row per finished beat and chamber: beat (1-based), chamber, fe (an FE cavity, else
    0D), EF (fraction), EDV/ESV (mL), peak pressure and EDP (mmHg), work (kPa·mL, mmHg·mL)."""
    rows = []
    for i, b in enumerate((solution.get("beat") or {}).get("beats", [])):
        for chamber, m in b.get("chambers", {}).items():
            row = {"beat": i + 1, "chamber": chamber, "fe": bool(m.get("fe", False))}
            row.update({k: float(m[k]) for k in METRIC_KEYS if isinstance(m.get(k), (int, float))})
            rows.append(row)
    return rows


def write_metrics(preview, out: Path) -> tuple[Path, Path]:
    """EF and work of the played beat as custom properties of ``preview`` (``hermite_<chamber>_ef``,
    ``hermite_<chamber>_work_kpa_ml``) and every beat's metrics in ``<out>.metrics.json`` and
    ``.csv``; returns the two files."""
    import csv

    from hermite_heart import document_blob

    solution = document_blob.decode(preview["hermite_solution"])
    rows = beat_metrics(solution)
    meta = preview.get("hermite_beat")
    played = None if meta is None else int(meta["beat"]) + 1
    for row in rows:
        if row["beat"] == played:
            for key in ("ef", "work_kpa_ml", "edv", "esv", "peak_pressure"):
                if key in row:
                    preview[f"hermite_{row['chamber']}_{key}"] = row[key]
    stem = out.with_suffix("")
    js, cs = stem.with_name(stem.name + ".metrics.json"), stem.with_name(stem.name + ".metrics.csv")
    js.write_text(
        json.dumps(
            {
                "outcome": solution.get("outcome"),
                "played_beat": played,
                "played_complete": None if meta is None else bool(meta.get("complete", True)),
                "units": {
                    "ef": "1",
                    "edv": "mL",
                    "esv": "mL",
                    "peak_pressure": "mmHg",
                    "edp": "mmHg",
                    "work_kpa_ml": "kPa mL",
                    "work_mmhg_ml": "mmHg mL",
                },
                "beats": rows,
            },
            indent=1,
        )
    )
    with cs.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["beat", "chamber", "fe", *METRIC_KEYS])
        w.writeheader()
        w.writerows(rows)
    return js, cs


def cmd_beat(args) -> int:
    """A heartbeat as the panel runs it (see the module docstring)."""
    enable_addon()
    _new_scene()
    s = bpy.context.scene.hermite_heart
    if hasattr(s, "template"):
        s.template = args.template
    s.template_size = args.size  # lv-ellipsoid only: the adult LV unless asked for Land's
    _check(bpy.ops.heart.new_template(template=args.template, resolution=args.resolution), "template")
    obj = heart_object(args.object)
    _derive(obj.name)
    s.protocol, s.beats = "heartbeat", args.beats
    for name in ("heart_rate", "dt_ms", "prerun_beats", "state_every_ms"):
        if getattr(args, name) is not None:
            setattr(s, name, getattr(args, name))
    if args.fixed_face_set is not None:
        s.fixed_face_set = args.fixed_face_set  # else the panel's default: the mesh's valve plane
    heart_object(obj.name)
    out = args.out.resolve()
    data_dir = args.data_dir or out.with_name(out.stem + "-service")
    with contextlib.ExitStack() as stack:
        url = args.url or stack.enter_context(local_service(data_dir))
        _set_preferences(url, args.token, args.timeout)
        print(
            f"{args.template} at {args.resolution} resolution, {args.beats} beat(s) at {s.heart_rate:g} bpm "
            f"(dt {s.dt_ms:g} ms, fixed {s.fixed_face_set!r}) on {url}"
        )
        code = follow()
    preview = next((o for o in bpy.data.objects if o.get("hermite_kind") == "preview"), None)
    if preview is None or "hermite_solution" not in preview:  # interrupted before anything converged
        _save(out)
        return code
    keys = preview.data.shape_keys
    js, cs = write_metrics(preview, out)
    _save(out)
    print(f"  {0 if keys is None else len(keys.key_blocks) - 1} shape keys on {preview.name}")
    for key in sorted(k for k in preview.keys() if k.endswith(("_ef", "_work_kpa_ml"))):
        value = preview[key]
        print(
            f"  {key.removeprefix('hermite_')}: {100 * value:.1f} %"
            if key.endswith("_ef")
            else f"  {key.removeprefix('hermite_')}: {value:.1f} kPa·mL"
        )
    print(f"  metrics: {js}, {cs}")
    return code


def face_sets(obj) -> list[str]:
    """Face-set names of a heart object's mesh document."""
    from hermite_heart.operators import mesh_document_of

    return sorted(mesh_document_of(obj).face_sets)


def cmd_model(args) -> int:
    """The modelling operators on a saved scene (issue 15), each saved back."""
    enable_addon()
    _open(args.blend)
    if args.command == "extrude-wall":  # any mesh object with quads: a new control-mesh object
        src = bpy.data.objects.get(args.object or "")
        if src is None or src.type != "MESH":
            raise SystemExit(
                f"error: extrude-wall: give --object, a mesh object with quads (got {args.object!r})"
            )
        for other in bpy.context.view_layer.objects:
            other.select_set(False)
        src.select_set(True)
        bpy.context.view_layer.objects.active = src
        _check(bpy.ops.heart.extrude_wall(thickness=args.thickness, layers=args.layers), "extrude-wall")
    else:
        heart_object(args.object)
        if args.command == "update-hexes":
            _check(bpy.ops.heart.update_hexes(), "update-hexes")
        elif args.command == "fit":
            _check(
                bpy.ops.heart.fit_surface(
                    target=args.target,
                    face_set=args.face_set,
                    target_2=args.target_2 or "",
                    face_set_2=args.face_set_2,
                    iterations=args.iterations,
                ),
                "fit",
            )
            print(f"fit: {bpy.context.scene.hermite_heart.quality}")
        elif args.command == "regularise":
            _check(bpy.ops.heart.regularise(sweeps=args.sweeps), "regularise")
        elif args.command == "quality":
            _check(bpy.ops.heart.quality_overlay(worst=args.worst), "quality")
    _save(args.out or args.blend)
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="headless.py", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("template", help="new scene with a template mesh")
    t.add_argument("name", choices=["lv-ellipsoid", "sphere-shell", "beam"])
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--circumferential", type=int, default=8)
    t.add_argument("--longitudinal", type=int, default=4)
    t.add_argument("--transmural", type=int, default=1)
    t.set_defaults(func=cmd_template)
    e = sub.add_parser("export", help="write the scene's mesh document")
    e.add_argument("blend", type=Path)
    e.add_argument("--out", type=Path, required=True, help=".json or .npz")
    e.add_argument("--derived", action="store_true", help="write the derived heart-mesh document instead")
    e.set_defaults(func=cmd_export)
    for name, func, help_ in (
        ("derive", cmd_derive, "derive and preview"),
        ("simulate", cmd_simulate, "submit, wait, load shape keys"),
        ("run", cmd_run, "derive, simulate and save"),
    ):
        c = sub.add_parser(name, help=help_)
        c.add_argument("blend", type=Path)
        c.add_argument("--out", type=Path)
        c.add_argument("--resolution", type=int, default=4)
        if name != "derive":
            c.add_argument("--url", required=True, help="service base URL, e.g. http://127.0.0.1:8000")
            c.add_argument("--token", default="")
            c.add_argument("--timeout", type=float, default=60.0, help="per-request timeout (s)")
            c.add_argument("--pressure", type=float, default=2.0, help="end pressure (kPa)")
            c.add_argument("--steps", type=int, default=4)
            c.add_argument("--frame-step", type=int, default=5)
            c.add_argument(
                "--fixed-face-set",
                default="",
                help="face set held fixed (default: the mesh's valve plane, base or av_plane)",
            )
        c.set_defaults(func=func)
    b = sub.add_parser("beat", help="a heartbeat as the panel runs it, saved with its metrics")
    b.add_argument("--template", choices=["lv-ellipsoid", "biventricular", "four-chamber"], required=True)
    b.add_argument("--resolution", choices=["coarse", "default", "fine"], default="coarse")
    b.add_argument("--beats", type=int, default=1, help="heartbeats (the last one is keyed)")
    b.add_argument("--size", choices=["human", "land"], default="human", help="lv-ellipsoid's size")
    b.add_argument("--out", type=Path, required=True, help="the .blend to write")
    b.add_argument("--url", help="service base URL (default: start one on loopback for the run)")
    b.add_argument("--data-dir", type=Path, help="local service's data (default: beside --out)")
    b.add_argument("--token", default="")
    b.add_argument("--timeout", type=float, default=120.0, help="per-request timeout (s)")
    b.add_argument("--heart-rate", dest="heart_rate", type=float, help="bpm (default: the panel's)")
    b.add_argument("--dt-ms", dest="dt_ms", type=float, help="time step (ms; default: the panel's)")
    b.add_argument("--prerun-beats", dest="prerun_beats", type=int, help="0D beats first (panel's)")
    b.add_argument("--state-every-ms", dest="state_every_ms", type=float, help="state sampling (ms)")
    b.add_argument("--fixed-face-set", help="face set held fixed (default: the panel's)")
    b.set_defaults(func=cmd_beat)
    r = sub.add_parser("load-result", help="shape keys from a solution document file")
    r.add_argument("blend", type=Path)
    r.add_argument("solution", type=Path)
    r.add_argument("--out", type=Path)
    r.set_defaults(func=cmd_load_result)
    for name, help_ in (
        ("update-hexes", "recover the hexahedra after edits made with Blender's own tools"),
        ("extrude-wall", "a hex wall from the quads of --object (a new control mesh)"),
        ("fit", "fit the derived Hermite surface of a face set to a target object"),
        ("regularise", "Laplacian regularisation of the control mesh"),
        ("quality", "scaled-Jacobian colours per hex, the worst selected"),
    ):
        m = sub.add_parser(name, help=help_)
        m.add_argument("blend", type=Path)
        m.add_argument("--out", type=Path)
        m.set_defaults(func=cmd_model)
        if name == "extrude-wall":
            m.add_argument("--thickness", type=float, default=3.0)
            m.add_argument("--layers", type=int, default=1)
        if name == "fit":
            m.add_argument("--target", required=True, help="name of the target mesh object")
            m.add_argument("--face-set", default="endocardium")
            m.add_argument("--target-2", help="a second target object, fitted together (e.g. the epicardium)")
            m.add_argument("--face-set-2", default="epicardium")
            m.add_argument("--iterations", type=int, default=6)
        if name == "regularise":
            m.add_argument("--sweeps", type=int, default=10)
        if name == "quality":
            m.add_argument("--worst", type=int, default=5)
    for c in sub.choices.values():
        c.add_argument("--object", help="object to use (default: the scene's first Hermite Heart mesh)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one command; bad input and failed operators end in one line on stderr (exit 2)."""
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except RuntimeError as exc:
        # bpy.ops raises RuntimeError("Error: <the operator's report>") when an operator reports
        # an error: that report is already the one-line reason
        print(f"error: {args.command}: {str(exc).removeprefix('Error: ').strip()}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        print(f"error: {args.command}: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        from hermite_heart.shared.documents.errors import DocumentError

        if isinstance(exc, DocumentError):
            print(f"error: {args.command}: {exc}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":
    sys.exit(main())
