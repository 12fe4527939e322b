"""What playback needs from a solution document: the states to key and the pressure–volume series.

The reference configuration is state 0 (zero pressure, reference cavity volume), then one state
per converged load step. Volumes are reported in mL (1 mL = 1000 mm³), pressures in kPa. No bpy.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .shared.documents.errors import DocumentError
from .shared.documents.mesh_document import MeshDocument
from .shared.documents.solution_document import SolutionDocument


@dataclass(frozen=True)
class PlaybackSeries:
    """States (S+1, P, 3) in mm, and per state the cavity volume (mL) and pressure (kPa)."""

    states: NDArray[np.float64]
    volumes_ml: NDArray[np.float64]
    pressures_kpa: NDArray[np.float64]
    cavity: str


def playback_series(
    mesh: MeshDocument, solution: dict[str, Any] | SolutionDocument, cavity: str | None = None
) -> PlaybackSeries:
    """Check that ``solution`` belongs to ``mesh`` and assemble its playback series."""
    sol = solution if isinstance(solution, SolutionDocument) else SolutionDocument.from_dict(solution)
    if sol.mesh_digest != mesh.digest():
        raise DocumentError("mesh_digest", "the solution was computed on another mesh than this object's")
    if sol.parameters.shape[1:] != mesh.parameters.shape:
        raise DocumentError(
            "parameters",
            f"state shape {sol.parameters.shape[1:]} does not match the mesh "
            f"parameters {mesh.parameters.shape}",
        )
    states = np.concatenate([mesh.parameters[None], sol.parameters])
    name = cavity or next(iter(sol.cavity_volumes), None)
    if name is None or name not in mesh.cavities:
        zeros = np.zeros(states.shape[0])
        return PlaybackSeries(states, zeros, zeros, "")
    v0 = sol.reference_cavity_volumes.get(name, np.nan)
    volumes = np.concatenate([[v0], sol.cavity_volumes[name]]) / 1000.0
    face_set = mesh.cavities[name]
    loads = sol.loads.get(face_set)
    pressures = np.concatenate([[0.0], loads]) if loads is not None else np.zeros(states.shape[0])
    return PlaybackSeries(states, volumes, pressures, name)


@dataclass(frozen=True)
class BeatSeries:
    """One beat of a ``protocol: beat`` solution, ready to play.

    Attributes
    ----------
    states : (S, P, 3) mm
        The sampled playback states of the beat (its first state at ``times[0]``).
    times : (S,) s
        Time of each state since the start of the run.
    beat : int
        Which beat (0-based).
    t_start, t_end : float
        The beat's time span (s).
    loops : {chamber: (t (n,), V mL (n,), p kPa (n,))}
        Every accepted time step of the beat, for the PV loops and the frame marker.
    metrics : {chamber: {edv, esv, ef, peak_pressure, work_kpa_ml, ...}}
        The solver's per-beat metrics of this beat.
    gauss : {name: (S, E, gauss_order³)} kPa
        The solution's Gauss-point fields (``active_tension``, ``fibre_stress``) at the beat's
        states; empty for a solution without them.
    complete : bool
        False for the unfinished beat of a stopped run (cancelled, failed or out of time): its
        states run from the beat's start to the last converged state, and it has no metrics
        (the solver computes them at the end of a beat).
    """

    states: NDArray[np.float64]
    times: NDArray[np.float64]
    beat: int
    t_start: float
    t_end: float
    loops: dict[str, tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]]
    metrics: dict[str, dict[str, float]]
    gauss: dict[str, NDArray[np.float64]] = dataclasses.field(default_factory=dict)
    gauss_order: int = 0
    complete: bool = True

    def at(self, chamber: str, t: float) -> tuple[float, float]:
        """(V mL, p kPa) of a chamber at time ``t`` (linear between time steps)."""
        tt, v, p = self.loops[chamber]
        return float(np.interp(t, tt, v)), float(np.interp(t, tt, p))


def is_beat(solution: dict[str, Any] | SolutionDocument) -> bool:
    sol = solution if isinstance(solution, SolutionDocument) else SolutionDocument.from_dict(solution)
    return sol.beat is not None


def beat_series(
    mesh: MeshDocument, solution: dict[str, Any] | SolutionDocument, beat: int = -1
) -> BeatSeries:
    """The states, loops and metrics of one beat (default the last) of a beat solution."""
    sol = solution if isinstance(solution, SolutionDocument) else SolutionDocument.from_dict(solution)
    if sol.beat is None or sol.time is None or sol.time.size == 0:
        raise DocumentError("beat", "not a heartbeat solution (no beat block or state times)")
    if sol.mesh_digest != mesh.digest():
        raise DocumentError("mesh_digest", "the solution was computed on another mesh than this object's")
    beats = sol.beat.get("beats", [])
    info = _unfinished_beat(sol, beats) if not beats or beat == len(beats) else None
    if info is None:
        index = beat if beat >= 0 else len(beats) + beat
        if not 0 <= index < len(beats):
            raise DocumentError("beat", f"beat {beat} out of range: the run has {len(beats)} beats")
        info = beats[index]
    else:
        index = len(beats)
    t0, t1 = float(info["t_start"]), float(info["t_end"])
    # states sampled within the beat, and the one at its end (the loop closes on it)
    eps = 1e-9
    sel = np.flatnonzero((sol.time >= t0 - eps) & (sol.time <= t1 + eps))
    if sel.size < 2:
        raise DocumentError("time", f"beat {index} holds {sel.size} sampled states; sample more often")
    t = np.asarray(sol.series.get("t", []), dtype=float)
    in_beat = (t >= t0 - eps) & (t <= t1 + eps)
    loops = {}
    for chamber in sol.beat.get("chambers", {}):
        v = sol.series.get(f"{chamber}.v_ml")
        p = sol.series.get(f"{chamber}.p_kpa")
        if v is not None and p is not None and in_beat.any():
            loops[chamber] = (t[in_beat], np.asarray(v)[in_beat], np.asarray(p)[in_beat])
    return BeatSeries(
        states=sol.parameters[sel],
        times=sol.time[sel],
        beat=index,
        t_start=t0,
        t_end=t1,
        loops=loops,
        metrics={k: dict(v) for k, v in info.get("chambers", {}).items()},
        gauss={name: arr[sel] for name, arr in sol.gauss_fields.items()},
        gauss_order=sol.gauss_order,
        complete=index < len(beats),
    )


def _unfinished_beat(sol: SolutionDocument, beats: list[dict[str, Any]]) -> dict[str, float] | None:
    """The span of the beat a stopped run was in: from the end of its last finished beat (or its
    first state) to its last converged state; None when nothing converged after that beat."""
    t_start = float(beats[-1]["t_end"]) if beats else float(sol.time[0])
    t_last = float(sol.time[-1])
    if t_last <= t_start + 1e-9:
        if not beats:
            raise DocumentError(
                "beat.beats", f"the run stopped before a state was sampled after t = {t_start:g} s"
            )
        return None
    return {"t_start": t_start, "t_end": t_last}
