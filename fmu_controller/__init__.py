"""Heading controllers (FTMPC, the paper's MPC, the all-actuator MPC, BFTC), guidance and fault detection.

The algorithms are plain Python classes: the tube MPC (``mpc/``: the law ``tube_mpc``, its prediction
model ``lateral``, tube ``tube``, trims ``trim``, condensed QP ``qp``), BFTC (``bftc``), guidance
(``guidance``), fault detection and estimation (``estimation/``); what happens at each sample, fault
knowledge then the law (``supervisor``); the settings declared once (``settings``) and the signals a law
exchanges (``signals``; the fault state is ``fmu_common.faults.FaultState``). The FMU classes (``fmus/``,
one port contract in ``fmus.controller``) wrap them; ``*_slave.py`` are the FMUs' pythonfmu scripts.
"""
