"""``hermite-heart reproduce jafari2019 --out DIR [--mesh four-chamber|biventricular] [--beats 7] [--quick]``.

Runs the healthy and the acute-infarct heart of Jafari et al. 2019 side by side (two worker
processes) and writes ``DIR/table3.csv``, ``DIR/table3.md``, ``DIR/pv_loops.png``,
``DIR/metrics.csv``, ``DIR/provenance.json`` and the two solution documents
(:mod:`solver_service.reproduction.jafari2019`). Prints the headline relative effects, the wall
time and the peak memory. The default mesh is the paper's four-chamber heart; ``--mesh
biventricular`` runs the ventricles alone (about a fifth of the time). ``--quick``: one beat on
the coarse mesh (the tests' variant).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from . import UserError

PAPERS = ("jafari2019",)


def run(args: argparse.Namespace) -> int:
    from ..reproduction.jafari2019 import Options, headline, reproduce

    if args.paper not in PAPERS:
        raise UserError(f"unknown paper {args.paper!r}; known: {', '.join(PAPERS)}")
    if args.beats < 1:
        raise UserError(f"--beats must be >= 1, got {args.beats}")
    if not 1e-4 <= args.dt <= 0.01:
        raise UserError(f"--dt must lie in [0.0001, 0.01] s, got {args.dt}")
    if args.reference is not None and args.unload != "none":
        raise UserError("--reference is run as given: drop --unload (unload first: hermite-heart unload)")
    if args.unload != "none" and args.geometry == "unloaded":
        raise UserError(
            "--geometry unloaded is already the zero-pressure state: drop --unload or use --geometry ed"
        )
    for name in ("time_limit", "convergence_time_limit"):
        v = getattr(args, name)
        if v is not None and not v > 0:
            raise UserError(f"--{name.replace('_', '-')} must be > 0 minutes, got {v}")
    if args.convergence_beats < 1:
        raise UserError(f"--convergence-beats must be >= 1, got {args.convergence_beats}")
    circulation = None
    if args.circulation is not None:
        text, where = args.circulation, ""
        if text.startswith("@"):  # a file of overrides, e.g. a published circulation's parameters
            path = Path(text[1:])
            try:
                text, where = path.read_text(), f" ({path})"
            except OSError as exc:
                raise UserError(f"--circulation: cannot read {path}: {exc.strerror or exc}") from None
        try:
            circulation = json.loads(text)
        except json.JSONDecodeError as exc:
            raise UserError(f"--circulation{where} is not JSON: {exc}") from None
        if not isinstance(circulation, dict):
            example = '{"resistances": {"sys": 1.05}}'
            raise UserError(f"--circulation must be a JSON object of R1 overrides, e.g. {example}")
        from shared.errors import DocumentError

        from ..circulation.parameters import R1Parameters

        try:
            R1Parameters.from_dict(circulation, path="--circulation")
        except DocumentError as exc:
            raise UserError(str(exc)) from None
    opts = Options(
        out=Path(args.out),
        mesh=args.mesh,
        beats=args.beats,
        quick=args.quick,
        resolution=args.resolution,
        geometry=args.geometry,
        convergence=args.convergence,
        convergence_beats=args.convergence_beats,
        unloading_check=not args.no_unloading_check,
        time_limit_min=args.time_limit,
        convergence_time_limit_min=args.convergence_time_limit,
        unload=None if args.unload == "none" else args.unload,
        workers=args.workers,
        dt_s=args.dt,
        prerun_beats=args.prerun_beats,
        fit=args.fit,
        sigma_scale=args.sigma_scale,
        c_rest=args.c_rest,
        circulation=circulation,
        reference=None if args.reference is None else Path(args.reference),
        infarct_set=args.infarct_set,
        infarct_seed=args.infarct_seed,
    )
    try:
        prov = reproduce(opts)
    except RuntimeError as exc:
        raise UserError(str(exc)) from None
    h = headline(prov)
    if args.json:
        print(json.dumps({"headline": h, "wall_s": prov["wall_s"], "peak_rss_mb": prov["peak_rss_mb"]}))
        return 0
    print((Path(args.out) / "table3.md").read_text())
    for extra in ("convergence.md", "unloading.md"):
        if (Path(args.out) / extra).exists():
            print((Path(args.out) / extra).read_text())
    print(
        f"infarct effect: total work {h['total_work_pct']:+.1f} % (paper -19.8 %), LV peak pressure "
        f"{h['lv_peak_pressure_pct']:+.1f} % (paper -13.1 %), RV work {h['rv_work_pct']:+.1f} % "
        f"(paper -10.4 %), LV work {h['lv_work_pct']:+.1f} % (paper -25.7 %)"
    )
    print(
        f"wall time {prov['wall_s']:.0f} s, peak memory {prov['peak_rss_mb']['together']:.0f} MB "
        f"(the two case workers' and the main process's peak RSS added), outputs in {args.out}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "reproduce", help="reproduce a paper's result (jafari2019: healthy vs infarct, Table 3)"
    )
    p.add_argument("paper", help="jafari2019")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--mesh",
        choices=["four-chamber", "biventricular"],
        default="four-chamber",
        help="four-chamber (default: the paper's heart, four FE chambers) or biventricular (the "
        "ventricles alone, the atria 0D; about a fifth of the time)",
    )
    p.add_argument(
        "--resolution",
        choices=["draft", "coarse", "refined"],
        default="coarse",
        help="template resolution (coarse: biventricular k=4 rows=4, 108 elements; refined k=5 rows=5, "
        "165 elements; draft (biventricular only) k=3 rows=3, 63 elements; four-chamber k=4 "
        "rows 5/4, 230 elements)",
    )
    p.add_argument(
        "--geometry",
        choices=["unloaded", "ed"],
        default=None,
        help="template size: 'unloaded' (zero-pressure; LV 50.1 / RV 46.7 mL biventricular, LV 49.8 / "
        "RV 46.3 / LA 31.0 / RA 25.0 mL four-chamber; default) or 'ed' (the template's own ED size, "
        "the default with --unload)",
    )
    p.add_argument(
        "--convergence",
        action="store_true",
        help="also run the next finer resolution with the same settings and compare (convergence.md)",
    )
    p.add_argument("--convergence-beats", type=int, default=1, help="beats of the refined run (default 1)")
    p.add_argument(
        "--time-limit",
        type=float,
        default=None,
        help="minutes of wall time for the chosen mesh's cases; they stop between time steps and the "
        "tables use the beats both completed",
    )
    p.add_argument("--convergence-time-limit", type=float, default=None, help="minutes for the refined cases")
    p.add_argument(
        "--no-unloading-check",
        action="store_true",
        help="skip Klotz / fixed-point unloading of the healthy ED state (unloading.md)",
    )
    p.add_argument("--beats", type=int, default=7, help="beats to run (default 7; stops at a steady state)")
    p.add_argument("--quick", action="store_true", help="one beat on the coarse mesh (a test-sized run)")
    p.add_argument(
        "--unload",
        choices=["none", "klotz", "fixed-point"],
        default="none",
        help="unload the template to a zero-pressure reference first (physiology.md 4)",
    )
    p.add_argument(
        "--infarct-set",
        default=None,
        help="use this element set of the mesh as the infarct (e.g. one marked in the Blender add-on, "
        "with --reference), its fraction of the LV wall measured and reported, instead of growing a "
        "15 %% patch",
    )
    p.add_argument(
        "--infarct-seed",
        choices=["apical-anterior", "anterior-groove"],
        default="apical-anterior",
        help="where the grown patch starts: the most apical apical_anterior element (default) or the "
        "one on the anterior interventricular groove (the LAD's course: more anterior septum)",
    )
    p.add_argument(
        "--reference", help="heart-mesh document to run on instead of the template (e.g. unloaded)"
    )
    p.add_argument(
        "--sigma-scale",
        type=float,
        default=None,
        help="Lumens sigma_act scale (contractility calibration; default protocol.SIGMA_SCALE)",
    )
    p.add_argument(
        "--c-rest",
        type=float,
        default=None,
        help="Lumens diastolic contractility C_rest (default protocol.C_REST = 0, KIT's choice: no "
        "rest tension, so the infarct's diastole equals the healthy one's; Lumens' own value is 0.02)",
    )
    p.add_argument(
        "--circulation",
        default=None,
        help="R1 overrides as JSON, or @FILE of JSON (beat.circulation.parameters; default "
        "protocol.CIRCULATION, the arterial windkessel scaled to this heart; '{}' for R1's own "
        "parameters)",
    )
    p.add_argument("--workers", type=int, default=2, help="worker processes (1 runs the cases in turn)")
    p.add_argument(
        "--dt",
        type=float,
        default=0.003,  # reproduction.protocol.DT_S (not imported here: the CLI starts without numpy)
        help="time step in s (default 0.003; the diastolic one up to 2x)",
    )
    p.add_argument("--prerun-beats", type=int, default=10, help="0D pre-run beats (default 10)")
    p.add_argument(
        "--fit",
        choices=["none", "first-beat", "every-beat"],
        default="first-beat",
        help="refit the 0D laws of the FE ventricles to their FE beat and re-run R1 to periodicity "
        "(beat.circulation.fit; default first-beat: periodic by beat 4 on the coarse BiV)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object (headline, wall, memory)")
    p.set_defaults(func=run)
