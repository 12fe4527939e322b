"""Modelling operators: update hexes after Blender edits, walls from surfaces, fit, regularise, quality.

Where Blender users expect them: Edit Mode › Mesh menu › Hermite Heart (and the sidebar's Heart ›
Modelling panel). Every operator is undoable (``UNDO``), reports one line, and runs headless, so
``tools/headless.py`` and the tests drive the same code. The numerics are in
``shared/modelling`` (:mod:`.modelling` is the bpy edge).
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty

from . import index_overlay, mesh_bridge, modelling
from .operators import _activate, _heart_object, object_mode
from .shared.documents.errors import DocumentError

_UNDO = {"REGISTER", "UNDO"}


def _control_object(context) -> bpy.types.Object | None:
    obj = _heart_object(context)
    return obj if obj is not None and obj.get(mesh_bridge.KIND_PROP) == "control" else None


class HEART_OT_update_hexes(bpy.types.Operator):
    """Find the hexahedra again after editing the cage with Blender's own tools (extrude, loop cut,
    delete, merge by distance, mirror); what does not close into hexahedra is selected"""

    bl_idname = "heart.update_hexes"
    bl_label = "Update Hexes"
    bl_options = _UNDO

    @classmethod
    def poll(cls, context):
        return _control_object(context) is not None

    def execute(self, context):
        obj = context.active_object
        with object_mode(obj):
            try:
                r, control, notes = modelling.recover(obj)
            except DocumentError as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            if control is None:
                modelling.select_strays(obj, r)
                self.report({"ERROR"}, f"not all of the mesh closes into hexahedra: {r.summary()} (selected)")
                return {"CANCELLED"}
            modelling.replace_document(obj, control)
        tail = f"; {'; '.join(notes)}" if notes else ""
        self.report({"INFO"}, f"{r.summary()}{tail}")
        return {"FINISHED"}


class HEART_OT_extrude_wall(bpy.types.Operator):
    """Extrude the selected quad faces into hex layers along their normals (new control mesh)"""

    bl_idname = "heart.extrude_wall"
    bl_label = "Wall From Surface"
    bl_options = _UNDO

    thickness: FloatProperty(name="Thickness (mm)", default=3.0, min=-100.0, max=100.0)
    layers: IntProperty(name="Layers", default=1, min=1, max=16)
    thickness_group: StringProperty(
        name="Thickness weights", default="", description="Vertex group whose weight scales the thickness"
    )

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and context.active_object.type == "MESH"

    def execute(self, context):
        src = context.active_object
        with object_mode(src):
            try:
                control = modelling.extrude_selection(src, self.thickness, self.layers, self.thickness_group)
            except DocumentError as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
        obj = mesh_bridge.object_from_document(control, f"{src.name}.wall")
        obj.matrix_world = src.matrix_world.copy()
        _activate(context, obj)
        self.report({"INFO"}, f"wall of {control.hexes.shape[0]} hexahedra in {self.layers} layers")
        return {"FINISHED"}


class HEART_OT_wall_between(bpy.types.Operator):
    """Fill the space between the active quad surface (inner) and the other selected one (outer) with hexes"""

    bl_idname = "heart.wall_between"
    bl_label = "Wall Between Surfaces"
    bl_options = _UNDO

    layers: IntProperty(name="Layers", default=1, min=1, max=16)

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and len(context.selected_objects) == 2

    def execute(self, context):
        inner = context.active_object
        outer = next(o for o in context.selected_objects if o is not inner)
        try:
            control = modelling.wall_between_objects(inner, outer, self.layers)
        except DocumentError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        obj = mesh_bridge.object_from_document(control, f"{inner.name}.wall")
        obj.matrix_world = inner.matrix_world.copy()
        _activate(context, obj)
        self.report(
            {"INFO"}, f"wall of {control.hexes.shape[0]} hexahedra between {inner.name} and {outer.name}"
        )
        return {"FINISHED"}


class HEART_OT_grow_layer(bpy.types.Operator):
    """Grow hex layers on a face set of the control mesh (e.g. thicken the epicardium); the set moves out"""

    bl_idname = "heart.grow_layer"
    bl_label = "Grow Layer On Face Set"
    bl_options = _UNDO

    face_set: StringProperty(name="Face set", default="epicardium")
    thickness: FloatProperty(name="Thickness (mm)", default=3.0, min=-100.0, max=100.0)
    layers: IntProperty(name="Layers", default=1, min=1, max=16)

    @classmethod
    def poll(cls, context):
        return _control_object(context) is not None

    def execute(self, context):
        obj = context.active_object
        with object_mode(obj):
            try:
                control = modelling.grow_face_set(obj, self.face_set, self.thickness, self.layers)
            except DocumentError as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            modelling.replace_document(obj, control)
        from .shared.subdivision.derive import derive

        _, quality = derive(control)
        msg = f"grew {self.layers} layer(s) on {self.face_set!r}: {control.hexes.shape[0]} hexahedra"
        if quality.inverted:
            # The interpolatory four-point rule through a column of very unequal spacings overshoots
            # (measured on the LV: a 0.5 mm layer on a 3 mm wall folds, 3 mm does not).
            self.report(
                {"WARNING"},
                f"{msg}; Derive would invert {len(quality.inverted)} elements: "
                "give the new layer a thickness closer to its neighbour's",
            )
        else:
            self.report({"INFO"}, msg)
        return {"FINISHED"}


class HEART_OT_fit_surface(bpy.types.Operator):
    """Move the control nodes so the derived Hermite surface of a face set fits a target mesh
    (a segmented STL/OBJ/PLY imported with Blender's own importers)"""

    bl_idname = "heart.fit_surface"
    bl_label = "Fit To Surface"
    bl_options = _UNDO

    target: StringProperty(name="Target object", default="")
    face_set: StringProperty(name="Face set", default="endocardium")
    # a segmentation usually gives both wall surfaces: fit them in the same updates
    target_2: StringProperty(name="Second target (optional)", default="")
    face_set_2: StringProperty(name="Second face set", default="epicardium")
    iterations: IntProperty(name="Iterations", default=6, min=1, max=50)
    smoothing: FloatProperty(name="Smoothing", default=0.1, min=0.0, max=10.0)

    @classmethod
    def poll(cls, context):
        return _control_object(context) is not None

    def invoke(self, context, event):
        if not self.target:
            other = [
                o for o in context.selected_objects if o is not context.active_object and o.type == "MESH"
            ]
            if other:
                self.target = other[0].name
        return self.execute(context)

    def execute(self, context):
        obj = context.active_object
        target = bpy.data.objects.get(self.target)
        if target is None or target.type != "MESH":
            self.report({"ERROR"}, f"target {self.target!r}: no such mesh object")
            return {"CANCELLED"}
        more = ()
        if self.target_2:
            target_2 = bpy.data.objects.get(self.target_2)
            if target_2 is None or target_2.type != "MESH":
                self.report({"ERROR"}, f"second target {self.target_2!r}: no such mesh object")
                return {"CANCELLED"}
            more = ((target_2, self.face_set_2),)
        lines = []

        def progress(it, rms, mx):
            lines.append(f"iteration {it}: RMS {rms:.3g} mm, max {mx:.3g} mm")
            print(f"[Hermite Heart] fit {lines[-1]}")
            wm = context.window_manager
            if wm is not None and not bpy.app.background:
                wm.progress_update(it)

        with object_mode(obj):
            try:
                result = modelling.fit(
                    obj, target, self.face_set, self.iterations, self.smoothing, progress, more
                )
            except DocumentError as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            modelling.set_positions(obj, result.control)
        context.scene.hermite_heart.quality = "; ".join(lines[-3:])
        self.report({"WARNING"} if result.quality.inverted else {"INFO"}, result.summary())
        return {"FINISHED"}


class _RegulariseOptions:
    sweeps: IntProperty(name="Sweeps", default=10, min=1, max=1000)
    relax: FloatProperty(name="Relaxation", default=0.5, min=0.01, max=1.0)
    keep_extraordinary: BoolProperty(name="Keep extraordinary nodes", default=True)
    keep_ridges: BoolProperty(name="Keep ridges and creases", default=True)
    selected_only: BoolProperty(name="Selected only", default=False)
    normal: BoolProperty(name="Normal motion", default=False)

    @classmethod
    def poll(cls, context):
        return _control_object(context) is not None

    def _motions(self) -> dict:
        raise NotImplementedError

    def execute(self, context):
        obj = context.active_object
        opts = {
            "sweeps": self.sweeps,
            "relax": self.relax,
            "normal": self.normal,
            "keep_extraordinary": self.keep_extraordinary,
            "keep_ridges": self.keep_ridges,
            **self._motions(),
        }
        with object_mode(obj):
            try:
                r = modelling.regularise(obj, self.selected_only, **opts)
            except DocumentError as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            modelling.set_positions(obj, r.control)
        self.report({"INFO"}, r.summary())
        return {"FINISHED"}


class HEART_OT_regularise(_RegulariseOptions, bpy.types.Operator):
    """Smooth the hexahedra of the control mesh (Laplacian, never inverting a hex)"""

    bl_idname = "heart.regularise"
    bl_label = "Regularise Hexes"
    bl_options = _UNDO

    interior: BoolProperty(name="Interior motion", default=True)
    tangent: BoolProperty(name="Tangent motion", default=True)

    def _motions(self) -> dict:
        return {"interior": self.interior, "tangent": self.tangent}


class HEART_OT_surface_regularise(_RegulariseOptions, bpy.types.Operator):
    """Smooth the exterior surface of the control mesh in its tangent planes (interior nodes stay)"""

    bl_idname = "heart.surface_regularise"
    bl_label = "Regularise Surface"
    bl_options = _UNDO

    def _motions(self) -> dict:
        return {"interior": False, "tangent": True}


class HEART_OT_quality_overlay(bpy.types.Operator):
    """Colour every hexahedron by its scaled Jacobian (red bad, green good); select the worst"""

    bl_idname = "heart.quality_overlay"
    bl_label = "Quality Overlay"
    bl_options = _UNDO

    worst: IntProperty(name="Select worst", default=5, min=0, max=10000)

    @classmethod
    def poll(cls, context):
        return _control_object(context) is not None

    def execute(self, context):
        obj = context.active_object
        with object_mode(obj):
            try:
                q = modelling.quality_overlay(obj, self.worst)
            except DocumentError as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
        bad = int((q <= 0).sum())
        self.report(
            {"WARNING"} if bad else {"INFO"},
            f"scaled Jacobian min {q.min():.3g}, mean {q.mean():.3g}; {bad} inverted; "
            f"worst {min(self.worst, q.size)} selected",
        )
        return {"FINISHED"}


class HEART_MT_modelling(bpy.types.Menu):
    bl_idname = "HEART_MT_modelling"
    bl_label = "Hermite Heart"

    def draw(self, context):
        col = self.layout
        for op in (
            "update_hexes",
            "extrude_wall",
            "wall_between",
            "grow_layer",
            "fit_surface",
            "regularise",
            "surface_regularise",
            "quality_overlay",
            "index_overlay",
        ):
            col.operator(f"heart.{op}")


class HEART_PT_modelling(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Heart"
    bl_idname = "HEART_PT_modelling"
    bl_label = "Modelling"
    bl_options = {"DEFAULT_CLOSED"}  # noqa: RUF012 (Blender reads a class-level set)

    def draw(self, context):
        col = self.layout.column(align=True)
        col.operator("heart.update_hexes")
        col.separator()
        col.operator("heart.extrude_wall")
        col.operator("heart.wall_between")
        col.operator("heart.grow_layer")
        col.separator()
        col.operator("heart.fit_surface")
        col.separator()
        col.operator("heart.regularise")
        col.operator("heart.surface_regularise")
        col.operator("heart.quality_overlay")
        col.operator("heart.index_overlay", depress=index_overlay.enabled())


def _menu_edit(self, context):
    self.layout.separator()
    self.layout.menu(HEART_MT_modelling.bl_idname)


def add_menus() -> None:
    bpy.types.VIEW3D_MT_edit_mesh.append(_menu_edit)
    bpy.types.VIEW3D_MT_object.append(_menu_edit)


def remove_menus() -> None:
    bpy.types.VIEW3D_MT_object.remove(_menu_edit)
    bpy.types.VIEW3D_MT_edit_mesh.remove(_menu_edit)


CLASSES = (
    HEART_OT_update_hexes,
    HEART_OT_extrude_wall,
    HEART_OT_wall_between,
    HEART_OT_grow_layer,
    HEART_OT_fit_surface,
    HEART_OT_regularise,
    HEART_OT_surface_regularise,
    HEART_OT_quality_overlay,
    HEART_MT_modelling,
    HEART_PT_modelling,
)
