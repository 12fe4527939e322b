"""The human templates in the reproduction: which anatomy a run takes, its reference, its stop rule.

The human templates (:mod:`shared.templates.anatomical`, docs/anatomy.md) have one stored
resolution each (biventricular 152 elements, four-chamber 226), fitted at end-diastolic size
(LV 145.5 and 141.2 mL). "unloaded" scales one uniformly about the base plane until its LV
cavity holds the idealised unloaded template's 49.8 mL (the shape kept, so the two differ in
shape alone; an ED shape scaled down keeps the ED wall-to-cavity ratio, thinner than a true
zero-pressure state's); "ed" is the stored size, and ``--unload`` takes it as the end-diastolic
shape and unloads it (:func:`solver_service.unloading.unload.unload_for_reproduction`).
The figures behind each default: docs/human-four-chamber.md.
"""

from __future__ import annotations

from typing import Any

from shared.documents.errors import DocumentError
from shared.documents.mesh_document import MeshDocument

ANATOMIES = ("idealised", "human")
# The anatomy a run takes when none is given, per mesh. The paper's heart (four-chamber) is the
# human one: it beats and reaches a periodic state under the defaults below (docs/human-four-
# chamber.md, "The default"). The biventricular mesh keeps the idealised template: its human
# variant has been run for one beat only (tests/anatomy/test_human_beat.py), never to a periodic
# state, and the fast tests and calibrations run on the idealised biventricular heart.
DEFAULT_ANATOMY = {"four-chamber": "human", "biventricular": "idealised"}
HUMAN_UNLOADED_LV_ML = 49.8
HUMAN_RESOLUTIONS = ("coarse",)
# The unloading a run on the human four-chamber heart takes when neither geometry nor unload nor
# reference is given (jafari2019.unload_of). None, so "unloaded" (the scaled fit), as on the
# human biventricular heart. "klotz" or "fixed-point" here makes the unloaded stored shape the
# default. Not yet: Klotz's deflation converges (LV 77.1 / RV 63.1 mL, 3 min), but the beat's
# passive inflation from it had not converged after 16 min and 334 factorisations (the scaled
# fit's: 38 s); the fixed point was undecided after 7 min (docs/human-four-chamber.md,
# "Unloading the stored shape").
HUMAN_FOUR_CHAMBER_UNLOAD: str | None = None
# The stop rule of a run on the human four-chamber heart when ``steady_state_pct`` is not given
# (:func:`steady_state_pct_of`): the strict steady state, every FE chamber's stroke work and
# peak pressure also within 1 % of the beat before (beside the EDV within 1 mL). With the EDV
# rule alone the run stops after beat 2, 27.6 % from periodic (the EDVs settle while the LV work
# still falls 25 %); with 1 % it stops at beats 6 (healthy) and 7 (infarct), periodic to 0.2 %
# (docs/human-four-chamber.md, "The full run"). The idealised hearts keep the EDV rule: their
# recorded Table 3 (docs/records/jafari2019.md) is periodic under it (changes <= 0.7 % at beat 4).
HUMAN_FOUR_CHAMBER_STEADY_STATE_PCT = 1.0
# Whether a run on the human four-chamber heart unloads its healthy ED state beside the cases
# when ``unloading_check`` is not given (:func:`unloading_check_of`). Off: there the check's fixed
# point does not reach its tolerance (error 5.3e-4 after its 10 iterations, tolerance 1e-4) and
# it takes longer than the two cases together (864 s beside a full run's 958 s at load 4-8; a
# quick run 246 against 122 CPU-s), on a reference that is the ED fit scaled, not an unloaded
# state (docs/human-four-chamber.md, "The default"). ``--unloading-check`` runs it.
HUMAN_FOUR_CHAMBER_UNLOADING_CHECK = False


def anatomy_of(mesh: str, anatomy: str | None) -> str:
    """``anatomy``, else the mesh's :data:`DEFAULT_ANATOMY` (an unknown mesh: "idealised", for
    :func:`check_anatomy` to refuse by its name)."""
    if anatomy is not None:
        return anatomy
    return DEFAULT_ANATOMY.get(mesh, "idealised")


def steady_state_pct_of(opts: Any) -> float | None:
    """The strict steady state (%) a run stops on: ``opts.steady_state_pct``; else, on the human
    four-chamber heart, :data:`HUMAN_FOUR_CHAMBER_STEADY_STATE_PCT`; else None (the beat
    protocol's EDV rule alone). ``opts``: a :class:`~.jafari2019.Options`."""
    if opts.steady_state_pct is not None:
        return float(opts.steady_state_pct)
    if opts.anatomy == "human" and opts.mesh == "four-chamber":
        return HUMAN_FOUR_CHAMBER_STEADY_STATE_PCT
    return None


def unloading_check_of(opts: Any) -> bool:
    """Whether the run unloads its healthy ED state beside the cases: ``opts.unloading_check``;
    else, on the human four-chamber heart, :data:`HUMAN_FOUR_CHAMBER_UNLOADING_CHECK`; else True.
    ``opts``: a :class:`~.jafari2019.Options`."""
    if opts.unloading_check is not None:
        return bool(opts.unloading_check)
    if opts.anatomy == "human" and opts.mesh == "four-chamber":
        return HUMAN_FOUR_CHAMBER_UNLOADING_CHECK
    return True


def check_anatomy(name: str, anatomy: str, resolution: str = "coarse") -> None:
    """DocumentError unless ``anatomy`` exists for the mesh ``name`` at ``resolution``."""
    if anatomy not in ANATOMIES:
        raise DocumentError("anatomy", f"must be one of {list(ANATOMIES)}, got {anatomy!r}")
    if name not in DEFAULT_ANATOMY:  # the reproduction's meshes
        raise DocumentError("mesh", f"must be 'biventricular' or 'four-chamber', got {name!r}")
    if anatomy == "human" and resolution not in HUMAN_RESOLUTIONS:
        raise DocumentError(
            "resolution",
            f"the human {name} template has one resolution, {HUMAN_RESOLUTIONS[0]!r} (the fit's), "
            f"got {resolution!r} (the idealised template's resolutions: anatomy 'idealised')",
        )


def human_heart(geometry: str = "unloaded", name: str = "biventricular") -> MeshDocument:
    """The human ``name`` template at ``geometry`` ("unloaded" or "ed"; see the module's words)."""
    from shared.templates.anatomical import anatomical

    from ..unloading.unload import cavity_volumes_ml

    if geometry not in ("unloaded", "ed"):
        raise DocumentError("geometry", f"must be one of ['ed', 'unloaded'], got {geometry!r}")
    mesh = anatomical(name, "human")
    if geometry == "ed":
        return mesh
    scale = (HUMAN_UNLOADED_LV_ML / cavity_volumes_ml(mesh)["lv"]) ** (1.0 / 3.0)
    return anatomical(name, "human", scale=scale)


__all__ = [
    "ANATOMIES",
    "DEFAULT_ANATOMY",
    "HUMAN_FOUR_CHAMBER_STEADY_STATE_PCT",
    "HUMAN_FOUR_CHAMBER_UNLOAD",
    "HUMAN_RESOLUTIONS",
    "HUMAN_UNLOADED_LV_ML",
    "anatomy_of",
    "check_anatomy",
    "human_heart",
    "steady_state_pct_of",
]
