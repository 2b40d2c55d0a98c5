"""Compiled kernels (numba) of the laws' batched fast paths.

Each module here is the compiled form of one law's batched numpy reference (the
documented form, in controllers/), imported only where its fast path is built, and held
to that reference by a test to 1e-12. The kernels are not mutated (they are decorated);
their references are.
"""
