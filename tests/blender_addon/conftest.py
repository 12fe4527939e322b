"""Fixtures for the add-on tests: the built extension tree, registered once, and a clean scene per test.

The add-on is tested as it ships: ``tools/build_extension.py`` stages ``blender_addon/`` with
``shared/`` copied inside it, the stage is put on ``sys.path`` and enabled through
``addon_utils`` (so its preferences exist), as Blender would. Each test starts from an empty
scene (house style habit 11). Test modules that need bpy import it with
``pytest.importorskip`` and are marked ``blender``; ``test_core_modules.py`` and
``test_annotation.py`` load the add-on's numpy-only modules without bpy (the ``core`` fixture),
so they also run on numpy 2.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
from pathlib import Path

import pytest

try:
    import bpy
except ImportError:
    bpy = None

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
import build_extension  # noqa: E402

PACKAGE = build_extension.PACKAGE
CORE = "hermite_heart_core"


def pytest_collection_modifyitems(items):
    # This hook sees every collected item of the session: mark only this folder's bpy tests.
    here = Path(__file__).resolve().parent
    for item in items:
        numpy_only = ("test_core_modules", "test_annotation")
        if here in Path(item.path).resolve().parents and not any(m in item.nodeid for m in numpy_only):
            item.add_marker(pytest.mark.blender)


@pytest.fixture(scope="session")
def core(tmp_path_factory):
    """The staged add-on as package ``hermite_heart_core`` whose ``__init__`` (bpy) is not run."""
    staged = build_extension.stage(tmp_path_factory.mktemp("core"))
    spec = importlib.machinery.ModuleSpec(CORE, None, is_package=True)
    pkg = importlib.util.module_from_spec(spec)
    pkg.__path__ = [str(staged)]
    sys.modules[CORE] = pkg
    yield pkg
    for name in [n for n in sys.modules if n == CORE or n.startswith(CORE + ".")]:
        del sys.modules[name]


@pytest.fixture(scope="session")
def addon(tmp_path_factory):
    """The staged, enabled add-on package (``hermite_heart``)."""
    if bpy is None:
        pytest.skip("needs the bpy wheel")
    import addon_utils

    stage_parent = tmp_path_factory.mktemp("addon")
    build_extension.stage(stage_parent)
    sys.path.insert(0, str(stage_parent))
    module = addon_utils.enable(PACKAGE, default_set=True, handle_error=None)
    assert module is not None, "addon_utils could not enable the staged add-on"
    yield module
    addon_utils.disable(PACKAGE, default_set=True)
    sys.path.remove(str(stage_parent))


def clear_scene() -> None:
    scene = bpy.context.scene
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    for coll in (bpy.data.meshes, bpy.data.images, bpy.data.actions, bpy.data.materials):
        for block in list(coll):
            coll.remove(block)
    scene.frame_start, scene.frame_end, scene.frame_current = 1, 250, 1


@pytest.fixture(autouse=True)
def clean_scene():
    if bpy is None:
        yield
        return
    clear_scene()
    yield
    clear_scene()
