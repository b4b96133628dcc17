"""Fault detection and estimation: the state filter (``state_filter``), the sequential tests
(``sequential_test``), the stuck-rudder detector (``rudder_detection``), the thrusters' effectiveness
(``effectiveness``, on the force residual of ``force_residual``) and the disturbance observer
(``disturbance``); docs/estimation.md."""
