"""The trained policy, as the evaluation uses it (the method ``proposed``, or ``shear-budget``).

    policy = LearnedPolicy.load(run_dir)                  # InputError if model.pt is missing or unusable
    timing, controller = policy.episode(transfer, kinematics, dt)  # fresh for one episode
    execute(timing, plant, payload, q_start, settings, controller=controller)

``policy.method`` says which learned method the model is (``train.method``; ``proposed`` for a
model.pt without it); ``policy.controller`` alone is the ``proposed`` controller on the windowed retimer.

The model is the LSTM-Q network of ``train.algorithm: lstm-dqn`` or a Stable-Baselines3 model
(:mod:`~evoplan_cli.learning.sb3`); either way ``model.pt`` says what it observes. The controller keeps
its own recurrent state and observation builder: one controller per episode. It
maps (waypoint k, the executor's 24 sensor features) to the acceleration scale of segment k through
the same :class:`~evoplan_cli.simulation.observation.ObservationBuilder` as the training
environment; a model trained with ``train.plan_preview`` appends the plan preview of ``transfer``
itself, so it needs the transfer and the arm's kinematics. The executor must mask the features the
model was trained without (``policy.feature_mask``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from evoplan_cli import __version__
from evoplan_cli.cell import Cell
from evoplan_cli.data import read_manifest, verify_manifest
from evoplan_cli.errors import InputError, shown
from evoplan_cli.learning.agent import QNetwork
from evoplan_cli.learning.budget import NO_SHAPING, Shaping, ShearBudgetPlan, observation_layout
from evoplan_cli.learning.preview import PlanPreview
from evoplan_cli.learning.shield import ViabilityShield
from evoplan_cli.plant import Plant
from evoplan_cli.recipe import LEARNED_METHODS, MAX_HIDDEN_SIZE
from evoplan_cli.simulation.executor import RetimedTiming, TimingSource
from evoplan_cli.simulation.observation import ObservationBuilder
from evoplan_cli.timing.actions import ActionSpace
from evoplan_cli.timing.transfer import Transfer

MODEL_FILE = "model.pt"
MODEL_FORMAT = "evoplan-lstm-dqn/2"  # 2: the preview's 30 values and the limit they measure excess against
MODEL_KEYS = (
    "state_dict",
    "feature_names",
    "feature_mask",
    "plan_preview",
    "hidden_size",
    "action_scales",
    "robot",
    "code_version",
    "violation_n",
)
SB3_FORMAT = "evoplan-sb3/1"  # a Stable-Baselines3 model: its zip beside model.pt (learning.sb3)
SB3_KEYS = (
    *(k for k in MODEL_KEYS if k not in ("state_dict", "hidden_size")),
    "algorithm",
    "sb3_file",
    "obs_mean",
    "obs_std",
)


def rl_missing(algorithm: str) -> str:
    """The one line for a Stable-Baselines3 learner whose packages are not installed."""
    return f"train.algorithm: {algorithm} needs gymnasium, stable-baselines3 and sb3-contrib: pip install 'evoplan[rl]'"


#: One episode's greedy chooser: the observation at each waypoint in turn -> the action index (it may keep a state).
Decide = Callable[[np.ndarray], int]


class QDecider:
    """Greedy actions of the LSTM Q-network, its recurrent state carried over the episode."""

    def __init__(self, network: torch.nn.Module) -> None:
        self.network = network
        self.state: tuple[torch.Tensor, torch.Tensor] | None = None

    def __call__(self, observation: np.ndarray) -> int:
        with torch.no_grad():
            q, self.state = self.network(torch.as_tensor(observation, dtype=torch.float32)[None, None], self.state)
        return int(q[0, 0].argmax())


class GreedyController:
    """A trained model's greedy actions for one episode; ``actions`` records the actions sent (0..5), after
    the ``shield`` (:class:`~evoplan_cli.learning.shield.ViabilityShield`) where one is given."""

    def __init__(
        self,
        decide: Decide,
        action_space: ActionSpace,
        observer: ObservationBuilder,
        shield: ViabilityShield | None = None,
    ) -> None:
        self.decide, self.action_space, self.observer, self.shield = decide, action_space, observer, shield
        self.actions: list[int] = []

    def __call__(self, k: int, sensor_features: np.ndarray) -> float:
        action = self.decide(self.observer.observe(k, sensor_features))
        if self.shield is not None:
            assert self.observer.rest_force is not None
            action = self.shield(k, self.observer.sdot, self.observer.rest_force, action)
        self.actions.append(action)
        scale = self.action_space.scale(self.actions[-1])
        self.observer.advance(k, scale)
        return scale


def model_metadata(cell: Cell, names: tuple[str, ...]) -> dict:
    """What every ``model.pt`` holds besides the learner's own keys: what the model observes and was
    trained on (:data:`MODEL_KEYS` but ``state_dict`` and ``hidden_size``)."""
    recipe = cell.recipe
    return {
        "code_version": __version__,
        "feature_names": list(names),
        "feature_mask": list(recipe.execution.feature_mask),
        "plan_preview": recipe.train.plan_preview,
        "action_scales": cell.actions.scales.tolist(),
        "robot": recipe.robot,
        "recipe": json.dumps(recipe.model_dump(mode="json"), sort_keys=True),
        "violation_n": recipe.limits.violation_n,
    }


class LearnedPolicy:
    """A trained model read from a run folder's ``model.pt`` (the LSTM-Q network, or a Stable-Baselines3
    model, :mod:`~evoplan_cli.learning.sb3`), with what it was trained on; ``network`` is its torch module."""

    def __init__(self, network: torch.nn.Module, contents: dict, path: Path, deciders: Callable[[], Decide]) -> None:
        self.network = network.eval()
        self.deciders = deciders  # a fresh Decide per episode
        self.algorithm: str = str(contents.get("algorithm", "lstm-dqn"))
        self.path = path
        self.feature_names: tuple[str, ...] = tuple(contents["feature_names"])
        self.feature_mask: tuple[str, ...] = tuple(contents["feature_mask"])
        self.plan_preview: bool = bool(contents["plan_preview"])
        self.method: str = str(contents.get("method", "proposed"))  # the learned method (train.method)
        self.robot: str = contents["robot"]
        self.code_version: str = contents["code_version"]
        self.actions = ActionSpace(contents["action_scales"])
        self.violation_n: float = float(contents["violation_n"])  # the limit the preview measures excess against, N
        self._preview: tuple[Transfer, PlanPreview] | None = None  # the last transfer and its preview
        shaping = contents.get("shaping")  # models written before shaping existed: none
        self.shaping = NO_SHAPING if shaping is None else Shaping.from_dict(shaping)

    @classmethod
    def load(cls, run_dir: str | Path) -> "LearnedPolicy":
        """Read ``run_dir/model.pt``, checked against the run folder's manifest (the model of the run
        whose ``train_log.parquet`` is beside it); any problem is one :class:`InputError` line naming the file."""
        path = Path(run_dir) / MODEL_FILE
        retrain = f"train one with: evoplan train RECIPE --out {run_dir}"
        if not path.is_file() and read_manifest(run_dir) is None:
            raise InputError(f"{path}: no trained model here ({retrain})")
        verify_manifest(run_dir, (MODEL_FILE, "train_log.parquet"), remedy=retrain, all_files=False)
        try:
            contents = torch.load(path, weights_only=True)
            if contents.get("format") not in (MODEL_FORMAT, SB3_FORMAT):
                raise ValueError(f"format {contents.get('format')!r}, this code reads {MODEL_FORMAT!r}: retrain it")
            keys = MODEL_KEYS if contents["format"] == MODEL_FORMAT else SB3_KEYS
            missing = sorted(set(keys) - set(contents))
            if missing:
                raise KeyError(f"no {missing[0]!r}")
        except Exception as e:
            raise InputError(
                f"{path}: not an evoplan model file ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})"
            ) from None
        actions = ActionSpace(contents["action_scales"])
        method = str(contents.get("method", "proposed"))
        if method not in LEARNED_METHODS:
            raise InputError(f"{path}: method {shown(method)}: this code knows {', '.join(LEARNED_METHODS)}")
        tested = bool((contents.get("shaping") or {}).get("stiffness_test", False))
        expected, blocks = observation_layout(method, bool(contents["plan_preview"]), actions, tested)
        names = tuple(contents["feature_names"])
        if names != expected:
            raise InputError(
                f"{path}: the model observes {len(names)} features ({', '.join(names)}), this code "
                f"gives {len(expected)} ({', '.join(expected)}): retrain it"
            )
        if contents["format"] == SB3_FORMAT:
            try:
                from evoplan_cli.learning.sb3 import load_sb3
            except ImportError:
                raise InputError(f"{path}: {rl_missing(str(contents['algorithm']))}") from None
            network, deciders = load_sb3(Path(run_dir), contents)
            return cls(network, contents, path, deciders)
        hidden = contents["hidden_size"]
        if type(hidden) is not int or not 1 <= hidden <= MAX_HIDDEN_SIZE:
            raise InputError(f"{path}: hidden_size: must be an integer in [1, {MAX_HIDDEN_SIZE}], got {shown(hidden)}")
        network = QNetwork(len(names), hidden, actions, blocks)
        try:
            network.load_state_dict(contents["state_dict"])
        except (RuntimeError, KeyError) as e:
            raise InputError(f"{path}: weights do not fit the network ({str(e).splitlines()[0]})") from None
        return cls(network, contents, path, lambda: QDecider(network))

    def controller(
        self, transfer: Transfer | None = None, kinematics: Plant | None = None, shielded: bool = False
    ) -> GreedyController:
        """A fresh greedy controller for one episode on ``transfer`` (needed only with the plan
        preview, with the arm's ``kinematics``; the execution must then run ``transfer`` through its
        windowed retimer); ``shielded``: behind the viability shield (``proposed-shielded``, needs the preview)."""
        if shielded and not self.plan_preview:
            raise InputError(f"{self.path}: proposed-shielded needs a model trained with train.plan_preview: true")
        if not self.plan_preview:
            return GreedyController(self.deciders(), self.actions, ObservationBuilder(self.feature_mask))
        if transfer is None or kinematics is None:
            raise InputError(
                f"{self.path}: the model was trained with train.plan_preview: pass the transfer and the kinematics"
                " to controller()"
            )
        if self._preview is None or self._preview[0] is not transfer:
            preview = PlanPreview(kinematics, transfer.retimer(), self.violation_n, self.actions)
            self._preview = (transfer, preview)
        preview = self._preview[1]
        shield = ViabilityShield(preview) if shielded else None
        return GreedyController(self.deciders(), self.actions, ObservationBuilder(self.feature_mask, preview), shield)

    def episode(self, transfer: Transfer, kinematics: Plant, dt: float) -> tuple[TimingSource, GreedyController]:
        """The timing source and a fresh controller of one episode on ``transfer`` for this model's method:
        ``proposed`` runs the windowed retimer, ``shear-budget`` a :class:`ShearBudgetPlan` (which the
        controller's observation previews); ``dt`` the control tick, s."""
        if self.method == "proposed":
            return RetimedTiming(transfer.retimer()), self.controller(transfer, kinematics)
        original = transfer.original()
        planned = np.diff(original.t_grid[original.knot_index])
        plan = ShearBudgetPlan(transfer, kinematics, self.violation_n, self.actions, planned, self.shaping, dt=dt)
        return plan, GreedyController(self.deciders(), self.actions, ObservationBuilder(self.feature_mask, plan))
