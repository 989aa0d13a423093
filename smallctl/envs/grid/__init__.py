"""LaMaSafe-Grid: multi-agent ball finding on a minigrid-style world under language constraints.

Modules, each with one job:

* ``world``: tile/object/colour vocabulary, directions and the view geometry tables;
* ``layouts``: hand-made ``Layout`` objects and the random / one-path generators (with the
  reachability check and the one-path route figures);
* ``constraints``: the built-in default constraints;
* ``descriptions``: the description vocabulary, the rule-based descriptor and the raw text;
* ``render``: the RGB renderer;
* ``rules``: ``GridRules``, the step rules on [B, N] numpy arrays, which both forms run;
* ``env``: ``GridEnv``, the PettingZoo ParallelEnv (ids ``grid-random`` / ``grid-onepath``),
  the rules with one env;
* ``batched``: ``BatchedGridEnv``, the rules on B envs with autoreset, for the trainer;
* ``scripted``: the shortest-path scripted policy behind ``GridEnv.scripted_actions``.

Make the env by id: ``smallctl.envs.make("grid-onepath", n_agents=2)``.
"""
