"""The side panel: collapsible sections built by small helpers, sizes in em.

Each helper takes the app (for its `_on_*` callbacks) and the em size, adds one section to
`panel` and stores the widgets the app updates later in `w` (a dict). Thread role: main only.
"""

from __future__ import annotations

__all__ = ["build_panel"]

# Every callback goes through app.later: widget callbacks fire while ImGui builds the frame,
# and the app's work (which redraws views) runs at the next tick instead.


def _button(gui, text, fn, w=None, key=None):
    """fn must already be wrapped by app.later."""
    b = gui.Button(text)
    b.horizontal_padding_em = 0.4
    b.vertical_padding_em = 0.1
    b.set_on_clicked(fn)
    if w is not None and key is not None:
        w[key] = b
    return b


def _section(gui, em, title):
    """A collapsible panel section, children indented by half an em."""
    return gui.CollapsableVert(title, 0.25 * em, gui.Margins(0.5 * em, 0, 0, 0))


def _row(gui, em, *children):
    h = gui.Horiz(0.25 * em)
    for c in children:
        h.add_child(c)
    h.add_stretch()
    return h


def _recording(gui, app, em, w):
    s = _section(gui, em, "Recording")
    w["source_label"] = gui.Label(app.source_title)
    s.add_child(w["source_label"])
    w["loop"] = gui.Checkbox("Loop")
    w["loop"].checked = True
    w["loop"].set_on_checked(app.later(app._on_loop))
    s.add_child(_row(gui, em, _button(gui, "Play", app.later(app._on_play), w, "play"),
                     _button(gui, "<", app.later(lambda: app._on_step(-1)), w, "back"),
                     _button(gui, ">", app.later(lambda: app._on_step(1)), w, "fwd"),
                     _button(gui, "Set neutral", app.later(app._on_set_neutral), w, "neutral"), w["loop"]))
    w["scrub"] = gui.Slider(gui.Slider.INT)
    w["scrub"].set_limits(0, max(app.n_frames - 1, 1))
    w["scrub"].set_on_value_changed(app.later(app._on_scrub))
    s.add_child(w["scrub"])
    # a row of its own: in a Horiz a Label keeps the width of its first text and wraps longer ones
    w["frame_label"] = gui.Label("frame 0 / 0")
    s.add_child(w["frame_label"])
    return s


def _people(gui, app, em, w):
    """Who was found in the clip (o3dface.app.people_chooser): a click follows another person."""
    from .people_chooser import ROWS

    s = _section(gui, em, "People")
    w["people_label"] = gui.Label(app.people_choice.label())
    s.add_child(w["people_label"])
    w["people"] = gui.ListView()
    w["people"].set_max_visible_items(ROWS)
    w["people"].set_items(["-"])
    w["people"].set_on_selection_changed(app.later(app._on_person))
    s.add_child(w["people"])
    return s


def _view(gui, app, em, w):
    s = _section(gui, em, "View")
    w["wire"] = gui.Checkbox("Source wireframe")
    w["wire"].set_on_checked(app.later(app._on_wireframe))
    w["cloud"] = gui.Checkbox("Point cloud")
    w["cloud"].set_on_checked(app.later(app._on_cloud))
    w["link"] = gui.Checkbox("Link cameras")
    w["link"].checked = True
    w["link"].set_on_checked(app.later(app._on_link))
    s.add_child(_row(gui, em, w["wire"], w["cloud"]))
    s.add_child(_row(gui, em, w["link"], _button(gui, "Reset cameras", app.later(app._on_reset_cameras))))
    return s


def _method(gui, app, em, w):
    from .model import METHOD_LABELS

    s = _section(gui, em, "Method")
    w["method"] = gui.Combobox()
    for label in METHOD_LABELS:
        w["method"].add_item(label)
    w["method"].set_on_selection_changed(app.later(app._on_method))
    w["sigma"] = gui.NumberEdit(gui.NumberEdit.DOUBLE)
    w["sigma"].set_limits(5.0, 400.0)
    w["sigma"].double_value = 64.0
    w["sigma"].decimal_precision = 0
    w["sigma"].set_on_value_changed(app.later(app._on_sigma))
    from .model import CONTROLS

    w["controls"] = gui.Combobox()         # one row with the method: the panel must fit 640 px
    for label in CONTROLS:
        w["controls"].add_item(label)
    w["controls"].set_on_selection_changed(app.later(app._on_controls))
    s.add_child(_row(gui, em, w["method"], w["controls"]))
    s.add_child(_row(gui, em, gui.Label("RBF sigma (mm)"), w["sigma"]))
    return s


def _picking(gui, app, em, w):
    s = _section(gui, em, "Picking")
    w["target"] = gui.Combobox()
    for t in app.model.targets:
        w["target"].add_item(t.name)
    w["target"].set_on_selection_changed(app.later(app._on_target))
    w["progress"] = gui.Label("0 / 38")
    s.add_child(_row(gui, em, gui.Label("Target"), w["target"], w["progress"]))
    w["list"] = gui.ListView()
    w["list"].set_max_visible_items(9)
    w["list"].set_on_selection_changed(app.later(app._on_row))
    s.add_child(w["list"])
    legend = []
    from o3dface.controls import REGION_COLORS

    for region, rgb in REGION_COLORS.items():
        lab = gui.Label(region)
        lab.text_color = gui.Color(*rgb)
        legend.append(lab)
    legend.append(gui.Label("[x] picked [?] suggested"))
    s.add_child(_row(gui, em, *legend))
    s.add_child(_row(gui, em, _button(gui, "Undo", app.later(app._on_undo), w, "undo"),
                     _button(gui, "Redo", app.later(app._on_redo), w, "redo"),
                     _button(gui, "Clear", app.later(app._on_clear), w, "clear"),
                     _button(gui, "Clear all", app.later(app._on_clear_all), w, "clear_all")))
    s.add_child(_row(gui, em, _button(gui, "Auto-fit", app.later(app._on_autofit), w, "autofit"),
                     _button(gui, "Auto-suggest", app.later(app._on_suggest), w, "suggest"),
                     _button(gui, "Accept", app.later(app._on_accept), w, "accept"),
                     _button(gui, "Accept all", app.later(app._on_accept_all), w, "accept_all")))
    w["pick_hint"] = gui.Label("click the source or the target")
    s.add_child(w["pick_hint"])
    return s


def _files(gui, app, em, w):
    s = _section(gui, em, "Files")
    s.add_child(_row(gui, em, _button(gui, "Save", app.later(app._on_save), w, "save"),
                     _button(gui, "Save as...", app.later(app._on_save_as), w, "save_as"),
                     _button(gui, "Load...", app.later(app._on_load), w, "load")))
    s.add_child(_row(gui, em, _button(gui, "Export .pp", app.later(app._on_export_pp), w, "export_pp"),
                     _button(gui, "Import .pp...", app.later(app._on_import_pp), w, "import_pp"),
                     _button(gui, ".pptpl", app.later(app._on_template), w, "template")))
    s.add_child(_row(gui, em, _button(gui, "Export sequence", app.later(app._on_export_sequence), w, "export_seq"),
                     _button(gui, "Screenshot", app.later(app._on_screenshot), w, "screenshot")))
    s.add_child(_row(gui, em, _button(gui, "Open in browser", app.later(app._on_open_in_browser), w, "browser")))
    w["file_label"] = gui.Label("")
    s.add_child(w["file_label"])
    return s


def _readout(gui, app, em, w):
    s = _section(gui, em, "Performance")
    w["perf"] = gui.Label("tracking - ms  deform - ms  - fps")
    w["status"] = gui.Label("")
    s.add_child(w["perf"])
    s.add_child(w["status"])
    return s


def _arkit(gui, app, em, w):
    from .arkit_bars import build_section

    return build_section(gui, app, em, w, _section, _row)


def build_panel(gui, app, em):
    """The panel (a ScrollableVert) and a dict of the widgets the app updates."""
    panel = gui.ScrollableVert(0.3 * em, gui.Margins(0.5 * em, 0.5 * em, 0.5 * em, 0.5 * em))
    w = {}
    from .people_chooser import has_people

    people = [_people] if has_people(app.player) else []      # a tracked video or camera
    for build in (_recording, *people, _method, _picking, _files, _view, _readout, _arkit):
        panel.add_child(build(gui, app, em, w))
    return panel, w
