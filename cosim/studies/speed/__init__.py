"""Benchmarks: the breakdown of ``python -m cosim.bench`` (``breakdown``), the plant against pythonfmu's floor
(``plant_speed``, its do-nothing slave ``floor_slave``), the plant in a C host (``c_host_speed``) and FTMPC's
problem posed for IPOPT (``ipopt_reference``)."""
