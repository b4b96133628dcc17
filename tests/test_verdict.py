"""The master's first lines: per controller the fault effect, recovery and steady offset, and which did best;
the table after them with the fault-effect rows first."""
from cosim.studies.analysis.metrics import format_table
from cosim.studies.analysis.verdict import rank, verdict_lines


def _summary(**effects):
    controllers = {n: {"label": n.upper(), "max_abs_heading_error_after_fault_deg": 90.0,
                       "fault_effect": None if fe is None else dict(zip(
                           ("max_heading_deviation_deg", "recovery_time_s", "steady_offset_deg",
                            "max_position_deviation_m"), fe))}
                   for n, fe in effects.items()}
    return {"case": "caseX", "fault_time_s": 1.5, "controllers": controllers}


def test_a_recovered_controller_beats_a_smaller_excursion_that_never_recovers():
    s = _summary(mpc=(44.7, None, -38.9, 7.0), mpc_all=(0.4, None, -0.6, 0.1), ftmpc=(3.0, 2.0, 0.01, 0.2))
    assert rank(s["controllers"]) == ["ftmpc", "mpc_all", "mpc"]
    lines = verdict_lines(s, "rudder stuck at 15 deg at 1.5 s")
    assert lines[0].startswith("caseX, rudder stuck at 15 deg at 1.5 s")
    assert lines[-1] == "best: FTMPC (the only one that recovered)"
    rows = {ln.split()[0]: ln for ln in lines[2:-1]}
    assert list(rows) == ["FTMPC", "MPC_ALL", "MPC"]
    assert "after 2 s" in rows["FTMPC"] and "not recovered" in rows["MPC"] and "-38.9 deg" in rows["MPC"]


def test_among_recovered_controllers_the_smaller_max_deviation_wins():
    s = _summary(bftc=(37.9, 36.0, -0.06, 1.0), ftmpc=(35.6, 34.8, -0.14, 1.0), mpc=(180.0, None, 55.0, 9.0))
    assert verdict_lines(s)[-1] == "best: FTMPC (the smallest max deviation of those that recovered)"


def test_without_twins_the_verdict_says_there_is_no_fault_effect():
    lines = verdict_lines(_summary(ftmpc=None, mpc=None))
    assert len(lines) == 1 and "no fault-free twin" in lines[0]


def test_the_table_leads_with_the_fault_effect_rows():
    s = _summary(ftmpc=(3.0, 2.0, 0.01, 0.2), mpc=(44.7, None, -38.9, 7.0))
    rows = [ln.split()[0] for ln in format_table(s).splitlines()[2:]]
    assert rows[:4] == ["fault_effect.max_heading_deviation_deg", "fault_effect.recovery_time_s",
                        "fault_effect.steady_offset_deg", "fault_effect.max_position_deviation_m"]
    assert rows[4] == "max_abs_heading_error_after_fault_deg"
