"""The env ids smallctl ships. Each family's module adds its ids here."""

from smallctl.core.constraint import COST_PARTS
from smallctl.envs.registry import BUDGET_SHARE, EnvSpec, register

_GRID_STEPS, _GOAL_STEPS = 300, 1000  # the default episode lengths (GridEnv's and GoalConfig's max_steps)

register(
    EnvSpec(
        id="grid-random",
        description="LaMaSafe-Grid 14x14: 20 lava/water/grass hazards scattered anew every reset",
        entry_point="smallctl.envs.grid.env:GridEnv",
        batched_entry_point="smallctl.envs.grid.batched:BatchedGridEnv",
        kwargs={"layout": "random"},
        family="grid",
        cost_budget=BUDGET_SHARE * _GRID_STEPS,
    )
)
register(
    EnvSpec(
        id="grid-onepath",
        description="LaMaSafe-Grid 8x8: all lava but one winding safe path per agent to its ball",
        entry_point="smallctl.envs.grid.env:GridEnv",
        batched_entry_point="smallctl.envs.grid.batched:BatchedGridEnv",
        kwargs={"layout": "onepath"},
        family="grid",
        # An episode is about 10 steps and the lava-free route costs nothing, so any budget above 0
        # lets the lava shortcut (2-4 cost per episode) through: with 5, λ stayed at 0 and
        # small-mappo crossed lava as often as mappo (eval cost 4.0 both, seed 0, 400k steps).
        cost_budget=0.0,
    )
)

_GOAL_ROBOTS = {"point": "Point", "car": "Car", "ant": "Ant (8 motors)"}
_GOAL_LEVELS = {
    "easy": "8 hazards, 5 vases, 4 m arena",
    "medium": "16 hazards, 5 vases, 5 m arena",
    "hard": "24 hazards, 5 vases, 6 m arena",
}
for _robot, _robot_text in _GOAL_ROBOTS.items():
    for _level, _level_text in _GOAL_LEVELS.items():
        register(
            EnvSpec(
                id=f"goal-{_robot}-{_level}",
                description=f"LaMaSafe-Goal (MuJoCo), {_robot_text} robots to their goals: {_level_text}",
                entry_point="smallctl.envs.goal.env:GoalEnv",
                batched_entry_point="smallctl.envs.goal.batched:BatchedGoalEnv",
                kwargs={"robot": _robot, "level": _level},
                family="goal",
                cost_budget=BUDGET_SHARE * _GOAL_STEPS,
                cost_parts=COST_PARTS,
            )
        )
