"""The sidebar panel, the menus and F3 search, on the installed extension.

Headless Blender draws no UI, so the panel's draw() is run against a
recording layout: it shows what a user would see, in order.
"""

import pytest

from blender_scenes import cloud_object, run_in_progress
from core.evaluation import shapes

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


class Recorder:
    """Stands in for bpy.types.UILayout: records labels, props and operators."""

    def __init__(self, log=None):
        self.log = [] if log is None else log
        self.use_property_split = self.use_property_decorate = False

    def _child(self, *args, **kwargs):
        return Recorder(self.log)

    row = column = box = grid_flow = split = _child

    def label(self, text="", icon="NONE", **kwargs):
        self.log.append(("label", text))

    def prop(self, data, name, **kwargs):
        self.log.append(("prop", name))

    def operator(self, idname, text=None, **kwargs):
        self.log.append(("operator", idname))
        return type("Props", (), {})()

    def progress(self, factor=0.0, type="BAR", text=""):
        self.log.append(("progress", text))

    def separator(self, **kwargs):
        pass

    def texts(self):
        return [t for kind, t in self.log if kind == "label"]


def _draw(bpy, addon):
    panel_type = addon.ui.panel.VIEW3D_PT_sharp_features
    recorder = Recorder()
    fake = type("PanelSelf", (), {"layout": recorder})()
    panel_type.draw(fake, bpy.context)
    return recorder


def test_panel_is_in_the_sidebar_in_object_and_edit_mode(blank, addon):
    bpy = blank
    panel = bpy.types.VIEW3D_PT_sharp_features
    assert (panel.bl_space_type, panel.bl_region_type, panel.bl_category) == (
        "VIEW_3D", "UI", "Sharp Features")
    cloud_object(bpy, "Cloud", shapes.cube(10)[0])
    assert panel.poll(bpy.context)
    bpy.ops.object.mode_set(mode="EDIT")
    assert panel.poll(bpy.context)


def test_panel_shows_parameters_detect_and_the_last_summary(blank, addon):
    bpy = blank
    points, truth = shapes.cube(20)
    obj = cloud_object(bpy, "Cube Cloud", points)
    before = _draw(bpy, addon)
    assert ("operator", "object.detect_sharp_features") in before.log
    for name in ("method", "k", "sigma", "max_clusters", "flatness_deg", "max_dihedral_deg",
                 "mark_edges", "select"):
        assert ("prop", name) in before.log
    assert ("operator", "object.clear_sharp_features") not in before.log
    assert bpy.ops.object.detect_sharp_features() == {"FINISHED"}
    after = _draw(bpy, addon)
    texts = after.texts()
    assert "Last run" in texts
    assert f"{truth.sum():,}" in texts and f"{len(points):,}" in texts and "8" in texts
    assert ("operator", "object.sharp_features_display") in after.log
    assert ("operator", "object.clear_sharp_features") in after.log
    obj.modifiers.new("Subdivision", "SUBSURF")
    assert "original mesh is used" in " ".join(_draw(bpy, addon).texts())


def test_panel_draws_every_parameter_from_the_one_list(blank, addon):
    """The panel draws the mixins' names, in their order; the Adaptive bounds,
    a subset, fold under a toggle and show for the Adaptive method only."""
    bpy = blank
    cloud_object(bpy, "Cloud", shapes.cube(10)[0])
    settings = addon.operators.detection_settings
    bounds = addon.ui.panel.ADAPTIVE_BOUNDS
    assert set(bounds) < set(settings.PARAMETER_NAMES)
    scene = bpy.context.scene.sharp_features
    scene.show_advanced = scene.lines.show_lines = True

    def drawn():
        return [name for kind, name in _draw(bpy, addon).log if kind == "prop"]

    props = drawn()
    shown = [n for n in props if n in settings.PARAMETER_NAMES + settings.OPTION_NAMES]
    assert shown == list(settings.PARAMETER_NAMES + settings.OPTION_NAMES)
    lines = addon.operators.line_settings
    assert [n for n in props if n in lines.LINE_PROPERTY_NAMES] == list(lines.LINE_PROPERTY_NAMES)
    scene.method = "GLOBAL"
    assert not set(bounds) & set(drawn())


def test_panel_shows_progress_while_a_run_is_on(blank, addon):
    bpy = blank
    cloud_object(bpy, "Cloud", shapes.cube(10)[0])
    with run_in_progress("Cloud", fraction=0.42):
        log = _draw(bpy, addon).log
    assert any(k == "progress" and "42 %" in t for k, t in log)
    assert ("operator", "object.detect_sharp_features") not in log
    assert ("label", "Esc to cancel") in log


def test_panel_says_what_is_wrong_when_scipy_is_missing(blank, addon, monkeypatch):
    bpy = blank
    runtime = addon.operators.runtime
    monkeypatch.setattr(addon.ui.panel, "core_problem",
                        lambda: "Sharp Features can't load scipy (No module named 'scipy')")
    texts = " ".join(_draw(bpy, addon).texts())
    assert "can't load scipy" in texts
    assert runtime.core_problem() is None  # the real one loads here


def test_object_menu_and_search_entry(blank, addon):
    bpy = blank
    drawn = [f.__name__ for f in bpy.types.VIEW3D_MT_object._dyn_ui_initialize()]
    assert "draw_object_menu" in drawn
    drawn = [f.__name__ for f in bpy.types.VIEW3D_MT_select_edit_mesh._dyn_ui_initialize()]
    assert "draw_select_menu" in drawn
    assert bpy.ops.object.detect_sharp_features.get_rna_type().name == "Detect Sharp Features"
