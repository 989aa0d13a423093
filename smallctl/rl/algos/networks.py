"""Actors and critics conditioned on the constraint embedding E_l, with orthogonal init.

Every network reads ``[x ; E_l]``: an agent's observation (actors) or the global state
(critics) concatenated with the embedding of the episode's constraint. Networks hold the
run's embedding table ``[K, D]`` as a buffer and take, instead of E_l itself, the row of
each sample's constraint in that table. The first layer ``W [x ; E_l] + b`` is computed as
``W_x x + (W_E E + b)[row]``: the same function as the concatenation, but the D-wide part is
multiplied once per constraint instead of once per sample (and, during rollouts, once per
rollout: see :meth:`ConditionedMLP.fixed`).

A network has M *members*, each with its own parameters: M = 1 for a network shared by all
agents (MAPPO's actor, the reward critic), M = n_agents for one network per agent (HAPPO's
actors, the per-agent cost critics). All members run in batched matrix products; each
member's parameters are separate tensors, so one optimiser per member (HAPPO) only ever
moves its own agent.

A recurrent net (the actor with ``--recurrent``) puts a GRU cell between its first and second
hidden layers, as rMAPPO puts one between its MLP base and its action head: the first layer
reads ``[x ; E_l]``, the GRU carries a hidden state of the same width from step to step, and
the second hidden layer and the output read the GRU's state. :meth:`ConditionedMLP.step`
advances all members by one step (rollouts); :meth:`ConditionedMLP.sequence` runs one member
over chunks of consecutive steps from each chunk's stored initial state (the update's
truncated backpropagation through time).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import gymnasium as gym
import torch
import torch.nn.functional as F
from torch import nn

from smallctl.envs.layout import InputLayout
from smallctl.rl.algos.config import OBS_NORMS
from smallctl.rl.algos.encoding import OneHotEncoder
from smallctl.rl.algos.normalizer import InputNormalizer


def orthogonal_(layer: nn.Linear, gain: float) -> nn.Linear:
    """Orthogonal weights with ``gain`` and zero bias (the PPO-family init)."""
    nn.init.orthogonal_(layer.weight, gain=gain)
    nn.init.zeros_(layer.bias)
    return layer


class CategoricalDist:
    """A categorical distribution over Discrete actions, from logits [..., n_actions]."""

    def __init__(self, logits: torch.Tensor) -> None:
        self.log_probs = logits.log_softmax(-1)

    def sample(self) -> torch.Tensor:
        """One action per batch entry (Gumbel-max with the global torch RNG)."""
        gumbel = -torch.log(-torch.log(torch.rand_like(self.log_probs)))
        return (self.log_probs + gumbel).argmax(-1)

    def mode(self) -> torch.Tensor:
        """The most likely action."""
        return self.log_probs.argmax(-1)

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        """Log-probability of integer ``actions``."""
        return self.log_probs.gather(-1, actions.unsqueeze(-1)).squeeze(-1)

    def entropy(self) -> torch.Tensor:
        """Entropy per batch entry."""
        return -(self.log_probs.exp() * self.log_probs).sum(-1)


class GaussianDist:
    """A diagonal Gaussian over Box actions: mean [..., act_dim], state-independent log-std [act_dim]."""

    def __init__(self, mean: torch.Tensor, log_std: torch.Tensor) -> None:
        self.mean = mean
        self.log_std = log_std.expand_as(mean)

    def sample(self) -> torch.Tensor:
        """One action per batch entry (global torch RNG)."""
        return self.mean + self.log_std.exp() * torch.randn_like(self.mean)

    def mode(self) -> torch.Tensor:
        """The mean."""
        return self.mean

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        """Log-density of ``actions``, summed over action dimensions."""
        z = (actions - self.mean) * torch.exp(-self.log_std)
        return (-0.5 * z**2 - self.log_std - 0.5 * math.log(2 * math.pi)).sum(-1)

    def entropy(self) -> torch.Tensor:
        """Entropy per batch entry."""
        return (self.log_std + 0.5 * math.log(2 * math.pi * math.e)).sum(-1)


ActionDist = CategoricalDist | GaussianDist


class _Member(nn.Module):
    """One member's three layers: ``[x ; E_l] -> hidden -> hidden -> out``, with a GRU cell
    after the first if ``recurrent``.

    The first layer's weight ``[W_x W_E]`` is one orthogonal matrix (gain sqrt(2), for the
    ReLU) stored as two contiguous parameters: ``l1`` (W_x and the bias) and ``l1_e`` (W_E).
    The GRU's weights are orthogonal and its biases zero (rMAPPO's init).
    """

    def __init__(
        self, in_dim: int, emb_dim: int, hidden: int, out_dim: int, out_gain: float, recurrent: bool = False
    ) -> None:
        super().__init__()
        first = orthogonal_(nn.Linear(in_dim + emb_dim, hidden), math.sqrt(2))
        self.l1 = nn.Linear(in_dim, hidden)
        with torch.no_grad():
            self.l1.weight.copy_(first.weight[:, :in_dim])
            self.l1.bias.zero_()
        self.l1_e = nn.Parameter(first.weight[:, in_dim:].detach().clone())
        self.l2 = orthogonal_(nn.Linear(hidden, hidden), math.sqrt(2))
        self.l3 = orthogonal_(nn.Linear(hidden, out_dim), out_gain)
        self.gru: nn.GRUCell | None = None
        if recurrent:
            self.gru = nn.GRUCell(hidden, hidden)
            for weight in (self.gru.weight_ih, self.gru.weight_hh):
                nn.init.orthogonal_(weight)
            for bias in (self.gru.bias_ih, self.gru.bias_hh):
                nn.init.zeros_(bias)


class ConditionedMLP(nn.Module):
    """M independent ReLU MLPs on ``[x ; E_l]``, evaluated together.

    ReLU hidden layers, as MAPPO's and HAPPO's reference implementations use by default.

    Args:
        members: M.
        in_dim: Size of x.
        embeddings: [K, D] constraint embeddings (a buffer; D may be 0).
        hidden: Width of both hidden layers.
        out_dim: Output size.
        out_gain: Orthogonal gain of the output layer (0.01 for policies, 1 for critics).
        obs_norm: One of :data:`OBS_NORMS`: how x's numeric entries are transformed before
            the first layer.
        input_norm: With ``obs_norm="running"``, the normaliser to use, for nets that read
            the same inputs and share it (the critics); by default the net makes its own.
        layout: Which entries of x are codes, one-hot encoded before the first layer (None:
            all are numbers). The first layer then reads the numeric entries, transformed by
            ``obs_norm``, followed by the one-hot features.
        recurrent: Put a GRU cell after the first hidden layer (see the module docstring);
            the net is then run with :meth:`step` and :meth:`sequence` instead of ``forward``.
    """

    def __init__(
        self,
        members: int,
        in_dim: int,
        embeddings: torch.Tensor,
        hidden: int,
        out_dim: int,
        out_gain: float,
        obs_norm: str,
        input_norm: InputNormalizer | None = None,
        layout: InputLayout | None = None,
        recurrent: bool = False,
    ) -> None:
        super().__init__()
        if obs_norm not in OBS_NORMS:
            raise ValueError(f"obs_norm must be one of {OBS_NORMS}, not {obs_norm!r}")
        if layout is not None and layout.size != in_dim:
            raise ValueError(f"the input layout is for {layout.size} entries, not {in_dim}")
        self.in_dim = in_dim
        self.hidden = hidden
        self.recurrent = recurrent
        self.obs_norm = obs_norm
        self.encoder = OneHotEncoder(layout) if layout is not None and layout.groups else None
        self.numeric_dim = self.encoder.numeric_size if self.encoder is not None else in_dim
        """How many entries of x are numbers (``obs_norm`` transforms these)."""
        first_dim = self.encoder.encoded_size if self.encoder is not None else in_dim
        self.input_norm = (input_norm or InputNormalizer(self.numeric_dim)) if obs_norm == "running" else None
        self.register_buffer("embeddings", embeddings.to(torch.float32).clone(), persistent=False)
        emb_dim = embeddings.shape[1]
        self.members = nn.ModuleList(
            _Member(first_dim, emb_dim, hidden, out_dim, out_gain, recurrent) for _ in range(members)
        )
        self._fixed_tables: torch.Tensor | None = None

    def prepare(self, x: torch.Tensor) -> torch.Tensor:
        """The parameter-free input transform: the numeric entries by ``obs_norm``, followed
        by the one-hot codes if the net has a layout. The updates apply it once per iteration
        and pass ``prepared=True``; it need not be redone per epoch."""
        numeric = x if self.encoder is None else self.encoder.numeric(x)
        if self.input_norm is not None:
            numeric = self.input_norm(numeric)
        elif self.obs_norm == "layer":
            numeric = F.layer_norm(numeric, (self.numeric_dim,))
        return numeric if self.encoder is None else torch.cat([numeric, self.encoder.one_hot(x)], dim=-1)

    def fold(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Fold raw inputs ``x`` [..., in_dim] (where ``mask``) into the running normaliser;
        a no-op unless ``obs_norm`` is "running"."""
        if self.input_norm is not None:
            self.input_norm.update(x if self.encoder is None else self.encoder.numeric(x), mask)

    def conditioning(self, member: int) -> torch.Tensor:
        """[K, H]: ``W_E E_k + b`` of member ``member`` for every constraint k, the part of its
        first layer that depends on the constraint only."""
        if self._fixed_tables is not None:
            return self._fixed_tables[member]
        m = self.members[member]
        return torch.addmm(m.l1.bias, self.embeddings, m.l1_e.T)

    @contextmanager
    def fixed(self) -> Iterator[None]:
        """A block in which the parameters do not change and nothing is differentiated (a
        rollout): every member's :meth:`conditioning` table is computed once on entry and
        reused by every forward pass inside, instead of once per pass."""
        with torch.inference_mode():
            tables = torch.stack([self.conditioning(i) for i in range(len(self.members))])
        self._fixed_tables = tables
        try:
            yield
        finally:
            self._fixed_tables = None

    @contextmanager
    def restricted(self, constraints: torch.Tensor) -> Iterator[None]:
        """A block in which rows index ``constraints`` (a subset of the table's rows) instead of
        the whole table, so every :meth:`conditioning` table is computed for those constraints
        only. An update uses it with the constraints its rollout saw: the training split's, a
        fraction of a table that also holds the evaluation split's."""
        table = self.embeddings
        self.embeddings = table.index_select(0, constraints)
        try:
            yield
        finally:
            self.embeddings = table

    def forward(
        self, x: torch.Tensor, rows: torch.Tensor, member: int | None = None, *, prepared: bool = False
    ) -> torch.Tensor:
        """Outputs [M, n, out] for x [M, n, in_dim] and rows [M, n] (all members), or
        [n, out] for x [n, in_dim], rows [n] when ``member`` picks one (feedforward nets only)."""
        if self.recurrent:
            raise ValueError(
                "a recurrent net runs step by step (step) or over chunks (sequence), not as a feedforward net"
            )
        if not prepared:
            x = self.prepare(x)
        if member is not None:
            return self._one(member, x, rows)
        if len(self.members) == 1:
            return self._one(0, x[0], rows[0]).unsqueeze(0)
        return self._all(x, rows)

    def _one(self, member: int, x: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        """One member on x [n, in_dim] (plain matrix products)."""
        return self._head_one(member, self._first_one(member, x, rows))

    def _first_one(self, member: int, x: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        """One member's first hidden layer [n, H] on x [n, in_dim]. The ReLUs work in place:
        no layer's backward needs its pre-activation output."""
        m = self.members[member]
        return torch.relu_(torch.addmm(self.conditioning(member).index_select(0, rows), x, m.l1.weight.T))

    def _head_one(self, member: int, h: torch.Tensor) -> torch.Tensor:
        """One member's second hidden layer and output on h [n, H]."""
        m = self.members[member]
        h = torch.relu_(torch.addmm(m.l2.bias, h, m.l2.weight.T))
        return torch.addmm(m.l3.bias, h, m.l3.weight.T)

    def _all(self, x: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        """Every member at once on x [M, n, in_dim] (batched matrix products)."""
        return self._head_all(self._first_all(x, rows))

    def _first_all(self, x: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        """Every member's first hidden layer [M, n, H] on x [M, n, in_dim]."""
        members = list(self.members)
        m, n = rows.shape
        if self._fixed_tables is not None:
            per_constraint = self._fixed_tables
        else:
            w_e, b = (
                torch.stack([c.l1_e for c in members]),
                torch.stack([c.l1.bias for c in members]),
            )  # [M, H, D], [M, H]
            per_constraint = torch.baddbmm(
                b.unsqueeze(1), self.embeddings.expand(m, -1, -1), w_e.transpose(1, 2)
            )  # [M, K, H]
        k, hidden = per_constraint.shape[1], per_constraint.shape[2]
        offsets = torch.arange(m, device=rows.device).unsqueeze(1) * k
        conditioning = (
            per_constraint.reshape(m * k, hidden).index_select(0, (rows + offsets).reshape(-1)).reshape(m, n, hidden)
        )
        return torch.relu_(torch.baddbmm(conditioning, x, torch.stack([c.l1.weight for c in members]).transpose(1, 2)))

    def _head_all(self, h: torch.Tensor) -> torch.Tensor:
        """Every member's second hidden layer and output on h [M, n, H]."""
        members = list(self.members)
        h = torch.relu_(
            torch.baddbmm(
                torch.stack([c.l2.bias for c in members]).unsqueeze(1),
                h,
                torch.stack([c.l2.weight for c in members]).transpose(1, 2),
            )
        )
        return torch.baddbmm(
            torch.stack([c.l3.bias for c in members]).unsqueeze(1),
            h,
            torch.stack([c.l3.weight for c in members]).transpose(1, 2),
        )

    def step(
        self, x: torch.Tensor, rows: torch.Tensor, hidden: torch.Tensor, *, prepared: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One step of a recurrent net: outputs [M, n, out] and the next hidden states [M, n, H]
        for x [M, n, in_dim], rows [M, n] and the hidden states [M, n, H] before the step."""
        if not prepared:
            x = self.prepare(x)
        if len(self.members) == 1:
            h = self._gru(0, self._first_one(0, x[0], rows[0]), hidden[0])
            return self._head_one(0, h).unsqueeze(0), h.unsqueeze(0)
        first = self._first_all(x, rows)
        h = torch.stack([self._gru(m, first[m], hidden[m]) for m in range(len(self.members))])
        return self._head_all(h), h

    def sequence(
        self,
        member: int,
        x: torch.Tensor,
        rows: torch.Tensor,
        hidden: torch.Tensor,
        resets: torch.Tensor,
        *,
        prepared: bool = False,
    ) -> torch.Tensor:
        """Outputs [L, S, out] of one member of a recurrent net over S sequences of L steps:
        x [L, S, in_dim], rows [L, S], ``hidden`` [S, H] the state before each sequence's
        first step, and ``resets`` [L, S] where the state is zeroed before the step (an
        episode ended with the step before)."""
        if not prepared:
            x = self.prepare(x)
        length, sequences = rows.shape
        first = self._first_one(member, x.reshape(length * sequences, -1), rows.reshape(-1)).reshape(
            length, sequences, -1
        )
        states, h = [], hidden
        for t, reset in enumerate(resets.any(1).tolist()):
            h = self._gru(member, first[t], torch.where(resets[t].unsqueeze(-1), 0.0, h) if reset else h)
            states.append(h)
        return self._head_one(member, torch.cat(states)).reshape(length, sequences, -1)

    def _gru(self, member: int, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """One step of member ``member``'s GRU cell: the state after h [n, H] given x [n, H]."""
        gru = self.members[member].gru
        return torch.gru_cell(x, h, gru.weight_ih, gru.weight_hh, gru.bias_ih, gru.bias_hh)


class Actor(nn.Module):
    """The policy: Categorical for Discrete actions, Gaussian with a state-independent
    log-std for Box actions.

    Args:
        members: 1 for one actor shared by all agents (MAPPO), n_agents for one per agent (HAPPO).
        n_agents: N; agent ``i`` uses member ``i`` when members == n_agents, else member 0.
        obs_dim: Size of one agent's observation.
        action_space: One agent's action space (Discrete or Box).
        embeddings: [K, D] constraint embeddings.
        hidden: Hidden width.
        obs_norm: One of :data:`OBS_NORMS`.
        log_std_init: Initial log-std of Box actions.
        layout: Which observation entries are codes to one-hot encode (the env's ``obs_layout``).
        recurrent: Give every member a GRU cell (see the module docstring): the actor then
            keeps a hidden state [hidden] per env and agent, which :meth:`act` takes and returns.
    """

    def __init__(
        self,
        *,
        members: int,
        n_agents: int,
        obs_dim: int,
        action_space: gym.Space,
        embeddings: torch.Tensor,
        hidden: int,
        obs_norm: str,
        log_std_init: float,
        layout: InputLayout | None = None,
        recurrent: bool = False,
    ) -> None:
        super().__init__()
        if members not in (1, n_agents):
            raise ValueError(f"an actor has 1 or n_agents members, not {members}")
        self.n_agents = n_agents
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        if self.discrete:
            out_dim = int(action_space.n)
        elif isinstance(action_space, gym.spaces.Box) and len(action_space.shape) == 1:
            out_dim = int(action_space.shape[0])
            self.register_buffer("low", torch.as_tensor(action_space.low, dtype=torch.float32))
            self.register_buffer("high", torch.as_tensor(action_space.high, dtype=torch.float32))
        else:
            raise ValueError(f"unsupported action space {action_space}: use Discrete or a 1-D Box")
        self.net = ConditionedMLP(
            members, obs_dim, embeddings, hidden, out_dim, 0.01, obs_norm, layout=layout, recurrent=recurrent
        )
        self.log_std = (
            nn.ParameterList(nn.Parameter(torch.full((out_dim,), log_std_init)) for _ in range(members))
            if not self.discrete
            else None
        )

    @property
    def members(self) -> int:
        """How many separate actors this holds."""
        return len(self.net.members)

    @property
    def recurrent(self) -> bool:
        """Whether the actor has a GRU and a hidden state."""
        return self.net.recurrent

    def initial_hidden(self, n: int) -> torch.Tensor | None:
        """The hidden states [n, N, hidden] at the start of an episode (zeros), or None for a
        feedforward actor."""
        return torch.zeros(n, self.n_agents, self.net.hidden) if self.recurrent else None

    def member_parameters(self, member: int) -> list[nn.Parameter]:
        """The parameters of one member (for its own optimiser)."""
        params = list(self.net.members[member].parameters())
        if self.log_std is not None:
            params.append(self.log_std[member])
        return params

    def _dist(self, out: torch.Tensor, log_std: torch.Tensor | None) -> ActionDist:
        return CategoricalDist(out) if self.discrete else GaussianDist(out, log_std)

    def dist_agents(self, obs: torch.Tensor, rows: torch.Tensor, *, prepared: bool = False) -> ActionDist:
        """The action distribution of every agent: obs [n, N, obs_dim], rows [n] -> batch shape [n, N].
        ``prepared``: obs already went through ``net.prepare``."""
        n, agents, _ = obs.shape
        if self.members == 1:
            out = self.net(
                obs.reshape(1, n * agents, -1),
                rows.unsqueeze(1).expand(n, agents).reshape(1, n * agents),
                prepared=prepared,
            )
            out = out[0].reshape(n, agents, -1)
            log_std = self.log_std[0] if self.log_std is not None else None
        else:
            out = self.net(obs.transpose(0, 1), rows.unsqueeze(0).expand(agents, -1), prepared=prepared).transpose(0, 1)
            log_std = torch.stack(list(self.log_std)) if self.log_std is not None else None
        return self._dist(out, log_std)

    def dist_member(self, member: int, obs: torch.Tensor, rows: torch.Tensor, *, prepared: bool = False) -> ActionDist:
        """The action distribution of one member on obs [n, obs_dim], rows [n] -> batch shape [n]."""
        out = self.net(obs, rows, member=member, prepared=prepared)
        return self._dist(out, self.log_std[member] if self.log_std is not None else None)

    def dist_sequence(
        self,
        member: int,
        obs: torch.Tensor,
        rows: torch.Tensor,
        hidden: torch.Tensor,
        resets: torch.Tensor,
        *,
        prepared: bool = False,
    ) -> ActionDist:
        """The action distribution of one member of a recurrent actor over S sequences of L
        steps -> batch shape [L, S] (see :meth:`ConditionedMLP.sequence` for the arguments)."""
        out = self.net.sequence(member, obs, rows, hidden, resets, prepared=prepared)
        return self._dist(out, self.log_std[member] if self.log_std is not None else None)

    def _step_agents(
        self, obs: torch.Tensor, rows: torch.Tensor, hidden: torch.Tensor
    ) -> tuple[ActionDist, torch.Tensor]:
        """One step of a recurrent actor for every agent: obs [n, N, obs_dim], rows [n], hidden
        [n, N, H] -> the distribution (batch shape [n, N]) and the next hidden states [n, N, H]."""
        n, agents, _ = obs.shape
        if self.members == 1:
            out, hidden = self.net.step(
                obs.reshape(1, n * agents, -1),
                rows.unsqueeze(1).expand(n, agents).reshape(1, n * agents),
                hidden.reshape(1, n * agents, -1),
            )
            out, hidden = out[0].reshape(n, agents, -1), hidden[0].reshape(n, agents, -1)
            log_std = self.log_std[0] if self.log_std is not None else None
        else:
            out, hidden = self.net.step(
                obs.transpose(0, 1), rows.unsqueeze(0).expand(agents, -1), hidden.transpose(0, 1)
            )
            out, hidden = out.transpose(0, 1), hidden.transpose(0, 1)
            log_std = torch.stack(list(self.log_std)) if self.log_std is not None else None
        return self._dist(out, log_std), hidden

    def act(
        self, obs: torch.Tensor, rows: torch.Tensor, deterministic: bool = False, *, hidden: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """Actions [n, N] (or [n, N, act_dim]), their log-probabilities [n, N] and the next
        hidden states [n, N, H] (None for a feedforward actor).

        A recurrent actor needs ``hidden``, the states before this step (:meth:`initial_hidden`
        at an episode's start). Sampled unless ``deterministic`` (then the mode: argmax or
        mean). Box actions are returned unclipped, as sampled; :meth:`to_env` clips them to the
        space's bounds.
        """
        if self.recurrent:
            if hidden is None:
                raise ValueError(
                    "a recurrent actor acts from a hidden state: pass hidden (initial_hidden at an episode's start)"
                )
            dist, hidden = self._step_agents(obs, rows, hidden)
        else:
            dist = self.dist_agents(obs, rows)
        actions = dist.mode() if deterministic else dist.sample()
        return actions, dist.log_prob(actions), hidden

    def to_env(self, actions: torch.Tensor) -> torch.Tensor:
        """Actions as the env takes them: Box actions clipped into the space."""
        return actions if self.discrete else torch.maximum(torch.minimum(actions, self.high), self.low)


def shared_input_forward(nets: Sequence[ConditionedMLP], x: torch.Tensor, rows: torch.Tensor) -> list[torch.Tensor]:
    """Every member of every net in ``nets`` on the same prepared input x [n, in_dim] with
    constraint rows [n]: one [M_i, n, out] per net.

    The nets must share their embeddings, input size and widths (the critics of one run, which
    all read the global state). Because the input is shared, the first layers of all members
    are one matrix product ``x [W_1; ...; W_M]^T`` (and their conditioning tables another), a
    wider product that runs faster than one per member; the hidden layers are batched products.
    """
    members = [m for net in nets for m in net.members]
    n, hidden = x.shape[0], members[0].l2.weight.shape[0]
    tables = torch.addmm(
        torch.cat([m.l1.bias for m in members]), nets[0].embeddings, torch.cat([m.l1_e for m in members]).T
    )  # [K, M * H]
    h = torch.relu_(
        torch.addmm(tables.index_select(0, rows), x, torch.cat([m.l1.weight for m in members]).T)
    )  # [n, M * H]
    h = h.reshape(n, len(members), hidden).transpose(0, 1)  # [M, n, H]
    h = torch.relu_(
        torch.baddbmm(
            torch.stack([m.l2.bias for m in members]).unsqueeze(1),
            h,
            torch.stack([m.l2.weight for m in members]).transpose(1, 2),
        )
    )
    out = torch.baddbmm(
        torch.stack([m.l3.bias for m in members]).unsqueeze(1),
        h,
        torch.stack([m.l3.weight for m in members]).transpose(1, 2),
    )
    return list(out.split([len(net.members) for net in nets]))


class Critic(nn.Module):
    """State values V(s, E_l): one output per member (1 for the reward critic, N for the
    per-agent cost critics V_c^i).

    Args:
        members: How many separate value functions.
        state_dim: Size of the global state.
        embeddings: [K, D] constraint embeddings.
        hidden: Hidden width.
        obs_norm: One of :data:`OBS_NORMS`.
        input_norm: A running state normaliser shared with other critics (see :class:`ConditionedMLP`).
    """

    def __init__(
        self,
        *,
        members: int,
        state_dim: int,
        embeddings: torch.Tensor,
        hidden: int,
        obs_norm: str,
        input_norm: InputNormalizer | None = None,
    ) -> None:
        super().__init__()
        self.net = ConditionedMLP(members, state_dim, embeddings, hidden, 1, 1.0, obs_norm, input_norm)

    def forward(self, state: torch.Tensor, rows: torch.Tensor, *, prepared: bool = False) -> torch.Tensor:
        """Normalised values [n, M] of states [n, state_dim] with constraint rows [n]."""
        return critic_values([self], state if prepared else self.net.prepare(state), rows)[0]


def critic_values(critics: Sequence[Critic], state: torch.Tensor, rows: torch.Tensor) -> list[torch.Tensor]:
    """Normalised values [n, M_i] of each critic on prepared states [n, state_dim] with rows
    [n], in one :func:`shared_input_forward` pass (the reward and cost critics together)."""
    return [out[..., 0].transpose(0, 1) for out in shared_input_forward([c.net for c in critics], state, rows)]
