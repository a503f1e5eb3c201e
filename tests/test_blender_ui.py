"""The sidebar panel, the menus and F3 search, on the installed extension.

Headless Blender draws no UI, so the panel's draw() is run against a
recording layout: it shows what a user would see, in order.
"""

import pytest

from blender_scenes import cloud_object, ridged_sheet, run_in_progress
from core.evaluation import shapes

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


class Recorder:
    """Stands in for bpy.types.UILayout: records labels, props and operators."""

    def __init__(self, log=None):
        self.log = [] if log is None else log
        self.use_property_split = self.use_property_decorate = False
        self.active = self.enabled = True

    def _child(self, *args, **kwargs):
        return Recorder(self.log)

    row = column = box = grid_flow = split = _child

    def label(self, text="", icon="NONE", **kwargs):
        self.log.append(("label", text))

    def prop(self, data, name, **kwargs):
        self.log.append(("prop", name))
        if not (self.active and self.enabled):
            self.log.append(("greyed", name))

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
    for name in ("method", "k", "sigma", "flatness_deg", "max_dihedral_deg", "mark_edges",
                 "select"):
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


def _live_rows(log):
    """The live sliders as drawn after the summary: [(name, greyed)], and the
    features count shown before them."""
    start = log.index(("label", "Last run"))
    features = log[log.index(("label", "Features"), start) + 1][1]
    greyed = {name for kind, name in log[start:] if kind == "greyed"}
    rows = [(name, name in greyed) for kind, name in log[start:]
            if kind == "prop" and name in ("sensitivity", "min_sharpness")]
    return rows, features


def test_panel_shows_the_live_sliders_under_the_summary_and_the_count_follows(blank, addon):
    bpy = blank
    points, truth, turn = ridged_sheet(48, 24)
    obj = cloud_object(bpy, "Ridges", points)
    assert bpy.ops.object.detect_sharp_features(method="GLOBAL", live_tuning=True) == {"FINISHED"}
    rows, features = _live_rows(_draw(bpy, addon).log)
    assert rows == [("sensitivity", False), ("min_sharpness", False)]
    assert features == f"{truth.sum():,}"
    obj.sharp_features.min_sharpness = 80.0
    log = _draw(bpy, addon).log
    assert _live_rows(log)[1] == f"{(truth & (turn >= 80)).sum():,}"
    assert "Run Detect again to tune live" not in _draw(bpy, addon).texts()
    obj.sharp_features.sensitivity = 0.5
    assert addon.operators.live_tuning.BEYOND_RANGE in " ".join(_draw(bpy, addon).texts())


def test_panel_greys_the_live_sliders_of_results_without_a_stored_answer(blank, addon):
    bpy = blank
    cloud_object(bpy, "Ridges", ridged_sheet(48, 24)[0])
    assert bpy.ops.object.detect_sharp_features(method="GLOBAL", live_tuning=False) == {"FINISHED"}
    recorder = _draw(bpy, addon)
    rows, _ = _live_rows(recorder.log)
    assert rows == [("sensitivity", True), ("min_sharpness", True)]
    assert "Run Detect again to tune live" in " ".join(recorder.texts())
    assert not any("rror" in text for text in recorder.texts())
    bpy.ops.object.mode_set(mode="EDIT")
    assert "Run Detect again to tune live" in " ".join(_draw(bpy, addon).texts())


def test_panel_shows_six_parameters_and_the_rest_under_advanced(blank, addon):
    """The panel draws at most 6 parameters (issue 17); its Advanced
    sub-panel, closed by default, draws every other one of the mixins'
    names, in their order, the Adaptive-only ones greyed out for Global."""
    bpy = blank
    cloud_object(bpy, "Cloud", shapes.cube(10)[0])
    settings = addon.operators.detection_settings
    panel = addon.ui.panel
    scene = bpy.context.scene.sharp_features
    scene.lines.show_lines = True
    props = [name for kind, name in _draw(bpy, addon).log if kind == "prop"]
    basic = [n for n in props if n in settings.PARAMETER_NAMES]
    assert basic == list(panel.BASIC_PARAMETERS) and len(basic) <= 6
    assert [n for n in props if n in settings.OPTION_NAMES] == list(settings.OPTION_NAMES)
    lines = addon.operators.line_settings
    assert [n for n in props if n in lines.LINE_PROPERTY_NAMES] == list(lines.LINE_PROPERTY_NAMES)

    advanced = bpy.types.VIEW3D_PT_sharp_features_advanced
    assert advanced.bl_parent_id == "VIEW3D_PT_sharp_features"
    assert "DEFAULT_CLOSED" in advanced.bl_options

    def draw_advanced():
        recorder = Recorder()
        fake = type("PanelSelf", (), {"layout": recorder})()
        panel.VIEW3D_PT_sharp_features_advanced.draw(fake, bpy.context)
        greyed = {name for kind, name in recorder.log if kind == "greyed"}
        return [(n, n not in greyed) for kind, n in recorder.log if kind == "prop"], recorder.log

    rows, log = draw_advanced()
    assert [n for n, _ in rows] == [n for n in settings.PARAMETER_NAMES if n not in basic]
    assert all(active for _, active in rows)
    assert ("operator", "scene.sharp_features_reset_parameters") in log
    scene.method = "GLOBAL"
    rows, _ = draw_advanced()
    greyed = {n for n, active in rows if not active}
    assert greyed == set(panel.ADAPTIVE_ONLY) & set(settings.PARAMETER_NAMES)
    assert {"sigma_max", "k_min", "candidate_share"} <= greyed


def test_reset_sets_every_parameter_back_to_its_default(blank, addon):
    bpy = blank
    scene = bpy.context.scene.sharp_features
    d = addon.operators.detection_settings.Parameters()
    scene.k, scene.noise_factor, scene.method = 12, 4.0, "GLOBAL"
    scene.mark_edges = "SHARP"
    assert bpy.ops.scene.sharp_features_reset_parameters() == {"FINISHED"}
    assert (scene.k, scene.method) == (d.k, "ADAPTIVE")
    assert scene.noise_factor == pytest.approx(d.noise_factor)
    assert scene.mark_edges == "SHARP"      # an option, not a parameter: kept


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


def test_detects_redo_panel_shows_the_basic_parameters_and_the_options(blank, addon):
    """Adjust Last Operation lists what the main panel shows, not all 30-odd
    parameters; the Advanced values stay as the sidebar set them."""
    bpy = blank
    settings = addon.operators.detection_settings
    recorder = Recorder()
    fake = type("OperatorSelf", (), {"layout": recorder})()
    addon.operators.detect.OBJECT_OT_detect_sharp_features.draw(fake, bpy.context)
    drawn = [name for kind, name in recorder.log if kind == "prop"]
    assert drawn == list(settings.BASIC_PARAMETERS + settings.OPTION_NAMES)
