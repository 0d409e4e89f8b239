"""Many runs: every controller on one motion (``comparison``), sweeps over settings and
bodies (``sweep``, ``sweep_bodies``), and the speed benchmark (``bench``).
"""
