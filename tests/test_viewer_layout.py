"""The default layout read closely (issue 20): whole titles, labels the viewer can draw, legends away
from the start-up transient, the whole path (and where the snake starts) inside the top view. Checked
on the blueprint object; the screenshots in docs/img show the real viewer (tests/test_viewer.py, slow)."""

import numpy as np
import pytest

from snake_mj.recording import contract
from snake_mj.recording.blueprint import FIGURES, MAX_TITLE, WHOLE_VIEW_HEIGHT, default_blueprint
from snake_mj.recording.contract import entity_columns, series_names
from snake_mj.recording.recorder import scene_polylines
from snake_mj.scenario import Scenario

#: combining marks Rerun 0.41's font drops over θ (measured: θ̄ and θ̃ show as θ; q̃ keeps its tilde)
DROPPED = ("θ\u0304", "θ\u0303")


def _views(container):
    for item in container.contents:
        if hasattr(item, "contents") and not hasattr(item, "origin"):
            yield from _views(item)
        else:
            yield item


def _blueprint(scenario=None):
    sc = scenario or Scenario()
    return default_blueprint(scene_polylines(sc), snake_length=2 * sc.link_half_length * sc.n_links)


def test_every_plot_title_fits_its_cell():
    for view in _views(_blueprint().root_container):
        if type(view).__name__ == "TimeSeriesView":
            assert len(view.name) <= MAX_TITLE, view.name
    assert "Fig. 3 q̃ = q_ref − q [rad]" in FIGURES


def test_no_title_or_series_label_has_a_glyph_the_viewer_drops():
    texts = [view.name for view in _views(_blueprint().root_container)]
    for n in (2, 4, 9):
        texts += [label for names in series_names(n).values() for label in names]
        texts += [label for e in entity_columns(n) for label in e.labels]
    for text in texts:
        assert not any(bad in text for bad in DROPPED), text
    heading = series_names(4)["signals/heading"]
    assert heading == ["θ̅", "θ_d"] and series_names(4)["signals/heading_error"] == ["θ_d − θ̅"]
    assert contract.viewer_text("θ̃ and θ̄") == "θ_d − θ̅ and θ̅"


def test_legends_keep_off_the_left_edge_where_the_transient_is():
    plots = [v for v in _views(_blueprint().root_container) if type(v).__name__ == "TimeSeriesView"]
    assert len(plots) >= len(FIGURES)
    for view in plots:
        corner = view.properties["PlotLegend"].corner.as_arrow_array().to_pylist()[0]
        assert corner in (2, 4), (view.name, corner)      # RightTop, RightBottom


@pytest.mark.parametrize("path", ["circle", "slope", "sine", "straight", "waypoints"])
def test_the_whole_path_view_holds_the_path_and_the_start(path):
    sc = Scenario(path=path)
    polys = scene_polylines(sc)
    cm = sc.initial_state().cm
    lo = np.min(np.vstack([p[:, :2] for p in polys]), axis=0)
    hi = np.max(np.vstack([p[:, :2] for p in polys]), axis=0)
    assert np.all(lo <= cm) and np.all(cm <= hi)          # the start is in the box
    (whole,) = [v for v in _views(_blueprint(sc).root_container) if v.name.startswith("World")]
    eye = whole.properties["EyeControls3D"].position.as_arrow_array().to_pylist()[0]
    extent = float(np.max(hi - lo))
    # across the view (about 0.7 of its height wide, 55 degrees vertical field of view) the box fits
    assert eye[2] >= WHOLE_VIEW_HEIGHT * extent and 0.7 * 2 * np.tan(np.radians(27.5)) * eye[2] >= extent
    assert np.allclose(eye[:2], 0.5 * (lo + hi))


def test_a_circle_starts_outside_the_paths_box():
    sc = Scenario(path="circle")
    path = scene_polylines(sc)[0]
    cm = sc.initial_state().cm
    assert np.any(cm < path[:, :2].min(axis=0)) or np.any(cm > path[:, :2].max(axis=0))   # why it matters
