"""``testbed bench``: each figure a ratio against a bare ``mj_step`` loop measured in the same run.

Timings are interleaved (bare, measured, bare, measured, ...) and repeated; each figure is
the median over rounds (the environments' overheads and the vector speedups: the median
of the per-round differences or ratios). It is a measurement, not a test: ``testbed
bench`` exits 0 whether or not a target is met, and prints each figure beside its target.

One module per area:

- ``timing``: the Figure record, the interleaved timings, the machine they ran on;
- ``stepping``: the one stepping loop's step against a bare mj_step, realtime factors,
  the cost of the rerun recording;
- ``envs``: the gymnasium environments' step overhead and the native vector envs;
- ``sweeps``: ``testbed sweep`` (pool, Ray) and many episodes in one batch (sim.batched);
- ``symbolic``: the sympy derivation, cold and from its cache;
- ``grading``: ``testbed grade``'s round trip, a grade's time, a class's;
- ``suite``: every figure of the benchmark, its optional peers, the printed table.
"""
