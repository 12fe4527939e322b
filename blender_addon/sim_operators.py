"""Operators that talk to the solver service and play results back.

``heart.simulate`` has two paths: ``invoke`` (the UI) submits on a worker thread
(:class:`.service_client.JobFollower`) and follows the job from a modal timer, so Blender stays
responsive, shows progress and can cancel (Esc, or the Cancel button); ``execute`` (scripts,
``--background``) submits and waits (``wait=False``: submits and returns; ``heart.load_job``
loads later). Both finish in :func:`apply_solution`: shape keys on the preview and a PV image
(``../shared/docs/ecosystem.md`` §(c) "Don't block the UI").

Work is never lost (issue 22): a cancelled or failed job's converged part loads like a result
(a beat: the unfinished beat, marked stopped); a service that stops answering is asked again
(``reconnecting``) and a job it re-queued after a restart shows as ``resuming``; Simulate on an
object whose job (:data:`JOB_PROP`) is still queued or running follows that job.
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from . import (
    beat_playback,
    display,
    document_blob,
    playback,
    preferences,
    pv_image,
    request_builder,
    scene_setup,
)
from .operators import mesh_document_of, settings
from .service_client import (
    FINAL_STATES,
    JobFollower,
    ServiceClient,
    ServiceError,
    final_message,
    progress_fraction,
    progress_text,
    shown_state,
)
from .shared.documents import document_files
from .shared.documents.errors import DocumentError
from .shared.physiology.defaults import HEART_RATE, cycle_length_s
from .solution_series import is_beat, playback_series

SOLUTION_PROP = "hermite_solution"


def client_from_preferences(context: bpy.types.Context) -> ServiceClient:
    prefs = preferences.get(context)
    return ServiceClient(
        prefs.service_url,
        token=prefs.token,
        timeout_s=prefs.timeout_s,
        online_access=bool(bpy.app.online_access),
    )


def request_for(context: bpy.types.Context, obj: bpy.types.Object) -> dict:
    s = settings(context)
    if s.protocol == "heartbeat":
        return request_builder.heartbeat(mesh_document_of(obj), request_builder.choices_from_settings(s))
    return request_builder.passive_inflation(
        mesh_document_of(obj), s.pressure_kpa, s.steps, fixed_face_set=s.fixed_face_set
    )


def _solved_document(context, doc, solution: dict):
    """The document the solution was computed on: the object's, or it with the beat's fibres."""
    digest = solution.get("mesh_digest") if isinstance(solution, dict) else None
    if digest is None or digest == doc.digest():
        return doc
    s = settings(context)
    fibred = request_builder.with_beat_fibres(doc, s.helix_endo, s.helix_epi)
    return fibred if fibred.digest() == digest else doc


def _stage(context, obj, doc) -> bpy.types.Object:
    """The preview that plays ``obj``'s result (made if needed), dressed, framed, the cage hidden."""
    if obj.get("hermite_kind") == "preview":
        preview = obj
        cage = bpy.data.objects.get(obj.get("hermite_source", ""))
    else:
        preview = display.preview_object(
            doc, f"{obj.name}.preview", settings(context).resolution, source=obj.name
        )
        cage = obj
    scene_setup.dress_preview(preview)
    if context.scene.camera is None:
        scene_setup.frame_heart(context.scene, [preview])
    scene_setup.hide_cage_for_playback(cage)
    return preview


def apply_solution(context: bpy.types.Context, obj: bpy.types.Object, solution: dict) -> bpy.types.Object:
    """Play a result on ``obj``'s preview: a beat (one beat, fields, PV loops; :mod:`.beat_playback`)
    or load steps (reference + one shape key per step, the PV image); the solution is kept."""
    s = settings(context)
    doc = mesh_document_of(obj)
    if is_beat(solution):
        preview = _stage(context, obj, doc)
        solved = _solved_document(context, doc, solution)
        beat_playback.load_beat(
            context, preview, solved, solution, s.playback_beat, s.playback_speed, s.field
        )
    else:
        series = playback_series(doc, solution)
        preview = _stage(context, obj, doc)
        playback.load_states(preview, list(series.states), frame_start=1, frame_step=s.frame_step)
        if series.cavity:
            rgba = pv_image.rasterise(series.volumes_ml, series.pressures_kpa / pv_image.KPA_PER_MMHG)
            playback.pv_image(pv_image_name(preview), rgba).preview_ensure()
    preview[SOLUTION_PROP] = document_blob.encode(solution)
    context.scene.frame_set(context.scene.frame_start)
    return preview


def pv_image_name(preview: bpy.types.Object) -> str:
    """Name of the pressure-volume image made for a preview object."""
    return f"PV {preview.name}"


def _total_time(request: dict) -> float | None:
    """Simulated time of a beat request (beats × cycle, s), for its progress fraction."""
    beat = request.get("beat")
    if not beat:
        return None
    cycle = beat.get("cycle_length_s") or cycle_length_s(beat.get("heart_rate_bpm", HEART_RATE.default_bpm))
    return float(beat.get("beats", 1)) * float(cycle)


def _heart(context) -> bool:
    obj = context.active_object
    return obj is not None and "hermite_kind" in obj


JOB_PROP = "hermite_job"
"""Custom property of the simulated object: the id of its last submitted job (Simulate follows
that job again while it is queued or running, instead of submitting another)."""

FOLLOWED_STATES = ("submitting", "queued", "running", "resuming", "reconnecting")
RECONNECT_S = 300.0  # how long a silent service (a restart) is asked again before giving up


def running_job(client: ServiceClient, obj: bpy.types.Object) -> str:
    """The id of ``obj``'s last job if the service still has it queued or running, else ""."""
    job = str(obj.get(JOB_PROP, ""))
    if not job:
        return ""
    try:
        state = client.status(job).get("state")
    except ServiceError as exc:
        if exc.status != 404:  # 404: the service no longer has it (deleted): submit again
            raise
        return ""
    return job if state in ("queued", "running") else ""


def submit_or_reattach(client: ServiceClient, obj: bpy.types.Object, request: dict) -> tuple[str, bool]:
    """(job id, reattached): ``obj``'s job if the service still runs it, else a new job."""
    job = running_job(client, obj)
    if job:
        return job, True
    job = client.submit(request)
    obj[JOB_PROP] = job
    return job, False


def conclude(operator, context, obj: bpy.types.Object, kind: str, payload) -> set[str]:
    """Finish a followed job from its :func:`.service_client.final_message`: load a result, or the
    converged part of a stopped job (reported as a warning), or fail with the reason."""
    s = settings(context)
    if kind == "error":
        s.job_message = payload
        operator.report({"ERROR"}, payload)
        if s.job_state in FOLLOWED_STATES:
            s.job_state = "failed"
        return {"CANCELLED"}
    solution, text = (payload, "") if kind == "result" else payload
    try:
        apply_solution(context, obj, solution)
    except (DocumentError, ValueError) as exc:
        s.job_message = f"{text + '; ' if text else ''}cannot load it: {exc}"
        operator.report({"ERROR"}, s.job_message)
        return {"CANCELLED"}
    if kind == "partial":
        s.job_message = f"{text}; loaded its converged part"
        operator.report({"WARNING"}, s.job_message)
    else:
        s.job_message = "loaded"
    return {"FINISHED"}


class HEART_OT_simulate(bpy.types.Operator):
    """Send the mesh and the simulation request to the solver service and play the result back
    (or follow the object's job again while the service still runs it)"""

    bl_idname = "heart.simulate"
    bl_label = "Simulate"
    # UNDO: loading the result adds shape keys, an image and hides the cage (one undo step)
    bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012 (Blender reads a class-level set)

    wait: BoolProperty(  # type: ignore[valid-type]
        name="Wait",
        default=True,
        options={"SKIP_SAVE", "HIDDEN"},
        description="Scripts: off submits (or reattaches) and returns; heart.load_job loads it later",
    )

    _follower: JobFollower | None = None
    _timer = None

    @classmethod
    def poll(cls, context):
        return _heart(context)

    def _fail(self, context, message: str):
        s = settings(context)
        s.job_state, s.job_message = "failed", message
        self.report({"ERROR"}, message)
        return {"CANCELLED"}

    def execute(self, context):
        s = settings(context)
        obj = context.active_object
        try:
            client = client_from_preferences(context)
            request = request_for(context, obj)
            total = _total_time(request)
            job, again = submit_or_reattach(client, obj, request)
            s.job_id, s.job_state = job, "queued"
            s.job_message = "following the job already running" if again else ""
            if not self.wait:
                return {"FINISHED"}

            def note(st: dict) -> None:
                s.job_state, s.job_progress = shown_state(st), progress_fraction(st, total)
                s.job_message = progress_text(st)

            job_timeout = 60.0 * preferences.get(context).job_timeout_min
            status = client.wait(job, on_status=note, timeout_s=job_timeout, reconnect_s=RECONNECT_S)
            s.job_state, s.job_progress = status["state"], 1.0
            kind, payload = final_message(client, job, status)
        except (ServiceError, DocumentError) as exc:
            return self._fail(context, str(exc))
        return conclude(self, context, obj, kind, payload)

    def invoke(self, context, event):
        if context.window is None:  # --background: no event loop for a modal timer
            return self.execute(context)
        s = settings(context)
        obj = context.active_object
        try:
            client = client_from_preferences(context)
            request = request_for(context, obj)
            job = running_job(client, obj)
        except (ServiceError, DocumentError) as exc:
            return self._fail(context, str(exc))
        again = bool(job)
        self._source = obj.name
        self._total = _total_time(request)
        self._follower = JobFollower(client, None if again else request, reconnect_s=RECONNECT_S)
        if again:
            self._follower.job_id = job
        self._follower.start()
        s.job_state, s.job_progress, s.job_cancel = "submitting", 0.0, False
        s.job_message = "following the job already running" if again else ""
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.progress_begin(0.0, 1.0)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        s = settings(context)
        if event.type == "ESC" or s.job_cancel:
            self._follower.cancel()
            s.job_cancel = False
            s.job_message = "cancel requested"
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        source = bpy.data.objects.get(self._source)
        if source is not None and self._follower.job_id and not source.get(JOB_PROP) == self._follower.job_id:
            source[JOB_PROP] = self._follower.job_id
        while not self._follower.messages.empty():
            kind, payload = self._follower.messages.get()
            if kind == "status":
                s.job_id, s.job_state = payload.get("id", s.job_id), shown_state(payload)
                s.job_progress = progress_fraction(payload, self._total)
                s.job_message = progress_text(payload)
                context.window_manager.progress_update(s.job_progress)
                continue
            self._finish(context)
            if source is None:
                return self._fail(context, f"the object {self._source!r} is gone; load the job with Load Job")
            return conclude(self, context, source, kind, payload)
        return {"PASS_THROUGH"}

    def _finish(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()

    def cancel(self, context):
        if self._follower is not None:
            self._follower.cancel()
        self._finish(context)


class HEART_OT_load_job(bpy.types.Operator):
    """Load the result of the active object's last job (or the given one): a finished job's
    result, or the converged part of a cancelled or failed one"""

    bl_idname = "heart.load_job"
    bl_label = "Load Job Result"
    bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012 (Blender reads a class-level set)

    job_id: StringProperty(name="Job", default="", description="default: the active object's last job")  # type: ignore[valid-type]

    @classmethod
    def poll(cls, context):
        return _heart(context)

    def execute(self, context):
        s = settings(context)
        obj = context.active_object
        job = self.job_id or str(obj.get(JOB_PROP, "")) or s.job_id
        if not job:
            self.report({"ERROR"}, "no job to load: Simulate first")
            return {"CANCELLED"}
        try:
            client = client_from_preferences(context)
            status = client.status(job)
            if status.get("state") not in FINAL_STATES:
                self.report({"ERROR"}, f"job {job[:12]} is {shown_state(status)}: wait for it or cancel it")
                return {"CANCELLED"}
            kind, payload = final_message(client, job, status)
        except ServiceError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        s.job_id, s.job_state, s.job_progress = job, status["state"], 1.0
        return conclude(self, context, obj, kind, payload)


class HEART_OT_cancel_simulation(bpy.types.Operator):
    """Ask the service to stop the running simulation (its converged part is kept and loaded)"""

    bl_idname = "heart.cancel_simulation"
    bl_label = "Cancel Simulation"

    @classmethod
    def poll(cls, context):
        return settings(context).job_state in FOLLOWED_STATES

    def execute(self, context):
        settings(context).job_cancel = True
        return {"FINISHED"}


class HEART_OT_load_result(bpy.types.Operator, ImportHelper):
    """Load a solution document (.json/.npz) as shape keys on the active mesh's preview"""

    bl_idname = "heart.load_result"
    bl_label = "Load Solution"
    bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012 (Blender reads a class-level set)
    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json;*.npz", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return _heart(context)

    def execute(self, context):
        try:
            apply_solution(context, context.active_object, document_files.load(self.filepath))
        except (DocumentError, OSError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return {"FINISHED"}


class HEART_OT_fibre_overlay(bpy.types.Operator):
    """Show or hide the fibre directions on the preview surface (short lines along the fibres)"""

    bl_idname = "heart.fibre_overlay"
    bl_label = "Toggle Fibre Directions"
    bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012 (Blender reads a class-level set)

    @classmethod
    def poll(cls, context):
        return _heart(context)

    def execute(self, context):
        obj = context.active_object
        preview = obj if obj.get("hermite_kind") == "preview" else bpy.data.objects.get(f"{obj.name}.preview")
        if preview is None:
            self.report({"ERROR"}, "derive (or simulate) first: there is no preview surface")
            return {"CANCELLED"}
        s = settings(context)
        doc = request_builder.with_beat_fibres(display.preview_document(preview), s.helix_endo, s.helix_epi)
        try:
            made = beat_playback.fibre_overlay(preview, doc)
        except DocumentError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, "fibre directions shown" if made is not None else "fibre directions hidden")
        return {"FINISHED"}


CLASSES = (
    HEART_OT_simulate,
    HEART_OT_load_job,
    HEART_OT_cancel_simulation,
    HEART_OT_load_result,
    HEART_OT_fibre_overlay,
)
