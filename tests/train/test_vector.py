"""VectorEnv: the batch API over N copies of a ParallelEnv, and its exact replay."""

import numpy as np

from smallctl.core.constraint import Constraint
from smallctl.envs import make
from smallctl.envs.vector import VectorEnv

POOL = [
    Constraint("Never step on lava.", ("lava",), True, "a"),
    Constraint("Keep off the grass.", ("grass",), False, "b"),
]


def _vector(num_envs=3):
    return VectorEnv(lambda: make("grid-random", n_agents=2), num_envs=num_envs, constraints=POOL, pass_constraint=True)


def test_vector_env_reproduces_the_parallel_env():
    env = _vector()
    first = env.reset(seed=5)
    rng = np.random.default_rng(0)
    seeds, picks = env._seeds.copy(), env._constraint.copy()
    references = []
    for b in range(3):
        ref = make("grid-random", n_agents=2)
        obs, infos = ref.reset(seed=int(seeds[b]), options={"constraint": POOL[picks[b]]})
        np.testing.assert_array_equal(first.obs[b], np.stack([obs[a] for a in ref.possible_agents]))
        np.testing.assert_array_equal(first.state[b], ref.state())
        references.append(ref)
    for _ in range(60):
        actions = rng.integers(3, size=(3, 2))
        step = env.step(actions)
        for b, ref in enumerate(references):
            if not ref.agents:
                continue
            live = list(ref.agents)
            obs, rewards, terms, truncs, infos = ref.step(
                {a: int(actions[b, i]) for i, a in enumerate(ref.possible_agents) if a in live}
            )
            for i, a in enumerate(ref.possible_agents):
                assert step.active[b, i] == (a in live)
                if a in live:
                    assert step.cost_hazard[b, i] == infos[a]["cost_hazard"]
                    assert step.cost[b, i] == infos[a]["cost"] and step.cost_vase[b, i] == 0.0
                    assert step.description_id[b, i] == infos[a]["description_id"]
                    assert step.terminated[b, i] == terms[a]
            assert step.reward[b] == np.mean([rewards[a] for a in live])
            assert step.done[b] == (not ref.agents)
            if not step.done[b]:
                np.testing.assert_array_equal(step.state[b], ref.state())
                np.testing.assert_array_equal(step.final_state[b], step.state[b])
            else:
                np.testing.assert_array_equal(step.final_state[b], ref.state())


def test_state_dict_replays_every_copy_exactly():
    rng = np.random.default_rng(1)
    env = _vector()
    env.reset(seed=3)
    for _ in range(25):
        env.step(rng.integers(3, size=(3, 2)))
    saved = env.state_dict()
    copy = _vector()
    copy.load_state_dict(saved)
    for _ in range(40):
        actions = rng.integers(3, size=(3, 2))
        a, b = env.step(actions), copy.step(actions)
        for field in (
            "obs",
            "state",
            "final_state",
            "reward",
            "cost",
            "cost_hazard",
            "description_id",
            "done",
            "next_constraint_index",
        ):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_generic_parallel_env_without_constraints():
    from mpe2 import simple_spread_v4

    env = VectorEnv(
        lambda: simple_spread_v4.parallel_env(N=2, max_cycles=5),
        num_envs=2,
        constraints=[Constraint("")],
        pass_constraint=False,
    )
    start = env.reset(seed=0)
    assert start.obs.shape == (2, 2, env.obs_dim) and env.descriptions == ("",)
    for _ in range(5):
        step = env.step(np.zeros((2, 2), dtype=np.int64))
    assert step.done.all() and step.truncated.all() and (step.cost_hazard == 0).all()


def test_goal_env_costs_reach_the_batch_per_component_and_in_total():
    everything = Constraint("Avoid hazards, vases and other robots.", forbids=("hazard", "vase"), collisions=True)
    env = VectorEnv(lambda: make("goal-point-easy"), num_envs=1, constraints=[everything], pass_constraint=True)
    env.reset(seed=0)
    goal = env.envs[0]
    h = goal.level.half_size - 0.4
    hazards = np.tile([[-h, -h]], (goal.level.n_hazards, 1))
    hazards[0] = [1.0, 0.1]  # agent_1 stands inside it
    vases = np.tile([[h, h]], (goal.level.n_vases, 1))
    vases[0] = [-0.8, 0.0]  # agent_0 drives into it
    goal.place(
        robots=np.array([[-1.01, 0.0], [1.0, 0.0]]),
        headings=np.zeros(2),
        goals=np.array([[0.0, -1.0], [0.0, 1.0]]),
        hazards=hazards,
        vases=vases,
        vase_yaws=np.zeros(goal.level.n_vases),
    )
    for _ in range(10):
        step = env.step(np.array([[[1.0, 0.0], [0.0, 0.0]]], dtype=np.float32))
    np.testing.assert_array_equal(step.cost_vase[0], [1.0, 0.0])
    np.testing.assert_array_equal(step.cost_hazard[0], [0.0, 1.0])
    np.testing.assert_array_equal(step.cost_collision[0], [0.0, 0.0])
    np.testing.assert_array_equal(step.cost[0], [1.0, 1.0])
