"""Screenshot of the Heart sidebar panel in a real Blender window (README; not run in CI).

The ``bpy`` wheel has no window, so the panel is drawn by a desktop Blender under a virtual X
server. Tested with Debian's Blender 3.4.1 (``apt-get install blender xvfb xdotool imagemagick
python3-numpy``; its Python 3.11 and numpy 1.24). It runs the add-on unchanged, registered
directly (3.4 knows no extensions and the add-on has no ``bl_info``), with one shim of this tool
for an API the add-on uses that 3.4 lacks (``Mesh.shade_smooth()``, Blender 3.6+). It cannot read
a .blend written by Blender 5.0 ("not a blend file"), so the scene is rebuilt from the run's own
documents: the same template and Derive, the run's derived and fibred meshes bit for bit (another
numpy rounds Derive and the fibres differently in the last digits, and a solution belongs to one
mesh digest), then the solution played on the preview as *Simulate* does
(``sim_operators.apply_solution``), the hidden cage active as after a run.

Usage (the project's Python, with the bpy wheel, after ``./run main``)::

    python tools/panel_screenshot.py [out/heart.blend] [--out docs/images/panel.png]
        [--field active_tension] [--blender blender] [--size 1600x1100]

Steps: read the scene settings, the derived and fibred meshes and the solution from the .blend
(bpy wheel); start ``Xvfb``; start Blender without its splash screen and with this file as
``--python`` (``--inside``): stage and register the add-on, build the scene, open the 3-D view's
sidebar, look through the camera at the frame of peak active tension and write the sidebar's
position; click the *Heart* tab and the panel headers (``xdotool``: Blender 3.4 has no Python API
for the active sidebar tab or a panel's open state); grab the 3-D view (ImageMagick ``import``);
stop Blender and Xvfb. Known gap: the PV-loop and legend icons (``template_icon`` of image
previews) stay blank in Blender 3.4 under Xvfb.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# scene settings copied into the rebuilt scene (everything the panel shows that the run set)
SETTINGS = (
    "template",
    "template_size",
    "circumferential",
    "longitudinal",
    "transmural",
    "resolution",
    "protocol",
    "heart_rate",
    "beats",
    "sigma_scale",
    "helix_endo",
    "helix_epi",
    "infarct_set",
    "infarct_scale",
    "dt_ms",
    "state_every_ms",
    "prerun_beats",
    "fixed_face_set",
    "playback_beat",
    "playback_speed",
    "job_id",
    "job_state",
    "job_progress",
    "job_message",
)


def export_scene(blend: Path, work: Path) -> None:
    """With the bpy wheel: the settings (JSON) and the preview's solution (NPZ) of ``blend``."""
    import base64

    import bpy

    sys.path.insert(0, str(ROOT / "tools"))
    import headless

    headless.enable_addon()  # the scene's settings are the add-on's properties
    bpy.ops.wm.open_mainfile(filepath=str(blend.resolve()))
    s = bpy.context.scene.hermite_heart
    settings = {k: getattr(s, k) for k in SETTINGS if hasattr(s, k)}
    preview = next(o for o in bpy.data.objects if o.get("hermite_kind") == "preview")
    cage = bpy.data.objects[preview["hermite_source"]]
    (work / "derived.txt").write_text(cage["hermite_derived"])  # the derived mesh, as the blob it is kept in
    from hermite_heart import display
    from hermite_heart.request_builder import with_beat_fibres

    from shared.documents.document_files import dumps_npz

    solved = with_beat_fibres(display.preview_document(preview), s.helix_endo, s.helix_epi)
    (work / "solved.npz").write_bytes(dumps_npz(solved.to_dict()))  # the mesh the solution belongs to
    (work / "solution.npz").write_bytes(base64.b64decode(preview["hermite_solution"].encode("ascii")))
    (work / "settings.json").write_text(json.dumps(settings))


def _shims(bpy) -> None:
    """Blender API the add-on uses that an older desktop Blender lacks, provided by this tool only
    (the add-on is not changed for old Blenders): ``Mesh.shade_smooth()`` is Blender 3.6+."""
    if not hasattr(bpy.types.Mesh, "shade_smooth"):

        def shade_smooth(self):
            self.polygons.foreach_set("use_smooth", [True] * len(self.polygons))

        bpy.types.Mesh.shade_smooth = shade_smooth
        print("panel_screenshot: shim Mesh.shade_smooth (Blender < 3.6)")


def inside(work: Path, field: str) -> None:
    """In a desktop Blender (``--python``): build the scene and report the sidebar's geometry."""
    import bpy

    _shims(bpy)
    sys.path.insert(0, str(ROOT / "tools"))
    import build_extension

    build_extension.stage(work / "stage")
    sys.path.insert(0, str(work / "stage"))
    import hermite_heart

    hermite_heart.register()
    from hermite_heart import document_blob, sim_operators
    from hermite_heart.shared.documents.document_files import loads_npz

    settings = json.loads((work / "settings.json").read_text())
    solution = loads_npz((work / "solution.npz").read_bytes())

    def build():
        window = bpy.context.window_manager.windows[0]
        area = next(a for a in window.screen.areas if a.type == "VIEW_3D")
        region = next(r for r in area.regions if r.type == "WINDOW")
        with bpy.context.temp_override(window=window, area=area, region=region):
            for obj in list(bpy.data.objects):
                bpy.data.objects.remove(obj)
            s = bpy.context.scene.hermite_heart
            for key in (
                "template",
                "template_size",
                "circumferential",
                "longitudinal",
                "transmural",
                "resolution",
            ):
                setattr(s, key, settings[key])
            bpy.ops.heart.new_template(template=settings["template"])
            cage = bpy.context.active_object
            bpy.ops.heart.derive()
            # The run's derived mesh, bit for bit: Derive under another numpy (Debian's 1.24 here)
            # rounds differently in the last digits, and a solution belongs to one mesh digest.
            from hermite_heart import derive_step

            mine = derive_step.derived_document(cage)
            cage[derive_step.DERIVED_PROP] = (work / "derived.txt").read_text()
            theirs = derive_step.derived_document(cage)
            print(
                "panel_screenshot: derived here vs the run's: digest "
                f"{'equal' if mine.digest() == theirs.digest() else 'differs'}, max |dparameters| = "
                f"{float(abs(mine.parameters - theirs.parameters).max()):.2e} mm"
            )
            for key, value in settings.items():
                setattr(s, key, value)
            s.field = field
            # sim_operators.apply_solution, with the run's own fibred mesh (fibres made under another
            # numpy differ in the last digits too, so the add-on would not find the solution's mesh)
            from hermite_heart import beat_playback
            from hermite_heart.shared.documents.mesh_document import MeshDocument

            solved = MeshDocument.from_dict(loads_npz((work / "solved.npz").read_bytes()))
            assert solved.digest() == solution["mesh_digest"]
            preview = sim_operators._stage(bpy.context, cage, derive_step.derived_document(cage))
            beat_playback.load_beat(
                bpy.context, preview, solved, solution, s.playback_beat, s.playback_speed, s.field
            )
            preview[sim_operators.SOLUTION_PROP] = document_blob.encode(solution)
            meta = preview["hermite_beat"]
            # the frame of the beat's largest active tension (peak systole)
            import numpy as np
            from hermite_heart.shared.documents.solution_document import SolutionDocument

            sol = SolutionDocument.from_dict(solution)
            ta = sol.gauss_fields["active_tension"].max(axis=(1, 2))
            peak = int(np.argmax([ta[np.argmin(np.abs(sol.time - t))] for t in meta["times"]]))
            bpy.context.scene.frame_set(meta["frame_start"] + peak * meta["frame_step"])
            bpy.context.view_layer.objects.active = cage  # as after Simulate (the cage is hidden)
        space = area.spaces.active
        space.show_region_ui = True
        space.shading.type = "SOLID"
        space.shading.color_type = "VERTEX"
        space.overlay.show_floor = space.overlay.show_axis_x = space.overlay.show_axis_y = False
        space.region_3d.view_perspective = "CAMERA"
        return None

    def report():
        window = bpy.context.window_manager.windows[0]
        area = next(a for a in window.screen.areas if a.type == "VIEW_3D")
        ui = next(r for r in area.regions if r.type == "UI")
        geometry = {
            "window": [window.width, window.height],
            "area": [area.x, area.y, area.width, area.height],
            "sidebar": [ui.x, ui.y, ui.width, ui.height],
        }
        (work / "geometry.json").write_text(json.dumps(geometry))
        return None

    bpy.app.timers.register(build, first_interval=1.0)
    bpy.app.timers.register(report, first_interval=4.0)


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float, log: Path) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            tail = log.read_text(errors="replace")[-3000:] if log.exists() else ""
            raise SystemExit(f"error: Blender did not get to {path.name}; its log ends:\n{tail}")
        time.sleep(0.5)


def shoot(blend: Path, out: Path, field: str, blender: str, size: str) -> Path:
    for tool in (blender, "Xvfb", "xdotool", "import"):
        if shutil.which(tool) is None:
            raise SystemExit(f"error: {tool} not found (apt-get install blender xvfb xdotool imagemagick)")
    w, h = (int(v) for v in size.split("x"))
    work = Path(tempfile.mkdtemp(prefix="hermite-panel-"))
    export_scene(blend, work)
    display = ":97"
    env = {**os.environ, "DISPLAY": display}
    env.pop("PYTHONPATH", None)  # Blender's own Python and numpy, not this project's venv
    xvfb = subprocess.Popen(["Xvfb", display, "-screen", "0", f"{w}x{h}x24", "-nolisten", "tcp"])
    log = work / "blender.log"
    # factory settings without the splash screen (it would cover the view and take the keys)
    env["BLENDER_USER_CONFIG"] = str(work / "config")
    subprocess.run(
        [
            blender,
            "-b",
            "--factory-startup",
            "--python-expr",
            "import bpy; bpy.context.preferences.view.show_splash = False; bpy.ops.wm.save_userpref()",
        ],
        env=env,
        check=True,
        capture_output=True,
    )
    try:
        time.sleep(1.5)
        with log.open("w") as f:
            proc = subprocess.Popen(
                [
                    blender,
                    "--window-geometry",
                    "0",
                    "0",
                    str(w),
                    str(h),
                    "--python",
                    str(Path(__file__).resolve()),
                    "--",
                    "--inside",
                    str(work),
                    "--field",
                    field,
                ],
                env=env,
                stdout=f,
                stderr=subprocess.STDOUT,
            )
        try:
            _wait_for(work / "geometry.json", proc, 180.0, log)
            g = json.loads((work / "geometry.json").read_text())
            win_h = g["window"][1]
            x, y, rw, rh = g["sidebar"]
            top, right = win_h - (y + rh), x + rw  # the sidebar's top edge and right edge, from the top

            def click(px: int, py: int) -> None:
                subprocess.run(["xdotool", "mousemove", str(px), str(py)], env=env, check=True)
                time.sleep(0.4)
                subprocess.run(["xdotool", "click", "1"], env=env, check=True)
                time.sleep(0.8)

            time.sleep(2.0)
            # no window manager: give Blender's window the keyboard focus (a window never activated
            # takes no input)
            for wid in subprocess.run(
                ["xdotool", "search", "--name", "Blender"],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            ).stdout.split():
                subprocess.run(["xdotool", "windowfocus", wid], env=env, check=False)
            time.sleep(0.5)
            # The Heart tab, below Item, Tool and View (Blender 3.4's factory UI at scale 1: the tab
            # strip's centre 13 px from the right edge, the Heart tab 161 px below the sidebar's top;
            # measured on the screenshots). Clicked twice: the first click may only activate.
            click(right - 13, top + 161)
            click(right - 13, top + 161)
            # Only the Simulate panel open, so that all of it (playback included) fits: Ctrl+click on the
            # Mesh header opens it alone, a click closes it, then every header is collapsed, 27 px
            # apart from the sidebar's top (Modelling, Mesh, Sets, Derive, Simulate), and Simulate opens
            subprocess.run(["xdotool", "mousemove", str(x + rw // 2), str(top + 43)], env=env, check=True)
            time.sleep(0.4)
            subprocess.run(["xdotool", "keydown", "ctrl", "click", "1", "keyup", "ctrl"], env=env, check=True)
            time.sleep(1.2)
            click(x + rw // 2, top + 43)
            time.sleep(0.6)
            click(x + rw // 2, top + 124)
            subprocess.run(["xdotool", "mousemove", str(x // 2), str(top + rh // 2)], env=env, check=True)
            # image preview icons (PV loop, legend) are made by a background job; moving the pointer
            # over the sidebar redraws it once they are done
            for _ in range(3):
                time.sleep(1.5)
                subprocess.run(
                    ["xdotool", "mousemove", str(x + rw // 2), str(top + rh - 20)], env=env, check=True
                )
                time.sleep(0.5)
                subprocess.run(["xdotool", "mousemove", str(x // 2), str(top + rh // 2)], env=env, check=True)
            time.sleep(1.0)
            out.parent.mkdir(parents=True, exist_ok=True)
            ax, ay, aw, ah = g["area"]
            crop = f"{aw}x{ah}+{ax}+{win_h - (ay + ah)}"
            subprocess.run(
                ["import", "-window", "root", "-crop", crop, "+repage", str(out)], env=env, check=True
            )
        finally:
            proc.terminate()
            proc.wait(30)
    finally:
        xvfb.terminate()
        xvfb.wait(10)
    print(f"wrote {out} ({log})")
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--" in argv:  # inside Blender: our arguments follow "--"
        argv = argv[argv.index("--") + 1 :]
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("blend", type=Path, nargs="?", default=ROOT / "out" / "heart.blend")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "images" / "panel.png")
    p.add_argument("--field", default="active_tension")
    p.add_argument("--blender", default="blender")
    p.add_argument("--size", default="1600x1100")
    p.add_argument("--inside", type=Path, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.inside is not None:
        inside(args.inside, args.field)
        return 0
    shoot(args.blend, args.out, args.field, args.blender, args.size)
    return 0


if __name__ == "__main__":
    code = main()
    if "--inside" not in sys.argv:
        sys.exit(code)
