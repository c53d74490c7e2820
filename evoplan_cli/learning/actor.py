"""The acting copy of the Q-network (``train.actors``): numpy, so the environment workers need no torch.

:class:`ActorNetwork` is :class:`~evoplan_cli.learning.agent.QNetwork`'s forward pass for one
environment and one step at a time, in float64, from the network's ``state_dict`` as numpy arrays
(:func:`~evoplan_cli.learning.train.actor_weights`). One environment at a time, so that an
environment's actions do not depend on which others share its process (a batched product may round
differently with the batch size).
"""

from __future__ import annotations

import numpy as np

LstmState = tuple[np.ndarray, np.ndarray]


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


class ActorNetwork:
    """normalise -> Linear + ReLU -> LSTM cell; head on [LSTM output, encoding] (per action with preview
    blocks), as :class:`~evoplan_cli.learning.agent.QNetwork` computes it (PyTorch's gate order i, f, g, o)."""

    def __init__(self, weights: dict[str, np.ndarray], n_actions: int, action_blocks: int) -> None:
        w = {key: np.asarray(value, dtype=np.float64) for key, value in weights.items()}
        self.n_actions, self.action_blocks = n_actions, action_blocks
        self.mean, self.std, self.scales = w["obs_mean"], w["obs_std"], w["scales"]
        self.encoder_w, self.encoder_b = w["encoder.0.weight"], w["encoder.0.bias"]
        self.w_ih, self.w_hh = w["lstm.weight_ih_l0"], w["lstm.weight_hh_l0"]
        self.b_lstm = w["lstm.bias_ih_l0"] + w["lstm.bias_hh_l0"]
        self.hidden_size = self.w_hh.shape[1]
        first, self.first_b = w["head.0.weight"], w["head.0.bias"]
        width = 2 * self.hidden_size
        self.first_shared, self.first_own = first[:, :width], first[:, width:]
        self.second_w, self.second_b = w["head.2.weight"], w["head.2.bias"]

    def initial_state(self) -> LstmState:
        """The zero LSTM state (h, c) of an episode's start."""
        return np.zeros(self.hidden_size), np.zeros(self.hidden_size)

    def step(self, observation: np.ndarray, state: LstmState) -> tuple[np.ndarray, LstmState]:
        """(n_features,) raw observation and the LSTM state -> (n_actions,) action values and the next state."""
        x = (np.asarray(observation, dtype=np.float64) - self.mean) / self.std
        encoded = np.maximum(0.0, self.encoder_w @ x + self.encoder_b)
        h, c = state
        i, f, g, o = np.split(self.w_ih @ encoded + self.w_hh @ h + self.b_lstm, 4)
        c = _sigmoid(f) * c + _sigmoid(i) * np.tanh(g)
        h = _sigmoid(o) * np.tanh(c)
        shared = np.concatenate([h, encoded])
        if not self.action_blocks:
            hidden = np.maximum(0.0, self.first_shared @ shared + self.first_b)
            return self.second_w @ hidden + self.second_b, (h, c)
        n = self.n_actions
        own = x[len(x) - self.action_blocks * n :].reshape(self.action_blocks, n).T  # (n, blocks)
        per_action = np.concatenate([own, self.scales[:, None]], axis=1)  # (n, blocks + 1)
        hidden = np.maximum(0.0, (self.first_shared @ shared + self.first_b)[None, :] + per_action @ self.first_own.T)
        return hidden @ self.second_w[0] + self.second_b[0], (h, c)
