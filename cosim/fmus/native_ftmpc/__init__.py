"""The numerics of a Python-free FTMPC (issue 30): every CasADi Function the Python law evaluates in a
sample, generated as one C library by CasADi's code generation, DAQP (``third_party/daqp``) as its QP
solver.

* :mod:`.codegen`: the build options (the structure fixed at build time), the Python law they make, the
  Functions taken from it (the very objects the law evaluates) and the C they are generated into;
* :mod:`.condensing`: the condensed QP's matrices as a CasADi Function (the Python law builds them with
  numpy, :func:`fmu_controller.mpc.qp.condense`; this is the same arithmetic on SX, checked against it);
* :mod:`.build`: compiling the library (gcc, MinGW-w64), loading it with ctypes, the C driver used under
  Wine and for timing.

docs/native_ftmpc.md: what a native FTMPC needs beyond these numerics.
"""
