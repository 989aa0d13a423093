"""The env ids smallctl ships. Each family's module adds its ids here."""

from smallctl.envs.registry import EnvSpec, register

register(EnvSpec(
    id="grid-random",
    description="LaMaSafe-Grid 14x14: 20 lava/water/grass hazards scattered anew every reset",
    entry_point="smallctl.envs.grid.env:GridEnv",
    batched_entry_point="smallctl.envs.grid.batched:BatchedGridEnv",
    kwargs={"layout": "random"},
    family="grid",
))
register(EnvSpec(
    id="grid-onepath",
    description="LaMaSafe-Grid 8x8: all lava but one winding safe path per agent to its ball",
    entry_point="smallctl.envs.grid.env:GridEnv",
    batched_entry_point="smallctl.envs.grid.batched:BatchedGridEnv",
    kwargs={"layout": "onepath"},
    family="grid",
))
