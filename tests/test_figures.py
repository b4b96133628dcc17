"""The case and sweep figures show the comparison they are made for: a fault-effect panel, axes that a
diverging controller does not set, every trace distinguishable, titles without orphans."""
import numpy as np
import pandas as pd
import pytest

from cosim.studies.figures import plots
from cosim.studies.figures.style import balanced_wrap, controller_styles, robust_limits

T = np.round(np.arange(0, 1001) * 0.01, 10)
FAULT = 2.0


def _run(psi_deg):
    psi = np.radians(psi_deg)
    return pd.DataFrame({"time": T, "plant.psi": psi, "guidance.psi_ref": np.zeros_like(T),
                         "plant.x": 2.0 * T, "plant.y": 0.01 * psi_deg, "guidance.position_error": np.abs(0.01 * psi_deg)})


def _after(shape):
    return np.where(T >= FAULT, shape, 0.0)


@pytest.fixture(scope="module")
def runs():
    results = {"mpc": _run(_after(-60.0 * (T - FAULT))),                                     # spins: -480 deg at 10 s
               "ftmpc": _run(_after(3.0 * np.exp(-(T - FAULT)) * np.sin(3 * (T - FAULT)))),  # a bump, back to 0
               "mpc_all": _run(_after(0.8 * (1 - np.exp(-(T - FAULT)))))}                   # settles 0.8 deg off
    twins = {n: _run(np.zeros_like(T)) for n in results}
    return results, twins


def test_the_heading_figure_has_a_fault_effect_panel_against_the_twins(runs):
    results, twins = runs
    fig = plots.heading_figure(results, fault_time=FAULT, twins=twins)
    axes = fig.get_axes()
    assert len(axes) == 2 and axes[1].get_ylabel() == plots.FAULT_EFFECT_LABEL
    # the panel draws psi - psi_twin: here the runs themselves, since every twin holds 0
    lines = {ln.get_label().split(":")[0]: ln for ln in axes[1].get_lines()
             if ":" in ln.get_label() and "off scale" not in ln.get_label()}
    assert set(lines) == {"mpc", "ftmpc", "mpc_all"}
    np.testing.assert_allclose(lines["mpc_all"].get_ydata(), np.degrees(results["mpc_all"]["plant.psi"]))
    assert "not recovered" in lines["mpc_all"].get_label() and "recovered" in lines["ftmpc"].get_label()


def test_without_twins_the_heading_figure_has_no_fault_effect_panel(runs):
    results, _ = runs
    assert len(plots.heading_figure(results, fault_time=FAULT).get_axes()) == 1


def test_a_diverged_baseline_does_not_set_the_heading_axis_and_the_figure_says_where_it_went(runs):
    results, twins = runs
    fig = plots.heading_figure(results, fault_time=FAULT, twins=twins,
                               diverging=plots.diverging(results, twins, FAULT))
    recovering = np.concatenate([np.degrees(results[n]["plant.psi"]) for n in ("ftmpc", "mpc_all")])
    for ax in fig.get_axes():
        lo, hi = ax.get_ylim()
        assert lo > -60 and hi < 60                     # not the -480 deg of the spinning MPC ...
        assert lo <= recovering.min() and hi >= recovering.max()   # ... but every recovering trace
        notes = [t for t in ax.get_legend().get_texts() if "off scale" in t.get_text()]
        assert len(notes) == 1 and "mpc" in notes[0].get_text() and "-480" in notes[0].get_text()


def test_ftmpc_is_drawn_on_top_and_no_two_controllers_share_a_style():
    styles = controller_styles(["mpc", "ftmpc", "mpc_all", "bftc"])
    assert max(styles, key=lambda n: styles[n]["zorder"]) == "ftmpc"
    keys = {(s["color"], str(s["linestyle"]), s["linewidth"]) for s in styles.values()}
    assert len(keys) == 4 and len({s["color"] for s in styles.values()}) == 4
    # drawn later = narrower, so a trace under another shows around it
    order = sorted(styles, key=lambda n: styles[n]["zorder"])
    assert [styles[n]["linewidth"] for n in order] == sorted((styles[n]["linewidth"] for n in order), reverse=True)


def test_the_fault_marker_on_the_trajectory_is_drawn_as_the_legend_shows_it(runs):
    results, _ = runs
    ax = plots.trajectory_figure(results, fault_time=FAULT).get_axes()[0]
    crosses = [ln for ln in ax.get_lines() if ln.get_marker() == "x"]
    assert len(crosses) == len(results) + 1           # one per run and the legend's entry
    assert {ln.get_color() for ln in crosses} == {"k"}


def test_robust_limits_keep_traces_of_comparable_size():
    t = np.linspace(0, 1, 11)
    (lo, hi), off = robust_limits({"a": (t, t), "b": (t, 1.5 * t)})
    assert off == [] and lo < 0 and hi > 1.5
    (lo, hi), off = robust_limits({"a": (t, t), "b": (t, 100 * t)})
    assert hi < 2 and [o.name for o in off] == ["b"] and off[0].extreme == 100 and off[0].above


def test_balanced_titles_leave_no_orphan_word_and_keep_numbers_with_their_units():
    text = "case 1: rudder stuck at -25 or 25 deg at 1.5 or 3 s, FTMPC vs MPC vs MPC (all actuators), oracle, 6 s runs"
    lines = balanced_wrap(text, 60).splitlines()
    assert len(lines) == 2 and all(len(ln) <= 60 for ln in lines)
    assert min(len(ln) for ln in lines) > 0.6 * max(len(ln) for ln in lines)
    assert not any(ln.startswith(("s ", "s\u00a0", "deg")) for ln in lines)


def _sweep_table(recovery):
    rows = []
    for c, dev in (("ftmpc", 0.03), ("mpc", 30.0), ("mpc_all", 0.6)):
        for alpha in (-25.0, 25.0):
            for tf in (1.5, 3.0):
                rows.append({"key": f"{c}{alpha}{tf}", "controller": c, "fault_info": "oracle", "fault_type": "rudder_stuck",
                             "rudder_stuck_angle_deg": alpha, "fault_time": tf, "ok": True,
                             "recovered": c == "ftmpc", "recovery_time_s": recovery if c == "ftmpc" else np.nan,
                             "max_heading_error_deg": dev * (1 + alpha / 1000), "steady_offset_deg": dev})
    return pd.DataFrame(rows)


def test_sweep_figures_never_draw_an_empty_colour_range(tmp_path):
    from cosim.studies.sweep import plots as sweep_plots
    paths = sweep_plots.make_figures(_sweep_table(recovery=0.0), tmp_path, title="tiny: a test sweep")
    names = sorted(p.name for p in paths)
    assert names == ["heatmap_max_heading_error_rudder_stuck.png", "heatmap_recovery_time_rudder_stuck.png",
                     "recovered_fraction.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)


def test_every_fault_of_the_timeline_is_marked_and_labelled_on_every_time_axis(runs):
    """Issue 34: a rudder stuck at 2 s and T1 halved at 6 s show two lines, each naming its time and what failed
    (before: one dashed line, at the first fault)."""
    results, twins = runs
    faults = [(FAULT, "rudder stuck at 15 deg"), (6.0, "T1 at 0.5 effectiveness")]
    for make in (plots.heading_figure, plots.errors_figure):          # (these runs have no efforts)
        fig = make(results, fault_time=FAULT, faults=faults, **({"twins": twins} if make is plots.heading_figure else {}))
        ax = fig.get_axes()[0]
        marks = [ln for ln in ax.get_lines() if list(ln.get_xdata()) in ([FAULT, FAULT], [6.0, 6.0])]
        assert sorted(ln.get_xdata()[0] for ln in marks) == [FAULT, 6.0], make.__name__
        assert {ln.get_label() for ln in marks} == {"t = 2 s: rudder stuck at 15 deg", "t = 6 s: T1 at 0.5 effectiveness"}
        assert marks[0].get_linestyle() != marks[1].get_linestyle()
    fig = plots.trajectory_figure(results, fault_time=FAULT, faults=faults)
    labels = fig.get_axes()[0].get_legend_handles_labels()[1]
    assert "t = 2 s: rudder stuck at 15 deg" in labels and "t = 6 s: T1 at 0.5 effectiveness" in labels
