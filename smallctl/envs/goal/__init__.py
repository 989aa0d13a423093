"""LaMaSafe-Goal: Point, Car and Ant robots on MuJoCo, made by id as ``goal-{robot}-{level}``.

Importing this package does not import MuJoCo; :mod:`smallctl.envs.goal.env` does.
"""
