"""Studies: the study file, the runner of the paper's experiments and ablation, baselines, the
results model, tables, figures and the HTML report. The top wing: depends on ``infer/``,
``train/``, ``data/`` and the compiler."""
