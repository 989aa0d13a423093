"""play_to_end: the team return, the cost sums and the step hook, on a scripted two-step env."""

from smallctl.envs.episode import play_to_end


class TwoStepEnv:
    """Two agents for one step, then agent_1 alone for one more; rewards and costs fixed."""

    def __init__(self) -> None:
        self.agents = ["agent_0", "agent_1"]
        self.t = 0

    def step(self, actions):
        assert set(actions) == set(self.agents)
        self.t += 1
        if self.t == 1:
            rewards = {"agent_0": 1.0, "agent_1": 3.0}
            infos = {"agent_0": {"cost": 1.0, "cost_hazard": 1.0, "text": "x"}, "agent_1": {"cost": 0.0}}
            self.agents = ["agent_1"]
        else:
            rewards = {"agent_1": 0.5}
            infos = {"agent_1": {"cost": 2.0, "cost_collision": 2.0}}
            self.agents = []
        return {}, rewards, {}, {}, infos


def test_the_episode_is_totalled_as_evaluation_counts_it():
    env = TwoStepEnv()
    seen = []
    totals = play_to_end(env, lambda: {agent: 0 for agent in env.agents}, seen.append)
    assert totals.reward == 2.0 + 0.5  # per step, the mean over the agents that acted
    assert totals.costs == {"cost": 3.0, "cost_hazard": 1.0, "cost_collision": 2.0}
    assert totals.cost == 3.0
    assert totals.parts == {"cost_hazard": 1.0, "cost_collision": 2.0}
    assert totals.length == 2
    assert [sorted(infos) for infos in seen] == [["agent_0", "agent_1"], ["agent_1"]]


def test_an_env_without_costs_totals_zero_cost():
    env = TwoStepEnv()
    env.agents = []
    totals = play_to_end(env, dict)
    assert (totals.reward, totals.cost, totals.parts, totals.length) == (0.0, 0.0, {}, 0)
