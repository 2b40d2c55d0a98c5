"""Laws written as a user writes them (the sim.law contract, numpy and mujoco only).

Each module holds correct laws computed another way than controllers/, and wrong laws
that a student could write; tests/test_wrong_laws.py runs them all through the testbed.
"""
