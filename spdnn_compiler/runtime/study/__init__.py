"""Studies, the top wing (depends on ``infer/``, ``train/``, ``data/`` and the compiler).

- ``studyfile``: the study file (validated like a spec; run and spec names checked);
- ``runs``, ``runner``, ``ablation_runs``: training and evaluating every run (reused only when
  unchanged), the fair ablation (parts with every seed, voting, warm start and its cost);
- ``baselines``, ``measures``, ``examples``: priors and stereo with per-image metrics, costs and
  speeds, example images;
- ``results``: the typed ``results.json`` (:class:`~.results.StudyResults`), read once;
- ``stats``, ``claims``: paired bootstrap intervals, sign-flip tests, the verdict rule, the
  paper's claims;
- ``tablemodel``, ``tables``, ``ablation``, ``convergence``: one table model, every table built
  once, rendered as text (``tables.txt``) and as HTML;
- ``report``, ``pictures``, ``charts``, ``figures``: the self-contained HTML report.
"""
