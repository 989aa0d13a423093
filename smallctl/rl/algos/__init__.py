"""The learning algorithms: MAPPO, HAPPO, their Lagrangian forms and SMALL, and their shared parts.

``config`` names the six algorithms and holds every hyperparameter; ``mappo`` and ``happo``
are the two backbones; ``gae``, ``losses``, ``normalizer``, ``networks``, ``lagrange``,
``buffer`` and ``critics`` are the pieces they share.
"""
