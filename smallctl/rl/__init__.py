"""The learners: MAPPO/HAPPO and their Lagrangian forms (``algos``) and the training loop that
rolls out batched envs and updates them (``train``)."""
