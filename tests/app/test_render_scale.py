from types import SimpleNamespace

import pytest

from o3dface.app.retarget_app import RetargetApp


def _fake(render_ms, scale=1.0):
    views = [SimpleNamespace(scale=scale), SimpleNamespace(scale=scale)]
    return SimpleNamespace(stats={"render": list(render_ms)}, render_scale=scale, views=views,
                           RENDER_BUDGET_MS=RetargetApp.RENDER_BUDGET_MS, MIN_AUTO_SCALE=RetargetApp.MIN_AUTO_SCALE)


def test_auto_scale_drops_when_drawing_is_slow_and_recovers_when_fast():
    app = _fake([160.0] * 10)
    RetargetApp._adapt_render_scale(app)
    # time goes with pixels: 160 ms -> ~45 ms wants sqrt(45 / 160) = 0.53 of the scale
    assert app.render_scale == pytest.approx((0.9 * 50 / 160) ** 0.5, rel=1e-6)
    assert all(v.scale == app.render_scale for v in app.views)
    app.stats["render"] += [10.0] * 10
    RetargetApp._adapt_render_scale(app)
    assert app.render_scale == 1.0     # fast again: back to full resolution, never above


def test_auto_scale_waits_for_ten_frames_and_keeps_its_floor():
    app = _fake([500.0] * 9)
    RetargetApp._adapt_render_scale(app)
    assert app.render_scale == 1.0     # not yet: fewer than 10 frames
    app.stats["render"].append(500.0)
    RetargetApp._adapt_render_scale(app)
    assert app.render_scale == RetargetApp.MIN_AUTO_SCALE
    app.stats["render"] += [45.0] * 10  # within budget: no change
    RetargetApp._adapt_render_scale(app)
    assert app.render_scale == RetargetApp.MIN_AUTO_SCALE
