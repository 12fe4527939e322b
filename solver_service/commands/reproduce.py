"""``hermite-heart reproduce jafari2019 --out DIR [--mesh four-chamber|biventricular]
[--anatomy human|idealised] [--beats 7] [--quick]``.

Runs the healthy and the acute-infarct heart of Jafari et al. 2019 side by side (two worker
processes) and writes ``DIR/table3.csv``, ``DIR/table3.md``, ``DIR/pv_loops.png``,
``DIR/metrics.csv``, ``DIR/provenance.json`` and the two solution documents
(:mod:`solver_service.reproduction.jafari2019`). Prints the headline relative effects, the wall
time and the peak memory. The default mesh is the paper's four-chamber heart, on the human
template (``--anatomy idealised``: the parametric one); ``--mesh biventricular`` runs the
ventricles alone (the idealised template by default; about a fifth of the time). ``--quick``: one beat on
the coarse mesh (the tests' variant). Progress on stderr: a bar per case on a terminal (beat, time
in the cycle, phase, Newton iteration, ETA), a line per beat in a log; Ctrl-C stops both cases
after their current step, writes the tables of the beats they completed and exits 130.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from . import UserError

PAPERS = ("jafari2019",)


def run(args: argparse.Namespace) -> int:
    from ..reproduction.jafari2019 import Options, reproduce
    from ..reproduction.provenance import headline

    if args.paper not in PAPERS:
        raise UserError(f"unknown paper {args.paper!r}; known: {', '.join(PAPERS)}")
    if args.beats < 1:
        raise UserError(f"--beats must be >= 1, got {args.beats}")
    if not 1e-4 <= args.dt <= 0.01:
        raise UserError(f"--dt must lie in [0.0001, 0.01] s, got {args.dt}")
    if args.reference is not None and args.unload not in (None, "none"):
        raise UserError("--reference is run as given: drop --unload (unload first: hermite-heart unload)")
    if args.unload not in (None, "none") and args.geometry == "unloaded":
        raise UserError(
            "--geometry unloaded is already the zero-pressure state: drop --unload or use --geometry ed"
        )
    for name in ("time_limit", "convergence_time_limit"):
        v = getattr(args, name)
        if v is not None and not v > 0:
            raise UserError(f"--{name.replace('_', '-')} must be > 0 minutes, got {v}")
    if args.calibrate is not None and args.envelope:
        raise UserError(
            "choose one of --calibrate or --envelope (the envelope calibrates every point itself)"
        )
    if args.calibrate is not None and args.calibrate_rounds < 1:
        raise UserError(f"--calibrate-rounds must be >= 1, got {args.calibrate_rounds}")
    if args.envelope and args.envelope_workers < 1:
        raise UserError(f"--envelope-workers must be >= 1, got {args.envelope_workers}")
    if args.envelope and args.envelope_corners < 0:
        raise UserError(f"--envelope-corners must be >= 0, got {args.envelope_corners}")
    if args.envelope_grid is not None:
        try:
            args.envelope_grid = json.loads(args.envelope_grid)
        except json.JSONDecodeError as exc:
            raise UserError(f"--envelope-grid is not JSON: {exc}") from None
        if not isinstance(args.envelope_grid, dict):
            raise UserError('--envelope-grid must be a JSON object, e.g. {"lv_scale": [1, 0.5]}')
    for name in ("steady_state_ml", "steady_state_pct"):
        v = getattr(args, name)
        if v is not None and not v > 0:
            raise UserError(f"--{name.replace('_', '-')} must be > 0, got {v}")
    if args.calibrate_start is not None:
        args.calibrate_start = _calibrate_start(args.calibrate_start)
    if args.convergence_beats < 1:
        raise UserError(f"--convergence-beats must be >= 1, got {args.convergence_beats}")
    from ..reproduction.human_heart import anatomy_of

    anatomy = anatomy_of(args.mesh, args.anatomy)  # None: the mesh's default (four-chamber human)
    if anatomy == "human" and (args.resolution != "coarse" or args.convergence):
        given = "--anatomy human" if args.anatomy else f"the {args.mesh} mesh's default anatomy, human,"
        raise UserError(
            f"{given}: the human {args.mesh} template has one resolution (the fit's): drop "
            "--resolution and --convergence, or run the idealised template (--anatomy idealised)"
        )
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
        from shared.documents.errors import DocumentError

        from ..circulation.parameters import R1Parameters

        try:
            R1Parameters.from_dict(circulation, path="--circulation")
        except DocumentError as exc:
            raise UserError(str(exc)) from None
    opts = Options(
        out=Path(args.out),
        mesh=args.mesh,
        anatomy=anatomy,
        beats=args.beats,
        quick=args.quick,
        resolution=args.resolution,
        geometry=args.geometry,
        convergence=args.convergence,
        convergence_beats=args.convergence_beats,
        unloading_check=args.unloading_check,
        time_limit_min=args.time_limit,
        convergence_time_limit_min=args.convergence_time_limit,
        unload=args.unload,  # None: the mesh's default (jafari2019.unload_of)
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
        steady_state_ml=args.steady_state_ml,
        steady_state_pct=args.steady_state_pct,
        progress=not args.quiet,
    )
    if args.calibrate is not None:
        return _calibrate(args, opts)
    if args.envelope:
        return _envelope(args, opts)
    from ..interrupt import EXIT_INTERRUPTED, StopOnInterrupt

    # Ctrl-C: both cases stop after their current time step; the tables use the beats both
    # completed (as with --time-limit) and the command exits 130
    with StopOnInterrupt("stopping the cases after their current step (Ctrl-C again: at once)") as stop:
        try:
            prov = reproduce(dataclasses.replace(opts, interrupt=stop))
        except RuntimeError as exc:
            if stop.requested():
                print(f"interrupted: {exc}", file=sys.stderr)
                return EXIT_INTERRUPTED
            raise UserError(str(exc)) from None
    code = EXIT_INTERRUPTED if stop.requested() else 0
    h = headline(prov)
    if args.json:
        print(json.dumps({"headline": h, "wall_s": prov["wall_s"], "peak_rss_mb": prov["peak_rss_mb"]}))
        return code
    print((Path(args.out) / "table3.md").read_text())
    for extra in ("validation.md", "convergence.md", "unloading.md", "timings.md"):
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
    return code


def _calibrate(args: argparse.Namespace, opts) -> int:
    """``--calibrate paper``: FE runs and 0D calibrations in rounds (reproduction.calibrate)."""
    from ..reproduction.calibrate_runs import calibrate_reproduction

    try:
        summary = calibrate_reproduction(
            opts,
            args.calibrate,
            args.calibrate_rounds,
            fit=args.calibrate_fit,
            stressed_volume=args.calibrate_stressed_volume,
            start=args.calibrate_start,
        )
    except RuntimeError as exc:
        raise UserError(str(exc)) from None
    last = summary["stages"][-1]
    if args.json:
        print(json.dumps({"calibration": last, "rounds": len(summary["stages"]) - 1}, default=float))
        return 0
    print((Path(args.out) / "calibration.md").read_text())
    validation = Path(last["run"]) / "validation.md"
    if validation.exists():
        print(validation.read_text())
    print(f"outputs in {args.out} (calibration.md|json; each FE run in its own folder)")
    return 0


def _calibrate_start(text: str) -> dict:
    """``--calibrate-start``: a point ``{"circulation": R1 overrides, "heart_scale": λ}`` (JSON, or
    ``@FILE``), or a previous calibration's folder (its last proposal, else its last FE run's point)."""
    path = Path(text[1:] if text.startswith("@") else text)
    if path.is_dir():
        from ..reproduction.calibrate_runs import start_of

        try:
            return start_of(path)
        except (OSError, ValueError, KeyError, IndexError) as exc:
            raise UserError(f"--calibrate-start {path}: no calibration.json with a stage ({exc})") from None
    try:
        point = json.loads(path.read_text() if text.startswith("@") else text)
    except OSError as exc:
        raise UserError(f"--calibrate-start: cannot read {path}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise UserError(f"--calibrate-start is neither a folder nor JSON: {exc}") from None
    if not isinstance(point, dict) or not isinstance(point.get("circulation"), dict):
        raise UserError('--calibrate-start must be {"circulation": {...R1 overrides}, "heart_scale": 1.1}')
    scale = point.get("heart_scale", 1.0)
    if not isinstance(scale, (int, float)) or not 0.2 <= scale <= 5.0:
        raise UserError(f"--calibrate-start: heart_scale must be a number in [0.2, 5], got {scale!r}")
    from shared.documents.errors import DocumentError

    from ..circulation.parameters import R1Parameters

    try:
        R1Parameters.from_dict(point["circulation"], path="--calibrate-start.circulation")
    except DocumentError as exc:
        raise UserError(str(exc)) from None
    return {"circulation": point["circulation"], "heart_scale": float(scale)}


def _envelope(args: argparse.Namespace, opts) -> int:
    """``--envelope``: the 0D sweep with the healthy row held, on Dask (reproduction.envelope)."""
    from ..reproduction.envelope import envelope_reproduction

    source = None if args.envelope_from is None else Path(args.envelope_from)
    try:
        res = envelope_reproduction(
            opts,
            source,
            args.scheduler,
            args.envelope_workers,
            grid=args.envelope_grid,
            corners=args.envelope_corners,
            quick=args.quick,
        )
    except (RuntimeError, OSError) as exc:
        raise UserError(str(exc)) from None
    if args.json:
        print(
            json.dumps(
                {"points": len(res["outcomes"]), "corners": len(res["corners"]), "wall_s": res["wall_s"]}
            )
        )
        return 0
    print(res["text"])
    print(f"outputs in {args.out} (envelope.csv, envelope.md, envelope.png)")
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
        "--anatomy",
        choices=["idealised", "human"],
        default=None,
        help="human (the four-chamber mesh's default: the template fitted to scaffoldmaker's Human 1 "
        "heart, 226 elements, docs/human-four-chamber.md; --geometry unloaded, the default, scales it "
        "to a 49.8 mL LV cavity, ed keeps its stored ED size; it stops on the strict steady state, "
        "--steady-state-pct 1, unless given) or idealised (the parametric template: the "
        "biventricular mesh's default, and the four-chamber run of docs/records/jafari2019.md's "
        "Table 3; its --resolution and --convergence)",
    )
    p.add_argument(
        "--resolution",
        choices=["draft", "coarse", "refined"],
        default="coarse",
        help="idealised template resolution (coarse: biventricular k=4 rows=4, 108 elements; refined "
        "k=5 rows=5, 165 elements; draft (biventricular only) k=3 rows=3, 63 elements; four-chamber "
        "k=4 rows 5/4, 230 elements); the human templates have one, coarse",
    )
    p.add_argument(
        "--geometry",
        choices=["unloaded", "ed"],
        default=None,
        help="template size: 'unloaded' (zero-pressure; idealised LV 50.1 / RV 46.7 mL biventricular, "
        "LV 49.8 / RV 46.3 / LA 31.0 / RA 25.0 mL four-chamber; human: scaled to LV 49.8 mL; "
        "default) or 'ed' (the template's own ED size, the default with --unload)",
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
        "--unloading-check",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="Klotz / fixed-point unloading of the healthy ED state beside the cases (unloading.md); "
        "default on, but off on the human four-chamber heart (its fixed point misses the "
        "tolerance there and takes longer than the cases: docs/human-four-chamber.md)",
    )
    p.add_argument("--beats", type=int, default=7, help="beats to run (default 7; stops at a steady state)")
    p.add_argument("--quick", action="store_true", help="one beat on the coarse mesh (a test-sized run)")
    p.add_argument(
        "--unload",
        choices=["none", "klotz", "fixed-point"],
        default=None,
        help="take the template's ED size as the end-diastolic shape and unload it to a zero-pressure "
        "reference first (physiology.md 4; fixed-point unloads FE atria too, at their ventricle's "
        "EDP); default none (on the human four-chamber heart Klotz's deflation converges, but the "
        "beat's passive inflation from it had not in 16 min; docs/human-four-chamber.md)",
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
    p.add_argument(
        "--calibrate",
        choices=["paper"],
        default=None,
        help="fit R_sys, C_sa, R_pul and the heart's size (--calibrate-fit) so that the healthy FE heart's "
        "beat matches the paper's Table 3 healthy row (0D fits on FE-fitted surrogates, Broyden space "
        "mapping, FE runs confirming until within 1 %%), then predict the infarct row (calibration.md)",
    )
    p.add_argument(
        "--calibrate-rounds",
        type=int,
        default=4,
        help="at most this many calibrate-and-confirm FE runs after the first; they stop once the FE row "
        "is within 1 %% (default 4: the draft heart needed 4, docs/reproduction-metrics.md §2d)",
    )
    p.add_argument(
        "--calibrate-fit",
        choices=["size", "circulation"],
        default="size",
        help="what --calibrate fits: 'size' (default) R_sys, C_sa, R_pul and the heart's linear scale, "
        "the stressed volume held; 'circulation' R_sys, C_sa, the stressed volume and R_pul "
        "(docs/reproduction-metrics.md §2d)",
    )
    p.add_argument(
        "--calibrate-stressed-volume",
        type=float,
        default=None,
        help="the stressed blood volume (mL) the size fit holds (default calibrate.STRESSED_VOLUME_ML, "
        "1600: normal filling pressures on the draft heart, docs/reproduction-metrics.md §2d)",
    )
    p.add_argument(
        "--calibrate-start",
        default=None,
        help='the first FE run\'s point instead of --circulation at scale 1: JSON {"circulation": {...}, '
        '"heart_scale": 1.1}, @FILE, or a previous calibration folder (its last proposal), e.g. to '
        "confirm a calibration on a strict steady state (--steady-state-pct)",
    )
    p.add_argument(
        "--steady-state-ml",
        type=float,
        default=None,
        help="stop each FE case once every FE chamber's EDV changed by less than this (mL) over a beat "
        "(beat.steady_state_ml; default the beat protocol's 1 mL)",
    )
    p.add_argument(
        "--steady-state-pct",
        type=float,
        default=None,
        help="a strict steady state: also every FE chamber's stroke work and peak pressure within this "
        "(%%) of the previous beat's (beat.steady_state_pct; default 1 on the human four-chamber "
        "heart, none (the EDV rule alone) on the idealised ones; with --calibrate the FE row counts "
        "only on a beat this periodic)",
    )
    p.add_argument(
        "--envelope",
        action="store_true",
        help="sweep C_sv, C_pv, the LV strength and the infarct law on the FE heart's 0D surrogates with the "
        "healthy row held by calibration at every point (envelope.csv|md|png; Dask)",
    )
    p.add_argument(
        "--envelope-from",
        default=None,
        help="a previous reproduction's output folder whose FE cases give the surrogates (default: run the "
        "reproduction first)",
    )
    p.add_argument(
        "--envelope-grid",
        default=None,
        help='JSON: envelope axes replaced (c_sv, c_pv, lv_scale: lists) and "laws" kept (names of '
        'reproduction.envelope.LAWS and "FE"), e.g. \'{"lv_scale": [1, 0.5], "laws": ["Emax x0.75", "FE"]}\'',
    )
    p.add_argument(
        "--envelope-corners",
        type=int,
        default=4,
        help="FE corner runs (healthy + infarct) of the envelope at its venous-compliance extremes "
        "(default 4; 0 for none; --quick: none and a 4-point grid)",
    )
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (default: a LocalCluster)")
    p.add_argument(
        "--envelope-workers", type=int, default=2, help="LocalCluster worker processes (default 2)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object (headline, wall, memory)")
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress (a bar per case on a terminal, a line per beat in logs)",
    )
    p.set_defaults(func=run)
