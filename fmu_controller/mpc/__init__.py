"""The tube MPC (FTMPC, the paper's MPC, the all-actuator MPC by settings): the law (``tube_mpc``), its
prediction model (``lateral``), the tube (``tube``), the steady-state trims (``trim``) and the condensed QP
(``qp``); docs/ftmpc.md."""
