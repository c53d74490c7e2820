"""The recurrent DQN (paper III-B): an LSTM action-value function over the episode's observations.

Q(o_0..o_t, a) for the actions a of an :class:`~evoplan_cli.timing.actions.ActionSpace` (the paper's
six acceleration reductions): the observation is normalised with a fixed
mean and standard deviation (buffers of the network, saved with it), encoded, passed through an
LSTM that carries the history of the transfer, and mapped to six action values.

Training replays whole episodes (zero initial LSTM state, no burn-in needed) and regresses on
double-DQN n-step targets:

    y_t = sum_{i<n} gamma^i r_{t+i} + gamma^n Q_target(o_{t+n}, argmax_a Q_online(o_{t+n}, a))

(the bootstrap term only while t+n is inside the episode), with the Huber loss over the valid steps.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from evoplan_cli.recipe import TrainSection
from evoplan_cli.timing.actions import ActionSpace


class QNetwork(nn.Module):
    """normalise -> Linear + ReLU -> LSTM; head on [LSTM output, encoding] -> one value per action.

    The encoding of the current observation also bypasses the LSTM to the head, so what is read now
    (a force, a previewed shear) acts on the action values directly while the LSTM carries the history.

    ``action_blocks`` > 0: the observation ends with that many blocks of one value per action (the
    plan preview: the shear predicted for each action). The head is then shared by the actions: it
    scores action a from the shared features, a's own preview values and a's scale, so whatever it
    learns about one action's predicted shear holds for every action. Each block is normalised with
    one mean and deviation for all its actions, to keep them comparable.
    """

    def __init__(self, n_features: int, hidden_size: int, actions: ActionSpace, action_blocks: int = 0) -> None:
        super().__init__()
        n_actions = len(actions)
        self.n_actions, self.action_blocks = n_actions, action_blocks
        self.register_buffer("obs_mean", torch.zeros(n_features))
        self.register_buffer("obs_std", torch.ones(n_features))
        self.register_buffer("scales", torch.as_tensor(actions.scales, dtype=torch.float32))
        self.encoder = nn.Sequential(nn.Linear(n_features, hidden_size), nn.ReLU())
        self.lstm = nn.LSTM(hidden_size, hidden_size, batch_first=True)
        inputs, outputs = (2 * hidden_size + action_blocks + 1, 1) if action_blocks else (2 * hidden_size, n_actions)
        self.head = nn.Sequential(nn.Linear(inputs, hidden_size), nn.ReLU(), nn.Linear(hidden_size, outputs))

    def forward(
        self,
        obs: torch.Tensor,
        state: tuple[torch.Tensor, torch.Tensor] | None = None,
        actions: torch.Tensor | None = None,
    ):
        """obs (B, T, n_features) raw features -> action values (B, T, n_actions) and the LSTM state; with
        ``actions`` (B, T) indices, the values of those actions only (B, T)."""
        x, shared, state = self.features(obs, state)
        return self.values(x, shared, actions), state

    def features(self, obs: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None = None):
        """obs (B, T, n_features) raw features -> the normalised observation (B, T, n_features), what the head
        reads, [LSTM output, encoding] (B, T, 2 hidden_size), and the LSTM state."""
        x = (obs - self.obs_mean) / self.obs_std
        encoded = self.encoder(x)
        memory, state = self.lstm(encoded, state)
        return x, torch.cat([memory, encoded], dim=-1), state

    def values(self, x: torch.Tensor, shared: torch.Tensor, actions: torch.Tensor | None = None) -> torch.Tensor:
        """The head on :meth:`features`: action values (B, T, n_actions); with ``actions`` (B, T), those only (B, T)."""
        if not self.action_blocks:
            values = self.head(shared)
            return values if actions is None else values.gather(2, actions.unsqueeze(2)).squeeze(2)
        batch, steps, n = shared.shape[0], shared.shape[1], self.n_actions
        own = (
            x[..., x.shape[-1] - self.action_blocks * n :].reshape(batch, steps, self.action_blocks, n).transpose(2, 3)
        )
        per_action = torch.cat([own, self.scales.view(1, 1, n, 1).expand(batch, steps, n, 1)], dim=-1)
        if actions is not None:  # the head on those actions' own values only
            per_action = per_action.gather(2, actions[:, :, None, None].expand(batch, steps, 1, per_action.shape[-1]))
        # The head's first layer on [shared, a's own values, a's scale]: the shared part once per step, not per action.
        first, width = self.head[0], shared.shape[-1]
        hidden = F.linear(shared, first.weight[:, :width], first.bias).unsqueeze(2) + F.linear(
            per_action, first.weight[:, width:]
        )
        values = self.head[2](torch.relu(hidden)).squeeze(-1)
        return values if actions is None else values.squeeze(-1)

    def set_normalizer(self, observations: np.ndarray) -> None:
        """Fix the normaliser from (N, n_features) observations (:func:`normalizer_stats`)."""
        mean, std = normalizer_stats(observations, self.action_blocks, self.n_actions)
        self.obs_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.obs_std.copy_(torch.as_tensor(std, dtype=torch.float32))


def normalizer_stats(observations: np.ndarray, action_blocks: int, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """(mean, std) per feature of (N, n_features) observations; the last ``action_blocks`` blocks of
    ``n_actions`` values (one per action) share one mean and std per block; constant (e.g. masked)
    features get std 1."""
    mean, std = observations.mean(axis=0), observations.std(axis=0)
    for b in range(action_blocks):
        stop = observations.shape[1] - b * n_actions
        block = observations[:, stop - n_actions : stop]
        mean[stop - n_actions : stop], std[stop - n_actions : stop] = block.mean(), block.std()
    return mean, np.where(std > 1e-6, std, 1.0)


class EpisodeReplay:
    """The last ``capacity`` episodes (observations, actions, rewards), sampled whole and zero-padded.

    Each slot is also kept zero-padded in one array per field (grown to the longest episode so far), so a
    sample is one fancy index into them rather than a padding loop."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.episodes: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.next = 0  # the slot the next episode overwrites once full
        self._lengths = np.zeros(0, dtype=np.int64)  # per slot
        self._padded: tuple[np.ndarray, np.ndarray, np.ndarray] | None = (
            None  # (slots, horizon, F), (slots, horizon) x 2
        )

    def __len__(self) -> int:
        return len(self.episodes)

    def add(self, observations: np.ndarray, actions: np.ndarray, rewards: np.ndarray) -> None:
        item = (observations, actions, rewards)
        if len(self.episodes) < self.capacity:
            slot = len(self.episodes)
            self.episodes.append(item)
        else:
            slot = self.next
            self.episodes[slot] = item
            self.next = (self.next + 1) % self.capacity
        self._store(slot, item)

    def _store(self, slot: int, item: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        """Copy an episode into the padded arrays, growing them to hold the slot and its length."""
        observations, actions, rewards = item
        n = len(actions)
        if self._padded is None or slot >= len(self._lengths) or n > self._padded[1].shape[1]:
            slots = max(slot + 1, min(self.capacity, max(64, 2 * len(self._lengths))))
            horizon = max(n, self._padded[1].shape[1] if self._padded is not None else 0)
            grown = (
                np.zeros((slots, horizon, observations.shape[1]), dtype=np.float32),
                np.zeros((slots, horizon), dtype=np.int64),
                np.zeros((slots, horizon), dtype=np.float32),
            )
            lengths = np.zeros(slots, dtype=np.int64)
            if self._padded is not None:
                old, width = len(self._lengths), self._padded[1].shape[1]
                for new, kept in zip(grown, self._padded):
                    new[:old, :width] = kept
                lengths[:old] = self._lengths
            self._padded, self._lengths = grown, lengths
        for array, values in zip(self._padded, item):
            array[slot] = 0
            array[slot, :n] = values
        self._lengths[slot] = n

    def sample(self, rng: np.random.Generator, batch_size: int) -> dict[str, torch.Tensor]:
        """``batch_size`` episodes (with replacement): obs (B, T, F), actions and rewards (B, T), lengths (B,)."""
        assert self._padded is not None, "sample from a non-empty replay"
        chosen = rng.integers(len(self.episodes), size=batch_size)
        lengths = self._lengths[chosen]
        horizon = int(lengths.max())
        obs, actions, rewards = (array[chosen, :horizon] for array in self._padded)
        return {
            "obs": torch.from_numpy(obs),
            "actions": torch.from_numpy(actions),
            "rewards": torch.from_numpy(rewards),
            "lengths": torch.from_numpy(lengths),
        }

    def state_dict(self) -> dict:
        """Flat arrays (tensors) that restore a non-empty buffer exactly."""
        obs, actions, rewards = (np.concatenate(part) for part in zip(*self.episodes))
        lengths = np.array([len(a) for _, a, _ in self.episodes], dtype=np.int64)
        return {
            "lengths": torch.from_numpy(lengths),
            "next": self.next,
            "obs": torch.from_numpy(obs),
            "actions": torch.from_numpy(actions),
            "rewards": torch.from_numpy(rewards),
        }

    def load_state_dict(self, state: dict) -> None:
        bounds = np.concatenate(([0], np.cumsum(state["lengths"].numpy())))
        obs, actions, rewards = (state[k].numpy() for k in ("obs", "actions", "rewards"))
        self.episodes = [(obs[a:b], actions[a:b], rewards[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]
        self.next = int(state["next"])
        self._lengths, self._padded = np.zeros(0, dtype=np.int64), None
        for slot, item in enumerate(self.episodes):
            self._store(slot, item)


def td_loss(
    online: QNetwork, target: QNetwork, batch: dict[str, torch.Tensor], gamma: float, n_step: int
) -> torch.Tensor:
    """Huber loss of Q_online(o_t, a_t) against the double-DQN n-step targets (module docstring)."""
    x, shared, _ = online.features(batch["obs"])
    taken = online.values(x, shared, batch["actions"])  # the head on the taken actions: all the gradient sees
    horizon = taken.shape[1]
    steps = torch.arange(horizon)
    valid = (steps[None, :] < batch["lengths"][:, None]).float()
    with torch.no_grad():
        best = online.values(x, shared).argmax(dim=2)
        value = target(batch["obs"], actions=best)[0]  # Q_target at the online network's best action
        rewards = F.pad(batch["rewards"], (0, n_step))
        returns = sum(gamma**i * rewards[:, i : i + horizon] for i in range(n_step))
        bootstrap = F.pad(value, (0, n_step))[:, n_step : n_step + horizon]
        inside = (steps[None, :] + n_step) < batch["lengths"][:, None]
        y = returns + gamma**n_step * bootstrap * inside
    return (F.smooth_l1_loss(taken, y, reduction="none") * valid).sum() / valid.sum()  # the mean over valid steps


def epsilon_at(episode: int, train: TrainSection) -> float:
    """Linear epsilon-greedy schedule over ``epsilon_decay_episodes`` episodes, then ``epsilon_end``."""
    fraction = min(1.0, episode / train.epsilon_decay_episodes)
    return train.epsilon_start + fraction * (train.epsilon_end - train.epsilon_start)
