"""Sweeps: a grid of training runs (envs × algos × seeds × cost variants × agent counts).

A sweep is described by a TOML file (:mod:`smallctl.sweep.spec`), expanded into runs with
deterministic keys (:mod:`smallctl.sweep.plan`), and executed run by run, each in its own
subprocess (:mod:`smallctl.sweep.worker`), by local processes or Ray tasks
(:mod:`smallctl.sweep.executors`). The scheduler (:mod:`smallctl.sweep.scheduler`) records
each run's state in ``workspace/sweeps/<name>/sweep.json`` (:mod:`smallctl.sweep.state`), so
rerunning a sweep skips complete runs and resumes interrupted or failed ones from their
checkpoints. :mod:`smallctl.sweep.display` draws the live progress table.
"""
