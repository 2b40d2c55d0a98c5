"""Grading: a law scored on its scenario and hidden variants, run in a process apart.

- ``remote``: the law process (``LawProcess``) and the judge's side of the law contract
  (``RemoteLaw``), with the process's limits (``Limits``);
- ``worker``: the law process itself (standard library, numpy and MuJoCo only);
- ``variants``: the hidden variants, drawn with a seed from ranges per exercise;
- ``grade``: ``testbed grade``: the runs, the score, the outputs;
- ``cli``: the ``testbed grade`` subcommand.
"""
