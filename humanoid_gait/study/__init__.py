"""Parameter studies and controller tuning over the in-process runner (docs/studies.md):

    spec.py      the study file and its trials (grid, random, Latin hypercube over any config key)
    trial.py     one trial in a worker: its config, the run, the flat result row (never raises)
    engines.py   where trials run: a local process pool (default) or Ray
    store.py     the results directory: part files and a journal while it runs, one Parquet table
    progress.py  trials done, failed, ETA on stderr
    sweep.py     `humanoid-gait sweep`;  tune.py `humanoid-gait tune` (Optuna)
    report.py    `humanoid-gait study-report`: heat maps, Pareto front, history, summary
    graph.py     the ROS graph (bringup) for every K-th trial, as an option
    toy.py       cheap evaluators to check the machinery (a quadratic of two config keys)

Ray, Optuna and pyarrow are imported only by the commands that use them.
"""
