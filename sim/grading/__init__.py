"""Grading: a law scored on its scenario and hidden variants, run in a process apart.

- ``remote``: the law process (``LawProcess``) and the judge's side of the law contract
  (``RemoteLaw``), with the process's limits (``Limits``);
- ``worker``: the law process itself (standard library, numpy and MuJoCo only), and
  its system-call allowlist;
- ``sandbox``: the launcher that starts it in namespaces of its own, under another uid,
  in a root holding only the system, Python, numpy, MuJoCo and the law (the threat
  model: docs/threat-model.md);
- ``variants``: the hidden variants, drawn with a seed from ranges per exercise;
- ``grade``: ``testbed grade``: the scenario read once, the runs, the score, each
  submission of a folder judged in a process of its own;
- ``outputs``: what a grade prints and writes (the table, the worst variants' files);
- ``gradescope``: Gradescope's results.json of a grade;
- ``text``: law-supplied strings made one quoted, printable, capped line;
- ``cli``: the ``testbed grade`` subcommand.
"""
