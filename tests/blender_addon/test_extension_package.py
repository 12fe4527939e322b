"""The built zip passes Blender's extension validation and installs with Blender's own install API."""

from __future__ import annotations

import sys
import zipfile

import build_extension
import pytest

bpy = pytest.importorskip("bpy")


@pytest.fixture(scope="module")
def built_zip(tmp_path_factory):
    return build_extension.build(tmp_path_factory.mktemp("dist"))


def test_zip_holds_the_addon_and_shared(built_zip):
    names = set(zipfile.ZipFile(built_zip).namelist())
    assert {
        "blender_manifest.toml",
        "__init__.py",
        "mesh_bridge.py",
        "shared/__init__.py",
        "shared/numerics/tessellation.py",
        "shared/templates/lv_ellipsoid.py",
    } <= names
    assert not any("__pycache__" in n for n in names)


def test_zip_passes_blender_validation(built_zip):
    text = build_extension.validate(built_zip)
    assert "fail" not in text.lower()


def test_broken_manifest_fails_validation(tmp_path):
    staged = build_extension.stage(tmp_path)
    manifest = staged / "blender_manifest.toml"
    manifest.write_text(
        manifest.read_text().replace('blender_version_min = "4.2.0"', 'blender_version_min = "four"')
    )
    with pytest.raises(RuntimeError, match="validate failed"):
        build_extension.validate(staged)


def test_zip_installs_and_enables_as_extension(addon, built_zip, tmp_path):
    import addon_utils

    # The staged copy registers the same class names: disable it while the installed one runs.
    addon_utils.disable(addon.__name__, default_set=True)
    repos = bpy.context.preferences.extensions.repos
    # A private local repository in tmp_path, so the test never writes into the user's config.
    repo = repos.new(
        name="hermite heart test", module="hh_test", custom_directory=str(tmp_path), source="USER"
    )
    module = f"bl_ext.hh_test.{build_extension.PACKAGE}"
    try:
        result = bpy.ops.extensions.package_install_files(
            filepath=str(built_zip), repo="hh_test", enable_on_install=True
        )
        assert result == {"FINISHED"}
        assert module in bpy.context.preferences.addons
        assert (tmp_path / build_extension.PACKAGE / "shared" / "documents" / "mesh_document.py").is_file()
        assert sys.modules[module].preferences.HEART_AP_preferences.bl_idname == module
        assert bpy.ops.heart.new_template(template="beam") == {"FINISHED"}
        assert bpy.context.active_object.get("hermite_kind") == "control"
        assert bpy.ops.extensions.package_uninstall(
            repo_index=list(repos).index(repo), pkg_id=build_extension.PACKAGE
        ) == {"FINISHED"}
        assert module not in bpy.context.preferences.addons
        assert not hasattr(bpy.types.Scene, "hermite_heart")
    finally:
        repos.remove(repo)
        addon_utils.enable(addon.__name__, default_set=True, handle_error=None)
    assert bpy.ops.heart.new_template.poll()
