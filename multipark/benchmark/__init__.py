"""``multipark benchmark``: the paper's Tables I–V on our data, resumable per run and per table.

- :mod:`~multipark.benchmark.spec` — the benchmark YAML: budget, test data, runs, tables;
- :mod:`~multipark.benchmark.runs` — a run's effective training config, and runs sharing one;
- :mod:`~multipark.benchmark.layout` — where everything lives under the output folder;
- :mod:`~multipark.benchmark.eval_sets` — the fixed test suites and the DLP scenes;
- :mod:`~multipark.benchmark.runner` — train, plan and score each run, skipping what is done;
- :mod:`~multipark.benchmark.closed_loop` — the listed runs driven in closed loop, and their scores;
- :mod:`~multipark.benchmark.timing` — Table II, inference time of the AR models;
- :mod:`~multipark.benchmark.tables` — Tables I–V from the metric files (Markdown and CSV);
- :mod:`~multipark.benchmark.figure` — the same scenes planned by every method of Table I;
- :mod:`~multipark.benchmark.report` — ``results.md``: command, machine, data, seeds, budget, tables;
- :mod:`~multipark.benchmark.closed_loop_report` — its "Closed loop" section;
- :mod:`~multipark.benchmark.pipeline` — one call, top to bottom.
"""
