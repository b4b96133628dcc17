"""The Python API of a run: ``run_case`` (``case_run``: a case once per controller, with its twins, in
memory), a run's files (``results``: written into a folder, read back), the in-process closed loop of plant and
controller without FMUs (``closed_loop``) and the comparison of two results folders (``compare``)."""
