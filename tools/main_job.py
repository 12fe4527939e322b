"""The main job (README command 1): a heartbeat end to end on the embedded defaults, in one command.

1. start the solver service on a free loopback port (SQLite job store under ``out/service-data``);
2. build the human-size LV template's control mesh in a headless Blender scene (the bpy wheel)
   and derive its cubic-Hermite mesh and smooth preview;
3. submit a heartbeat from the Simulate panel's properties (the one beat-request builder's
   defaults, ``docs/physiology-defaults.md``: reduced Holzapfel–Ogden of Jafari 2019, helix
   fibres +60° → −60°, Lumens active stress, R1 closed loop with 0D atria and RV) and wait;
4. key the last beat as shape keys with fibre-strain colours and the PV marker, save
   ``out/heart.blend``; write the last beat as a VTU series for ParaView (times in seconds,
   fibres, E_ff, active tension and fibre stress), the PV loops ``out/pv.png`` and the cycle
   table ``out/cycle.csv``;
5. print EF, peak pressure and work per beat and where everything is, and stop the service.

Usage: ``python tools/main_job.py [--out out] [--beats 2] [--dt-ms 2] [--protocol inflation]``
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import bpy  # noqa: E402
import headless  # noqa: E402
import numpy as np  # noqa: E402

from shared.beat_request import BeatChoices  # noqa: E402

_BEAT = BeatChoices()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_service(data_dir: Path, log_path: Path) -> tuple[subprocess.Popen, str]:
    """``hermite-heart serve`` on 127.0.0.1 (a subprocess); returns it and its URL once healthy."""
    port = _free_port()
    log = log_path.open("w")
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
        ],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60.0
    while True:
        try:
            urllib.request.urlopen(f"{url}/healthz", timeout=1.0).read()
            return proc, url
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                raise SystemExit(f"error: the service did not start; see {log_path}") from None
            time.sleep(0.2)


def save_pv_plot(volumes_ml, pressures_kpa, path: Path, title: str) -> Path:
    """Labelled pressure–volume plot (matplotlib; the add-on's own image is unlabelled numpy raster)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=100)
    ax.plot(volumes_ml, pressures_kpa, "o-", color="#c01a1a")
    ax.set_xlabel("cavity volume (mL)")
    ax.set_ylabel("cavity pressure (kPa)")
    ax.set_title(title)
    ax.grid(True, alpha=0.4)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "out")
    p.add_argument("--protocol", choices=("heartbeat", "inflation"), default="heartbeat")
    p.add_argument("--beats", type=int, default=2, help="heartbeats (the last one is keyed)")
    # the beat's defaults are the builder's (shared.beat_request.BeatChoices), as on the panel
    p.add_argument("--dt-ms", type=float, default=1e3 * _BEAT.dt_s, help="time step in systole (ms)")
    p.add_argument(
        "--prerun-beats", type=int, default=_BEAT.prerun_beats, help="0D beats before the FE beat starts"
    )
    p.add_argument("--pressure", type=float, default=2.0, help="inflation: end cavity pressure (kPa)")
    p.add_argument("--steps", type=int, default=4, help="inflation: load steps")
    p.add_argument("--circumferential", type=int, default=8)
    p.add_argument("--longitudinal", type=int, default=4)
    p.add_argument("--resolution", type=int, default=6, help="preview samples per face edge")
    args = p.parse_args(argv)
    # SIGTERM runs the finally clause below too, so the service never outlives the job.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    beat = args.protocol == "heartbeat"

    proc, url = start_service(out / "service-data", out / "service.log")
    try:
        module = headless.enable_addon()
        bpy.ops.wm.read_homefile(use_empty=True)
        s = bpy.context.scene.hermite_heart
        s.circumferential, s.longitudinal, s.transmural = args.circumferential, args.longitudinal, 1
        s.template_size = "human" if beat else "land"
        s.resolution, s.pressure_kpa, s.steps, s.frame_step = args.resolution, args.pressure, args.steps, 10
        headless._check(bpy.ops.heart.new_template(template="lv-ellipsoid"), "template")
        obj = bpy.context.active_object
        if obj.get("hermite_kind") == "control":
            headless._check(bpy.ops.heart.derive(), "derive")
            print(f"derived: {s.quality}")
        prefs = module.preferences.get(bpy.context)
        prefs.service_url, prefs.timeout_s, prefs.job_timeout_min = url, 120.0, 120.0
        if beat:
            s.protocol, s.beats, s.dt_ms, s.prerun_beats = (
                "heartbeat",
                args.beats,
                args.dt_ms,
                args.prerun_beats,
            )
            s.state_every_ms, s.field, s.playback_speed = 10.0, "fibre_strain", 0.25
            print(
                f"submitting {args.beats} heartbeats of the human LV to {url} (R1 circulation, Lumens, "
                f"HO; dt {args.dt_ms} ms) ..."
            )
        else:
            print(f"submitting a passive inflation to {url} ({args.pressure} kPa in {args.steps} steps) ...")
        headless._check(bpy.ops.heart.simulate(), "simulate")
        print(f"job {s.job_id}: {s.job_state}")
        blend = out / "heart.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    finally:
        proc.terminate()
        proc.wait(30)

    from hermite_heart import display, document_blob
    from hermite_heart.solution_series import playback_series

    from shared.mesh_document import MeshDocument
    from shared.solution_document import SolutionDocument
    from solver_service.export import export_series

    preview = next(o for o in bpy.data.objects if o.get("hermite_kind") == "preview")
    solution = document_blob.decode(preview["hermite_solution"])
    doc = MeshDocument.from_dict(display.preview_document(preview).to_dict())
    scene = bpy.context.scene
    if beat:
        from hermite_heart.request_builder import with_beat_fibres

        from solver_service.commands.solve import write_cycle_csv, write_pv_png

        sol = SolutionDocument.from_dict(solution)
        fibred = with_beat_fibres(doc, s.helix_endo, s.helix_epi)
        meta = preview["hermite_beat"]
        t0_, t1_ = meta["t_start"], meta["t_end"]
        sel = np.flatnonzero((sol.time >= t0_ - 1e-9) & (sol.time <= t1_ + 1e-9))
        vtu = export_series(
            fibred,
            list(sol.parameters[sel]),
            out / "heart_series.pvd",
            times=[float(t) for t in sol.time[sel]],
            solution=sol,
            indices=[int(i) for i in sel],
        )
        png = write_pv_png(sol, out / "pv.png")
        csv = write_cycle_csv(sol, out / "cycle.csv")
        print(f"\nfinished in {time.perf_counter() - t0:.1f} s")
        print(
            f"  Blender scene (last beat as shape keys, fibre-strain colours, frames "
            f"{scene.frame_start}-{scene.frame_end}): {blend}"
        )
        print(f"  ParaView series (last beat, times in s): {vtu[0]} ({len(vtu) - 1} VTU files)")
        print(f"  PV loops: {png}")
        print(f"  cycle table (t, p, V, flows): {csv}")
        for i, b in enumerate(sol.beat["beats"]):
            lv = b["chambers"]["lv"]
            print(
                f"  beat {i + 1}: LV EDV {lv['edv']:.1f} mL, ESV {lv['esv']:.1f} mL, "
                f"EF {100 * lv['ef']:.1f} %, peak {lv['peak_pressure']:.1f} mmHg, "
                f"work {lv['work_kpa_ml']:.1f} kPa·mL ({b['wall_s']:.0f} s)"
            )
        return 0
    series = playback_series(doc, solution)
    vtu = export_series(
        doc, list(series.states), out / "heart_series.pvd", times=list(range(series.states.shape[0]))
    )
    png = save_pv_plot(
        series.volumes_ml,
        series.pressures_kpa,
        out / "pv.png",
        title="LV passive inflation (Guccione C = 10 kPa, isotropic)",
    )
    print(f"\nfinished in {time.perf_counter() - t0:.1f} s")
    print(f"  Blender scene (shape keys, frames {scene.frame_start}-{scene.frame_end}): {blend}")
    print(f"  ParaView series: {vtu[0]} ({len(vtu) - 1} VTU files)")
    print(f"  pressure-volume curve: {png}")
    print("  volumes (mL): " + ", ".join(f"{v:.2f}" for v in series.volumes_ml))
    print("  pressures (kPa): " + ", ".join(f"{v:.2f}" for v in series.pressures_kpa))
    return 0


if __name__ == "__main__":
    sys.exit(main())
