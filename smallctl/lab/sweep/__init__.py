"""Sweeps: a grid of training runs (envs × algos × seeds × cost variants × agent counts).

A sweep is described by a TOML file (:mod:`smallctl.lab.sweep.spec`), expanded into runs with
deterministic keys (:mod:`smallctl.lab.sweep.plan`), and executed run by run, each in its own
subprocess (:mod:`smallctl.lab.sweep.worker`), by local processes or Ray tasks
(:mod:`smallctl.lab.sweep.executors`). The scheduler (:mod:`smallctl.lab.sweep.scheduler`) records
each run's state in ``workspace/sweeps/<name>/sweep.json`` (:mod:`smallctl.lab.sweep.state`), so
rerunning a sweep skips complete runs and resumes interrupted or failed ones from their
checkpoints. :mod:`smallctl.lab.sweep.display` draws the live progress table.
"""
