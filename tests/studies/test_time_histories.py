"""The time-history figure: variants overlaid per grid point, a zoom on the saturation window, lanes of the limits."""

import json

import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import to_rgba

from studies import report as rp
from studies.report.drawing import save_png
from studies.report.figures import TIME_CAPTION
from studies.report.time_lanes import make_trace, zoom_window
from studies.report.time_panels import draw_time_histories, time_histories, zoom_sentence

T = np.round(np.arange(0.0, 1.0, 0.01), 6)  # s, 100 samples
U = 0.04  # N m
COLOURS = {"a": "#1f77b4", "b": "#d62728"}


def _tidy(run_id, t=T, **signals):
    """Tidy rows ``run_id, t, signal, value`` of one run."""
    return pd.concat(
        pd.DataFrame({"run_id": run_id, "t": t, "signal": name, "value": np.asarray(v, float)})
        for name, v in signals.items()
    )


def _runs(*rows):
    """``runs`` rows: (run_id, variant, status, point)."""
    return pd.DataFrame(
        [{"run_id": r, "variant": v, "label": "", "limits": U, "status": s, "point": p} for r, v, s, p in rows]
    )


def saturating(run_id="r1", t=T):
    """At the limit 0.2-0.4 s; held by the strategy inside the box 0.6-0.8 s."""
    u1 = np.where((t >= 0.2) & (t < 0.4), U, 0.01)
    held1 = ((t >= 0.6) & (t < 0.8)).astype(float)
    return _tidy(run_id, t, s1=1e-3 * np.sin(6 * t), u1=u1, held1=held1)


def calm(run_id="r2", t=T):
    """Inside the box, never held."""
    return _tidy(run_id, t, s1=2e-3 * np.cos(6 * t), u1=0.01 + 0 * t, held1=0 * t)


def _bars(ax, gid):
    """``(start, end, y top, height)`` of the lanes' bars of one kind, rounded."""
    return sorted(
        (round(p.get_x(), 6), round(p.get_x() + p.get_width(), 6), round(p.get_y(), 6), round(p.get_height(), 6))
        for p in ax.patches
        if p.get_gid() == gid
    )


def test_lanes_bar_where_u_is_at_its_limit_and_draw_an_input_held_inside_the_box_apart():
    runs = _runs(("r1", "a", "ok", ""), ("r2", "b", "ok", ""))
    _, (block,) = draw_time_histories(runs, pd.concat([saturating(), calm()]), colours=COLOURS)
    lanes, zoom_lanes = block.lanes
    assert [t.get_text() for t in lanes.get_yticklabels()] == ["a u1", "b u1"]
    at_limit, held = _bars(lanes, "at_limit"), _bars(lanes, "held")
    assert [(a, b) for a, b, *_ in at_limit] == [(0.2, 0.4)]  # only where |u| = U: not the held 0.6-0.8 s
    assert [(a, b) for a, b, *_ in held] == [(0.6, 0.8)]
    (_, _, y_lim, h_lim), (_, _, y_held, h_held) = at_limit[0], held[0]
    assert -0.5 <= y_lim < y_lim + h_lim < y_held < y_held + h_held <= 0.5  # both in lane 0, held below, apart
    assert h_held < h_lim / 2  # thin
    bar = next(p for p in lanes.patches if p.get_gid() == "at_limit")
    assert to_rgba(bar.get_facecolor()) == to_rgba(COLOURS["a"])
    assert _bars(zoom_lanes, "at_limit") == at_limit and _bars(zoom_lanes, "held") == held


def test_the_zoom_shows_the_at_limit_interval_with_a_margin_not_the_held_one():
    runs = _runs(("r1", "a", "ok", ""), ("r2", "b", "ok", ""))
    _, (block,) = draw_time_histories(runs, pd.concat([saturating(), calm()]), colours=COLOURS)
    # at the limit 0.2-0.4 s (held inside the box 0.6-0.8 s is only in the lanes): padded by max(15 %, 0.1 s)
    assert block.window == pytest.approx((0.1, 0.5)) and block.shown.basis == "at its limit"
    for ax in [*block.zoom.values(), block.lanes[1]]:
        assert ax.get_xlim() == pytest.approx((0.1, 0.5))
    for ax in [*block.whole.values(), block.lanes[0]]:  # the window marked on the whole run
        marks = sorted(ln.get_xdata()[0] for ln in ax.lines if ln.get_gid() == "zoom_window")
        assert marks == pytest.approx([0.1, 0.5])
    lo, hi = block.zoom["u1"].get_ylim()
    assert lo < 0.01 and U < hi < U * 1.1  # fitted to the samples inside the window
    assert block.whole["u1"].get_xlim()[1] > 0.98
    assert block.zoom["s1"].get_title(loc="left") == "zoom 0.10-0.50 s: at its limit 0.20-0.40 s"


def test_zoom_window_is_padded_by_at_least_a_tenth_of_a_second_clipped_and_skips_a_distant_brief_episode():
    t = np.round(np.arange(0.0, 10.0, 0.01), 6)
    wide = pd.DataFrame({"u1": np.where(t < 0.05, U, 0.0)}, index=pd.Index(t, name="t"))
    start = make_trace({"run_id": "x", "variant": "a", "limits": U}, wide)
    zoom = zoom_window([start])
    assert zoom.window == pytest.approx((0.0, 0.15)) and len(zoom.episodes) == 1  # 15 % of 0.05 s < 0.1 s; at 0
    wide = pd.DataFrame({"u1": np.where((t < 0.01) | ((t >= 5.0) & (t < 6.0)), U, 0.0)}, index=pd.Index(t, name="t"))
    two = make_trace({"run_id": "y", "variant": "a", "limits": U}, wide)
    zoom = zoom_window([two])  # a one-sample start-up saturation 5 s away: apart
    assert zoom.window == pytest.approx((4.85, 6.15)) and np.allclose(zoom.episodes, [(0.0, 0.01), (5.0, 6.0)])
    assert zoom.main == 1
    assert zoom_window([make_trace({"run_id": "z", "variant": "a", "limits": U}, wide.clip(upper=0.01))]).window is None


def test_the_zoom_shows_a_late_saturation_episode_not_most_of_the_run():
    """At the limit 6-7 s of a 10 s run (and 0-0.02 s at start-up); another run holds an input 2-8 s inside the box."""
    t = np.round(np.arange(0.0, 10.0, 0.01), 6)
    late = _tidy("r1", t, s1=1e-3 * np.sin(t), u1=np.where((t < 0.02) | ((t >= 6.0) & (t < 7.0)), -U, 0.01))
    held = _tidy("r2", t, s1=1e-3 * np.cos(t), u1=0.01 + 0 * t, held1=((t >= 2.0) & (t < 8.0)).astype(float))
    fig, (block,) = draw_time_histories(_runs(("r1", "a", "ok", ""), ("r2", "b", "ok", "")), pd.concat([late, held]),
                                        colours=COLOURS)  # fmt: skip
    lo, hi = block.window
    assert lo <= 6.0 and hi >= 7.0 and hi - lo < 0.4 * 10.0
    assert block.shown.episodes[block.shown.main] == pytest.approx((6.0, 7.0)) and block.episodes == 2
    text = zoom_sentence([block])
    assert f"{lo:.2f}-{hi:.2f} s of the 0-9.99 s run" in text and "(6.00-7.00 s)" in text and "0.00-0.02 s" in text
    assert block.zoom["u1"].get_xlim() == pytest.approx((lo, hi))


def test_variants_giving_the_same_run_are_drawn_once_and_named_together():
    """Within 1e-6 of the signals' range: one line, one lane, one legend entry ``a = b``; 1e-5 apart: two."""
    twin = saturating("r2")
    twin["value"] += np.where(twin["signal"] == "s1", 1e-10, 0.0)  # 5e-8 of the 2 mm range
    runs = _runs(("r1", "a", "ok", ""), ("r2", "b", "ok", ""))
    fig, (block,) = draw_time_histories(runs, pd.concat([saturating("r1"), twin]), colours=COLOURS)
    assert len(block.traces) == 1 and block.traces[0].label == "a = b"
    curves = [ln for ln in block.whole["s1"].lines if ln.get_gid() is None and len(ln.get_xdata()) > 1]
    assert [ln.get_label() for ln in curves] == ["a = b"]
    assert to_rgba(curves[0].get_color()) == to_rgba(COLOURS["a"])
    assert [t.get_text() for t in block.lanes[0].get_yticklabels()] == ["a = b u1"]
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "a = b" in legend and "a" not in legend and "b" not in legend
    apart = saturating("r2")
    apart["value"] += np.where(apart["signal"] == "s1", 2e-8, 0.0)  # 1e-5 of the range
    fig, (block,) = draw_time_histories(runs, pd.concat([saturating("r1"), apart]), colours=COLOURS)
    assert [tr.label for tr in block.traces] == ["a", "b"]
    assert {"a", "b"} <= {t.get_text() for t in fig.legends[0].get_texts()}


def test_variants_are_overlaid_on_shared_axes_each_in_its_colour_and_own_line_style():
    runs = _runs(("r1", "a", "ok", ""), ("r2", "b", "ok", ""))
    fig, blocks = draw_time_histories(runs, pd.concat([saturating(), calm()]), colours=COLOURS)
    assert len(blocks) == 1 and set(blocks[0].whole) == {"s1", "u1"}
    for panel in (blocks[0].whole, blocks[0].zoom):
        curves = [ln for ln in panel["s1"].lines if ln.get_label() in COLOURS]
        assert [ln.get_label() for ln in curves] == ["a", "b"]
        assert [to_rgba(ln.get_color()) for ln in curves] == [to_rgba(COLOURS["a"]), to_rgba(COLOURS["b"])]
        assert curves[0].get_linestyle() != curves[1].get_linestyle()
        assert curves[0].get_linewidth() > curves[1].get_linewidth()
    s1, u1 = blocks[0].whole["s1"], blocks[0].whole["u1"]
    assert s1.get_shared_x_axes().joined(s1, u1) and s1.get_shared_x_axes().joined(s1, blocks[0].lanes[0])
    limits = sorted(ln.get_ydata()[0] for ln in u1.lines if ln.get_gid() == "limit")
    assert limits == pytest.approx([-U, U])  # the torque limits, thin black lines
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert {"a", "b", "torque limits ±U_j"} <= set(legend) and any("held" in t for t in legend)


def test_a_block_without_saturation_has_no_zoom_column_and_a_failed_run_names_its_status():
    ts = pd.concat([saturating("r1"), calm("r2"), calm("r3"), _tidy("r4", T[:50], s1=0 * T[:50], u1=0 * T[:50])])
    runs = _runs(("r1", "a", "ok", "p=1"), ("r2", "b", "ok", "p=1"), ("r3", "a", "ok", "p=2"),
                 ("r4", "b", "strategy_failed", "p=2"))  # fmt: skip
    fig, blocks = draw_time_histories(runs, ts, colours=COLOURS)
    assert [b.point for b in blocks] == ["p=1", "p=2"]
    assert blocks[0].window is not None and set(blocks[0].zoom) == {"s1", "u1"}
    calm_block = blocks[1]
    assert calm_block.window is None and calm_block.zoom == {} and calm_block.lanes[1] is None
    assert blocks[0].whole["s1"].get_title(loc="left").startswith("p=1")
    assert calm_block.whole["s1"].get_title(loc="left").startswith("p=2")
    notes = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert notes == ["no actuator at its limit"]
    labels = [t.get_text() for t in calm_block.lanes[0].get_yticklabels()]
    assert labels == ["a u1", "b u1 (strategy_failed)"]
    failed = [ln for ln in calm_block.whole["s1"].lines if ln.get_label() == "b"]
    assert max(failed[0].get_xdata()) == pytest.approx(0.49)  # drawn up to where it stopped
    assert any("strategy_failed" in t.get_text() for t in fig.legends[0].get_texts())


def test_the_figure_file_is_byte_identical_when_drawn_twice(tmp_path):
    runs = _runs(("r1", "a", "ok", ""), ("r2", "b", "ok", ""))
    ts = pd.concat([saturating("r1"), calm("r2")])
    for name in ("one.png", "two.png"):
        time_histories(runs, ts, tmp_path / name, title="twice", colours=COLOURS, save=save_png)
    assert (tmp_path / "one.png").read_bytes() == (tmp_path / "two.png").read_bytes()
    assert (tmp_path / "one.png").stat().st_size > 5_000


def test_time_history_figure_draws_at_most_four_grid_points_and_notes_the_rest(tmp_path):
    speeds = [1.0, 2.0, 3.0, 4.0, 5.0]
    runs = pd.DataFrame({
        "run_id": [f"r{k}" for k in range(5)], "label": "", "strategy": "none", "status": "ok", "limits": U,
        "trajectory.speed": speeds, "s1_rms": 1e-3, "u1_peak": U,
    })  # fmt: skip
    runs.to_parquet(tmp_path / "runs.parquet")
    pd.concat([calm(f"r{k}") for k in range(5)]).to_parquet(tmp_path / "timeseries.parquet")
    spec = {"report": {"show": list(runs["run_id"])}}
    (tmp_path / "manifest.json").write_text(json.dumps({"study": "five", "spec": spec}))
    res = rp.load_results(tmp_path)
    chosen, how, notes = rp.time_history_figure(res, tmp_path / "time_histories.png")
    assert list(chosen["run_id"]) == ["r0", "r1", "r2", "r3"] and "point" not in chosen
    assert any("5 grid points" in n and "trajectory.speed=5" in n for n in notes)
    assert (tmp_path / "time_histories.png").stat().st_size > 10_000


def _repeated_folder(tmp_path, seeds=(7, 3, 5)):
    """A results folder of two variants at two speeds, each repeated over noise seeds (``repeat = 3``)."""
    rows = [
        {"run_id": f"{s}-{k}-{seed}", "label": "", "strategy": s, "status": "ok", "limits": U,
         "trajectory.speed": speed, "measurement.seed": seed, "s1_rms": (1 + k) * (2 if s == "seed" else 1) * 1e-3,
         "u1_peak": U}
        for k, speed in enumerate((1.0, 2.0)) for s in ("none", "seed") for seed in seeds
    ]  # fmt: skip
    runs = pd.DataFrame(rows)
    runs.to_parquet(tmp_path / "runs.parquet")
    pd.concat([saturating(r) for r in runs["run_id"]]).to_parquet(tmp_path / "timeseries.parquet")
    spec = {"repeat": len(seeds), "strategies": [{"name": "none"}, {"name": "seed"}]}
    (tmp_path / "manifest.json").write_text(json.dumps({"study": "rep", "spec": spec}))
    return rp.load_results(tmp_path)


def test_with_repetitions_one_noise_seed_is_drawn_and_named(tmp_path):
    res = _repeated_folder(tmp_path)
    assert res.repeat_key == "measurement.seed"
    chosen, how, notes = rp.time_history_figure(res, tmp_path / "time_histories.png")
    assert list(chosen["measurement.seed"]) == [3, 3] and list(chosen["variant"]) == ["none", "seed"]
    assert "noise seed 3, one of the 3 repetitions" in how
    caption = (tmp_path / "time_histories.txt").read_text()
    assert "Noise seed drawn: 3 (of the 3 repetitions)." in caption and caption.startswith("Zoom: 0.10-0.50 s")
    figs, _, _, _ = rp.build_figures(res, tmp_path / "figures")
    (fig,) = [f for f in figs if f.file == "time_histories.png"]
    assert fig.caption.startswith(TIME_CAPTION) and "Noise seed drawn: 3" in fig.caption
    _, blocks = draw_time_histories(chosen.assign(point="trajectory.speed=1, noise seed 3"),
                                    res.timeseries(chosen["run_id"]), colours=res.colours)  # fmt: skip
    assert blocks[0].whole["s1"].get_title(loc="left") == "trajectory.speed=1, noise seed 3: whole run"


def test_a_kept_figure_keeps_the_caption_it_was_drawn_with(tmp_path):
    res = _repeated_folder(tmp_path)
    figs, *_ = rp.build_figures(res, tmp_path / "figures")
    drawn = next(f.caption for f in figs if f.file == "time_histories.png")
    (tmp_path / "timeseries.parquet").unlink()  # the committed results: no time series to redraw from
    again, *_ = rp.build_figures(rp.load_results(tmp_path), tmp_path / "figures")
    assert next(f.caption for f in again if f.file == "time_histories.png") == drawn
    assert "Zoom: " in drawn
