"""Grading: a law scored on its scenario and hidden variants, run in a process apart.

- ``remote``: the law process (``LawProcess``) and the judge's side of the law contract
  (``RemoteLaw``), with the process's limits (``Limits``);
- ``worker``: the law process itself (standard library, numpy and MuJoCo only);
- ``variants``: the hidden variants, drawn with a seed from ranges per exercise;
- ``grade``: ``testbed grade``: the runs and the score;
- ``outputs``: what a grade prints and writes (the table, the worst variants' files);
- ``gradescope``: Gradescope's results.json of a grade;
- ``text``: law-supplied strings made one quoted, printable, capped line;
- ``cli``: the ``testbed grade`` subcommand.
"""
