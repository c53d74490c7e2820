"""The learning stage: environment rewards, the DQN target, training, resume, datasets and bad input.

Everything runs on a tiny recipe written here: three short RRT transfers over low obstacles, a few
hundred episodes at most.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
import yaml
from evoplan_run import evoplan

from evoplan_cli.cell import Cell
from evoplan_cli.data import write_manifest
from evoplan_cli.errors import InputError
from evoplan_cli.learning.actor import ActorNetwork
from evoplan_cli.learning.agent import EpisodeReplay, QNetwork, td_loss
from evoplan_cli.learning.env import (
    WORKER_NICENESS,
    ActingRound,
    EpisodeSampler,
    EpisodeSpec,
    PoolRuntime,
    TransferEnv,
    VecEnv,
)
from evoplan_cli.learning.policy import LearnedPolicy
from evoplan_cli.learning.preview import PlanPreview, feature_names, preview_names
from evoplan_cli.learning.train import actor_weights, train
from evoplan_cli.learning.transfers import TransferPool, load_pool, shear_profile
from evoplan_cli.planning.pool import TransferPlanner, trajectories_table
from evoplan_cli.plant import FEATURE_GROUPS, FEATURE_NAMES, Payload, Plant, load_plant
from evoplan_cli.recipe import Recipe, load_recipe
from evoplan_cli.simulation.executor import Execution, RetimedTiming, execute
from evoplan_cli.simulation.plant_interface import PinocchioStrutPlant
from evoplan_cli.timing.actions import PAPER_ACTIONS
from evoplan_cli.timing.parameterize import time_parameterize

ACTION_SCALES = PAPER_ACTIONS.scales
PREVIEW_NAMES = preview_names(PAPER_ACTIONS)

TINY = {
    "robot": "ur5",
    "seed": 3,
    "scene": {"obstacle_height_m": [0.0, 0.3]},
    "planning": {"queries": 3, "n_waypoints": 10, "joint_lower_rad": [-3.14159] * 6, "joint_upper_rad": [3.14159] * 6},
    "train": {
        "episodes": 96,
        "n_envs": 8,
        "learning_starts": 16,
        "normalizer_episodes": 8,
        "checkpoint_every": 32,
        "updates_per_episode": 0.5,
        "batch_size": 16,
        "epsilon_decay_episodes": 64,
        "hidden_size": 32,
    },
}
STEPS_COLUMNS = [
    "index",
    "episode_index",
    "frame_index",
    "timestamp",
    "observation.state",
    "action",
    "next.reward",
    "next.done",
]
LOG_COLUMNS = ["episode_index", "return", "violations", "dropped", "time_ratio", "epsilon", "loss", "wall_time_s"]


def _recipe_file(folder: Path, **train: object) -> Path:
    data = yaml.safe_load(yaml.safe_dump(TINY))
    data["train"].update(train)
    path = folder / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Recipe:
    return load_recipe(_recipe_file(tmp_path_factory.mktemp("recipe")))


@pytest.fixture(scope="module")
def cell(tiny: Recipe) -> Cell:
    return Cell.from_recipe(tiny)


@pytest.fixture(scope="module")
def pool(cell: Cell, tmp_path_factory: pytest.TempPathFactory) -> TransferPool:
    return load_pool(tmp_path_factory.mktemp("pool"), cell, 3, 0)


@pytest.fixture(scope="module")
def reference_run(cell: Cell, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted run of the tiny recipe."""
    out = tmp_path_factory.mktemp("reference")
    train(cell, out, progress=False)
    return out


def _weights(run_dir: Path) -> dict[str, torch.Tensor]:
    return torch.load(run_dir / "model.pt", weights_only=True)["state_dict"]


def _assert_same_weights(a: Path, b: Path) -> None:
    wa, wb = _weights(a), _weights(b)
    assert wa.keys() == wb.keys()
    for key in wa:
        assert torch.equal(wa[key], wb[key]), key


# --- environment ---------------------------------------------------------------------------------


def _env(cell: Cell, pool: TransferPool) -> TransferEnv:
    runtime = PoolRuntime(pool.transfers, None, cell.settings.violation_n, cell.actions)
    return TransferEnv(cell, runtime, PinocchioStrutPlant(load_plant("ur5")))


def _play(env: TransferEnv, spec: EpisodeSpec, choose) -> object:
    observation, result = env.reset(spec), None
    k = 0
    while result is None:
        observation, result = env.step(choose(k, observation))
        k += 1
    return result


def test_constant_action_reward_matches_an_independent_time_parameterization(cell: Cell, pool: TransferPool) -> None:
    """Light payload, no violations: the return is eq. (1), T_original / T_executed - 1, with both
    times from time_parameterize at scale 1 and at the action's scale (the retimer must reproduce it)."""
    env = _env(cell, pool)
    transfer = pool.transfers[0]
    t_original = transfer.original().duration
    for action in (0, 3, 5):
        result = _play(env, EpisodeSpec(0, Payload(0.2), seed=1), lambda k, o, a=action: a)
        t_scaled = time_parameterize(
            transfer.path,
            transfer.velocity_limit,
            transfer.acceleration_limit,
            acceleration_scaling=ACTION_SCALES[action],
            grid_per_segment=transfer.grid_per_segment,
        ).duration
        assert not result.violated.any() and not result.dropped
        assert result.executed_time_s == pytest.approx(t_scaled, abs=1.5e-3)  # ticks of 1 ms
        assert result.rewards[:-1] == pytest.approx(0.0)
        assert float(result.rewards.sum()) == pytest.approx(t_original / t_scaled - 1.0, abs=2e-3)


def test_violations_and_drop_are_penalised_per_waypoint(tiny: Recipe, cell: Cell, pool: TransferPool) -> None:
    """A heavy payload at full speed: -1 on every segment whose shear (re-checked from the ticks) exceeded
    15 N, the drop penalty on the last decision."""
    env = _env(cell, pool)
    result = _play(env, EpisodeSpec(0, Payload(5.0), seed=1), lambda k, o: 0)
    assert result.violated.any()
    expected = -tiny.train.violation_penalty * result.violated.astype(float)
    if result.dropped:
        expected[-1] -= tiny.train.drop_penalty
    else:
        expected[-1] += result.planned_time_s / result.executed_time_s - 1.0
    assert result.rewards == pytest.approx(expected, abs=1e-5)
    assert result.peak_shear_n.max() > tiny.limits.violation_n


def _executed_segment_peaks(episode, mass: float, strut_kg: float) -> np.ndarray:
    """Peak physical |F_x|, |F_y| of each executed segment, per kg of a 1 kg payload (N/kg)."""
    segment = np.searchsorted(episode.waypoint_times, episode.t, side="right") - 1
    shear = np.abs(episode.readings.force[:, :2]).max(axis=1)
    peaks = np.array([shear[segment == k].max() for k in range(len(episode.scales))])
    return peaks / (mass + strut_kg) * (1.0 + strut_kg)


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_shear_profile_matches_the_executed_strut_force_per_segment(
    cell: Cell, ur5: Plant, pool: TransferPool, scale: float
) -> None:
    """The linear force model on the grid against the executor's 1 kHz physical strut force at 2 kg."""
    transfer, mass = pool.transfers[1], 2.0
    episode = execute(
        RetimedTiming(transfer.retimer()),
        PinocchioStrutPlant(load_plant("ur5")),
        Payload(mass),
        transfer.q_start,
        cell.settings,
        controller=lambda k, o: scale,
    )
    executed = _executed_segment_peaks(episode, mass, ur5.payload_config.strut.mass_kg)
    assert shear_profile(load_plant("ur5"), transfer.retimer(), scale) == pytest.approx(executed, rel=0.02, abs=0.02)


def test_plan_preview_predicts_the_segments_the_executor_then_runs(cell: Cell, pool: TransferPool) -> None:
    """Following a policy of alternating 0.7 and 0.5, the preview's entries for those scales equal the
    executed peak shear per kg of the segment, its least shear of the next segment (after 0.7) no more
    than what was executed there at 0.5, its time cost the executed segment duration against the original's, and its
    excess what the executed peak exceeded the limit by (a limit low enough for some segments to exceed it)."""
    transfer, mass, kinematics = pool.transfers[2], 2.0, load_plant("ur5")
    limit_n = 3.0  # N for the 1 kg load below
    preview, sdot, previews = PlanPreview(kinematics, transfer.retimer(), limit_n, PAPER_ACTIONS), 0.0, []

    def controller(k: int, observation: np.ndarray) -> float:
        nonlocal sdot
        scale = 0.7 if k % 2 == 0 else 0.5
        previews.append(preview.features(k, sdot, rest_force=np.array([0.0, 0.0, 9.81])))  # per kg: a 1 kg load
        sdot = preview.advance(k, sdot, scale)
        return scale

    episode = execute(
        RetimedTiming(transfer.retimer()),
        PinocchioStrutPlant(load_plant("ur5")),
        Payload(mass),
        transfer.q_start,
        cell.settings,
        controller=controller,
    )
    executed = _executed_segment_peaks(episode, mass, kinematics.payload_config.strut.mass_kg)
    previews = np.array(previews)
    now = np.where(
        np.arange(len(executed)) % 2 == 0,
        previews[:, PREVIEW_NAMES.index("plan_shear_at_70_n")],
        previews[:, PREVIEW_NAMES.index("plan_shear_at_50_n")],
    )
    assert now == pytest.approx(executed, rel=0.02, abs=0.02)
    excess = np.where(
        np.arange(len(executed)) % 2 == 0,
        previews[:, PREVIEW_NAMES.index("plan_excess_at_70_n")],
        previews[:, PREVIEW_NAMES.index("plan_excess_at_50_n")],
    )
    assert 0 < np.count_nonzero(excess) < len(excess)
    assert excess == pytest.approx(np.maximum(0.0, executed - limit_n), rel=0.02, abs=0.02)
    least_after_70 = previews[0::2, PREVIEW_NAMES.index("plan_shear_next_least_after_70_n")][: len(executed[1::2])]
    assert np.all(least_after_70 <= executed[1::2] * 1.02 + 0.02)  # segment k+1 ran at 0.5 after k at 0.7
    next_block = [PREVIEW_NAMES.index(f"plan_shear_next_least_after_{c}_n") for c in (100, 90, 80, 70, 60, 50)]
    assert np.all(previews[-1, next_block] == 0.0)
    original = transfer.original()
    planned = np.diff(original.t_grid[original.knot_index])
    executed_times = np.diff(np.append(episode.waypoint_times, episode.executed_time_s))
    cost = np.where(
        np.arange(len(executed)) % 2 == 0,
        previews[:, PREVIEW_NAMES.index("plan_time_cost_at_70")],
        previews[:, PREVIEW_NAMES.index("plan_time_cost_at_50")],
    )
    assert cost == pytest.approx((executed_times - planned) / original.duration, abs=1.5e-3 / original.duration)


def test_a_masked_force_hides_the_sensor_but_the_preview_still_reads_the_rest_load(
    cell: Cell, pool: TransferPool
) -> None:
    """With ``feature_mask: [force]`` the observation's F features are zero and the preview (which reads the
    load at rest before masking) equals the unmasked environment's: the shear for the load of 3 kg, not zeros."""
    observations = {}
    for mask in ((), ("force",)):
        settings = replace(cell.settings, feature_mask=mask)
        runtime = PoolRuntime(pool.transfers, load_plant("ur5"), settings.violation_n, cell.actions)
        env = TransferEnv(cell, runtime, PinocchioStrutPlant(load_plant("ur5")))
        env.settings = settings
        result = _play(env, EpisodeSpec(1, Payload(3.0), seed=2), lambda k, o: 2)
        observations[mask] = result.observations
    plain, masked = observations[()], observations[("force",)]
    force, preview = list(FEATURE_GROUPS["force"]), slice(len(FEATURE_NAMES), None)
    assert np.all(masked[:, force] == 0.0) and np.abs(plain[:, force]).max() > 20.0  # >= 3 kg of load, N
    shear_now = [len(FEATURE_NAMES) + PREVIEW_NAMES.index(f"plan_shear_at_{c}_n") for c in (100, 50)]
    assert plain[:, shear_now].max() > 1.0
    np.testing.assert_array_equal(masked[:, preview], plain[:, preview])


def test_sampler_draws_only_transfers_on_which_the_payload_can_avoid_violations(
    tiny: Recipe, pool: TransferPool
) -> None:
    slowest = [np.full(3, level) for level in (1.0, 5.0, 30.0)]  # N/kg at the largest reduction
    harsh = TransferPool(pool.transfers, slowest)
    sampler = EpisodeSampler(tiny.train, tiny.limits.violation_n, seed=0)
    specs = [sampler.sample(harsh) for _ in range(400)]
    limit = tiny.train.feasible_shear_fraction * tiny.limits.violation_n
    masses = np.array([spec.payload.mass_kg for spec in specs])
    chosen = np.array([spec.transfer for spec in specs])
    assert np.all(masses * harsh.slowest_peak[chosen] <= limit)
    assert set(chosen[masses > 3.0]) == {0} and set(chosen[masses < 0.5]) == {0, 1, 2}
    assert 0.0 <= masses.min() and masses.max() <= 5.0 and abs(masses.mean() - 2.5) < 0.3


# --- agent ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("blocks", [0, 2])
def test_td_targets_match_a_loop_over_the_double_dqn_n_step_definition(blocks: int) -> None:
    """With and without the per-action head (whose target values are taken at the best action only)."""
    torch.manual_seed(0)
    features = 3 + blocks * len(PAPER_ACTIONS)
    online, target = (QNetwork(features, 8, PAPER_ACTIONS, action_blocks=blocks) for _ in range(2))
    replay = EpisodeReplay(10)
    rng = np.random.default_rng(0)
    for length in (5, 2, 7):
        replay.add(
            rng.normal(size=(length, features)).astype(np.float32),
            rng.integers(6, size=length),
            rng.normal(size=length).astype(np.float32),
        )
    batch = replay.sample(np.random.default_rng(1), 4)
    gamma, n_step = 0.9, 3
    loss = td_loss(online, target, batch, gamma, n_step)
    errors = []
    for b in range(4):
        length = int(batch["lengths"][b])
        obs = batch["obs"][b : b + 1, :length]
        q_online, q_target = online(obs)[0][0].detach(), target(obs)[0][0].detach()
        rewards, actions = batch["rewards"][b], batch["actions"][b]
        for t in range(length):
            y = sum(gamma**i * float(rewards[t + i]) for i in range(n_step) if t + i < length)
            if t + n_step < length:
                y += gamma**n_step * float(q_target[t + n_step, int(q_online[t + n_step].argmax())])
            errors.append(float(q_online[t, int(actions[t])]) - y)
    errors = np.abs(np.array(errors))
    huber = np.where(errors < 1.0, 0.5 * errors**2, errors - 0.5).mean()
    assert loss.item() == pytest.approx(huber, rel=1e-5)


@pytest.mark.parametrize("blocks", [0, 5])
def test_the_actor_network_steps_as_the_q_network_runs_the_whole_sequence(blocks: int) -> None:
    """The workers' numpy copy (one step at a time, carrying the LSTM state) against the torch network
    on the whole sequence, with and without the per-action preview head, on a non-trivial normaliser."""
    torch.manual_seed(1)
    network = QNetwork(40, 16, PAPER_ACTIONS, action_blocks=blocks)
    network.obs_mean.copy_(torch.randn(40))
    network.obs_std.copy_(torch.rand(40) + 0.5)
    obs = 3.0 * torch.randn(1, 12, 40)
    reference = network(obs)[0][0].detach().numpy()
    actor = ActorNetwork(actor_weights(network), len(PAPER_ACTIONS), blocks)
    state, values = actor.initial_state(), []
    for t in range(obs.shape[1]):
        q, state = actor.step(obs[0, t].numpy(), state)
        values.append(q)
    np.testing.assert_allclose(np.array(values), reference, rtol=1e-5, atol=1e-6)


def test_the_action_head_equals_one_layer_on_the_concatenated_inputs_of_each_action() -> None:
    """The head's first layer takes the shared part once per step: the reference concatenates
    [shared, the action's own preview values, its scale] for every action and applies the layers."""
    torch.manual_seed(0)
    network = QNetwork(10, 8, PAPER_ACTIONS, action_blocks=1)
    obs = torch.randn(3, 4, 10)
    q, _ = network(obs)
    x = (obs - network.obs_mean) / network.obs_std
    encoded = network.encoder(x)
    shared = torch.cat([network.lstm(encoded)[0], encoded], dim=-1)
    n = len(PAPER_ACTIONS)
    reference = torch.stack(
        [
            network.head(
                torch.cat([shared, x[..., 10 - n + a : 10 - n + a + 1], network.scales[a].expand(3, 4, 1)], -1)
            )
            for a in range(n)
        ],
        dim=-1,
    ).squeeze(-2)
    assert q.shape == (3, 4, n)
    torch.testing.assert_close(q, reference, rtol=1e-6, atol=1e-6)


def test_replay_samples_the_chosen_episodes_zero_padded_to_the_longest() -> None:
    """The padded arrays against padding the drawn episodes one by one, after the buffer has grown in
    slots and in length and overwritten its oldest episodes."""
    replay, rng = EpisodeReplay(70), np.random.default_rng(4)
    for length in [3] * 40 + [9] + [5] * 40:
        replay.add(
            rng.normal(size=(length, 2)).astype(np.float32),
            rng.integers(6, size=length),
            rng.normal(size=length).astype(np.float32),
        )
    batch = replay.sample(np.random.default_rng(5), 16)
    chosen = np.random.default_rng(5).integers(len(replay), size=16)
    horizon = max(len(replay.episodes[i][1]) for i in chosen)
    for b, i in enumerate(chosen):
        obs, actions, rewards = replay.episodes[i]
        assert int(batch["lengths"][b]) == len(actions)
        for key, values in (("obs", obs), ("actions", actions), ("rewards", rewards)):
            expected = np.zeros((horizon, *values.shape[1:]), dtype=values.dtype)
            expected[: len(values)] = values
            np.testing.assert_array_equal(batch[key][b].numpy(), expected)


def test_replay_state_round_trips_exactly() -> None:
    replay = EpisodeReplay(2)
    for length in (3, 4, 5):  # the third overwrites the first
        replay.add(np.full((length, 2), length, np.float32), np.arange(length), np.ones(length, np.float32))
    restored = EpisodeReplay(2)
    restored.load_state_dict(replay.state_dict())
    assert restored.next == replay.next == 1
    assert [len(a) for _, a, _ in restored.episodes] == [5, 4]
    a, b = replay.sample(np.random.default_rng(2), 6), restored.sample(np.random.default_rng(2), 6)
    assert all(torch.equal(a[k], b[k]) for k in a)


# --- training ------------------------------------------------------------------------------------


def _mean_return(env: TransferEnv, specs: list[EpisodeSpec], choose_for_episode) -> float:
    return float(np.mean([_play(env, spec, choose_for_episode()).rewards.sum() for spec in specs]))


def _greedy(network: torch.nn.Module):
    """A fresh chooser of argmax actions on the environment's own observations (preview included)."""
    state = None

    def choose(k: int, observation: np.ndarray) -> int:
        nonlocal state
        with torch.no_grad():
            q, state = network(torch.as_tensor(observation, dtype=torch.float32)[None, None], state)
        return int(q[0, 0].argmax())

    return choose


def test_training_lowers_the_td_loss_and_beats_a_random_policy(tmp_path: Path, pool: TransferPool) -> None:
    """With the plan preview: the loss falls, the greedy policy beats random actions on fresh
    episodes, and the evaluation controller (its own preview) takes the environment's actions."""
    recipe = load_recipe(
        _recipe_file(
            tmp_path,
            episodes=480,
            epsilon_decay_episodes=300,
            checkpoint_every=480,
            plan_preview=True,
            time_reward="per_waypoint",
            violation_penalty=0.3,
            drop_penalty=3.0,
            gamma=0.9,
            n_step=3,
        )
    )
    cell = Cell.from_recipe(recipe)
    train(cell, tmp_path / "run", progress=False)
    log = pd.read_parquet(tmp_path / "run" / "train_log.parquet")
    losses = log.loss.dropna().to_numpy()
    assert losses[-50:].mean() < 0.6 * losses[:50].mean()

    env = TransferEnv(
        cell,
        PoolRuntime(pool.transfers, load_plant("ur5"), recipe.limits.violation_n, cell.actions),
        PinocchioStrutPlant(load_plant("ur5")),
    )
    sampler = EpisodeSampler(recipe.train, recipe.limits.violation_n, seed=99)
    specs = [sampler.sample(pool) for _ in range(24)]
    policy = LearnedPolicy.load(tmp_path / "run")
    rng = np.random.default_rng(5)
    learned = _mean_return(env, specs, lambda: _greedy(policy.network))
    random = _mean_return(env, specs, lambda: lambda k, o: int(rng.integers(6)))
    assert learned > random + 0.3, (learned, random)

    spec = specs[0]
    played = _play(env, spec, _greedy(policy.network))
    transfer = pool.transfers[spec.transfer]
    controller = policy.controller(transfer, cell.plant)
    episode = execute(
        RetimedTiming(transfer.retimer()),
        PinocchioStrutPlant(load_plant("ur5")),
        spec.payload,
        transfer.q_start,
        cell.settings,
        controller,
        spec.seed,
    )
    assert controller.actions == played.actions.tolist()
    assert episode.executed_time_s == pytest.approx(played.executed_time_s)
    with pytest.raises(InputError, match="plan_preview"):
        policy.controller()


def _train_killed_after(cell: Cell, folder: Path, episodes: int) -> None:
    """Train into ``folder`` and stop it (an exception from the round callback) once ``episodes`` are done."""

    class Killed(Exception):
        pass

    def kill(done: int) -> None:
        if done >= episodes:
            raise Killed

    with pytest.raises(Killed):
        train(cell, folder, progress=False, on_round=kill)


def test_a_resumed_run_ends_with_the_weights_of_an_uninterrupted_one(
    tiny: Recipe, cell: Cell, reference_run: Path, tmp_path: Path
) -> None:
    _train_killed_after(cell, tmp_path, 72)  # between the checkpoints at 64 and 96
    assert not (tmp_path / "model.pt").exists()
    summary = train(cell, tmp_path, resume=True, progress=False)
    assert summary["resumed"] and summary["episodes"] == tiny.train.episodes
    _assert_same_weights(reference_run, tmp_path)
    pd.testing.assert_frame_equal(
        pd.read_parquet(reference_run / "steps.parquet"), pd.read_parquet(tmp_path / "steps.parquet")
    )


def test_same_seed_gives_the_same_model_and_steps_with_or_without_workers(
    tiny: Recipe, reference_run: Path, tmp_path: Path
) -> None:
    workers = tiny.model_copy(update={"train": tiny.train.model_copy(update={"workers": 2})})
    train(Cell.from_recipe(workers), tmp_path, progress=False)
    _assert_same_weights(reference_run, tmp_path)
    pd.testing.assert_frame_equal(
        pd.read_parquet(reference_run / "steps.parquet"), pd.read_parquet(tmp_path / "steps.parquet")
    )


@pytest.fixture(scope="module")
def actors_run(tiny: Recipe, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted run of the tiny recipe with ``train.actors``, in-process."""
    out = tmp_path_factory.mktemp("actors")
    train(Cell.from_recipe(_with_train(tiny, actors=True)), out, progress=False)
    return out


def _with_train(recipe: Recipe, **keys: object) -> Recipe:
    return recipe.model_copy(update={"train": recipe.train.model_copy(update=keys)})


def test_actors_give_the_same_model_and_steps_with_or_without_workers(
    tiny: Recipe, actors_run: Path, reference_run: Path, tmp_path: Path
) -> None:
    train(Cell.from_recipe(_with_train(tiny, actors=True, workers=2)), tmp_path, progress=False)
    _assert_same_weights(actors_run, tmp_path)
    pd.testing.assert_frame_equal(
        pd.read_parquet(actors_run / "steps.parquet"), pd.read_parquet(tmp_path / "steps.parquet")
    )
    log = pd.read_parquet(actors_run / "train_log.parquet")
    assert log.loss.notna().sum() > 0 and len(log) == tiny.train.episodes
    reference = pd.read_parquet(reference_run / "steps.parquet")
    assert not reference["action"].equals(pd.read_parquet(actors_run / "steps.parquet")["action"])


def test_a_resumed_run_with_actors_ends_with_the_weights_of_an_uninterrupted_one(
    tiny: Recipe, actors_run: Path, tmp_path: Path
) -> None:
    """The kill comes between checkpoints, while a round's gradient steps are still due."""
    cell = Cell.from_recipe(_with_train(tiny, actors=True, workers=2))
    _train_killed_after(cell, tmp_path, 80)  # between the checkpoints at 64 and 96
    train(cell, tmp_path, resume=True, progress=False)
    _assert_same_weights(actors_run, tmp_path)
    pd.testing.assert_frame_equal(
        pd.read_parquet(actors_run / "train_log.parquet").drop(columns="wall_time_s"),
        pd.read_parquet(tmp_path / "train_log.parquet").drop(columns="wall_time_s"),
    )


@pytest.mark.parametrize("workers", [0, 2])
def test_the_environments_compute_the_pools_shear_profiles_as_the_learner_would(
    cell: Cell, pool: TransferPool, workers: int
) -> None:
    """``VecEnv.load`` returns the pool with the profiles its processes computed (transfer i in worker i mod
    workers): the same numbers as ``TransferPool.of`` here."""
    envs = VecEnv(2, cell, workers=workers)
    try:
        loaded = envs.load(pool.transfers)
    finally:
        envs.close()
    assert loaded.transfers == pool.transfers and len(loaded.slowest_shear) == len(pool.slowest_shear) > 2
    for mine, reference in zip(loaded.slowest_shear, pool.slowest_shear):
        np.testing.assert_array_equal(mine, reference)


def test_the_environment_workers_yield_to_the_learner(cell: Cell) -> None:
    envs = VecEnv(2, cell, workers=1)
    try:
        envs.load([])  # a round trip: the worker has started and set its niceness
        worker = envs.processes[0].pid
        assert os.getpriority(os.PRIO_PROCESS, worker) == min(19, os.getpriority(os.PRIO_PROCESS, 0) + WORKER_NICENESS)
    finally:
        envs.close()


def test_a_round_goes_to_the_process_of_each_transfer_while_it_has_room() -> None:
    transfers = [0, 2, 4, 6, 8, 1, 3]  # five of process 0, room for four there
    specs = {slot: EpisodeSpec(t, Payload(1.0), slot) for slot, t in enumerate(transfers)}
    job = ActingRound(specs, {slot: 10 + slot for slot in specs}, 0.5, {}, 0)
    parts = job.split([4, 4])
    assert [list(p.specs) for p in parts] == [[0, 1, 2, 3], [5, 6, 4]]
    assert all(p.seeds == {s: 10 + s for s in p.specs} and p.epsilon == 0.5 for p in parts)


def test_the_environment_workers_plan_the_pool_as_this_process_does(tiny: Recipe, cell: Cell) -> None:
    """The queries spread over two workers: the same rows (bar the solve time) and the same trajectories."""
    envs = VecEnv(4, cell, workers=2)
    try:
        spread = envs.plan_pool(tiny)
    finally:
        envs.close()
    here = TransferPlanner(tiny, cell.plant).pool()
    assert [tr.plan_id for tr in spread] == list(range(tiny.planning.queries))
    drop = ["solve_time_s"]
    rows = [pd.DataFrame([tr.row() for tr in planned]).drop(columns=drop) for planned in (spread, here)]
    pd.testing.assert_frame_equal(*rows)
    assert trajectories_table(spread).equals(trajectories_table(here))


@pytest.mark.parametrize("actors", [False, True])
def test_replanning_switches_to_a_new_cached_pool(tmp_path: Path, actors: bool) -> None:
    """With actors no round is started ahead across the switch: each draws from its own pool."""
    recipe = load_recipe(
        _recipe_file(tmp_path, episodes=32, replan_every_episodes=16, checkpoint_every=32, actors=actors, workers=1)
    )
    train(Cell.from_recipe(recipe), tmp_path / "run", progress=False)
    log = pd.read_parquet(tmp_path / "run" / "train_log.parquet")
    assert list(log.pool) == [0] * 16 + [1] * 16
    first, second = (pd.read_parquet(tmp_path / "run" / "pools" / f"{i:03d}" / "plans.parquet") for i in (0, 1))
    assert not np.allclose(first.obstacle_height_m, second.obstacle_height_m)  # drawn with another seed
    for index, plans in enumerate((first, second)):  # each episode ran on a transfer of its own pool
        rows = log[log.pool == index]
        assert set(rows.obstacle_height_m) <= set(plans.obstacle_height_m)


def test_datasets_load_in_pandas_and_agree_with_each_other(tiny: Recipe, reference_run: Path) -> None:
    steps = pd.read_parquet(reference_run / "steps.parquet")
    log = pd.read_parquet(reference_run / "train_log.parquet")
    assert list(steps.columns) == STEPS_COLUMNS
    assert set(LOG_COLUMNS) <= set(log.columns)
    assert len(log) == tiny.train.episodes and list(log.episode_index) == list(range(tiny.train.episodes))
    assert list(steps["index"]) == list(range(len(steps)))
    assert steps["observation.state"].map(len).eq(len(FEATURE_NAMES)).all()
    by_episode = steps.groupby("episode_index")
    assert by_episode["next.reward"].sum().to_numpy() == pytest.approx(log["return"].to_numpy(), abs=1e-4)
    assert (by_episode["next.done"].sum() == 1).all() and by_episode["next.done"].last().all()
    assert (by_episode["frame_index"].max() + 1 == by_episode.size()).all()
    assert steps.action.between(0, 5).all()
    finished = log[~log.dropped]
    assert finished.time_ratio.to_numpy() == pytest.approx(
        (finished.planned_time_s / finished.executed_time_s).to_numpy()
    )
    meta = __import__("json").loads((reference_run / "meta" / "info.json").read_text())
    assert meta["feature_names"] == list(FEATURE_NAMES) and meta["code_version"]


def test_the_policy_controller_drives_execute_and_execution_alike(
    cell: Cell, reference_run: Path, pool: TransferPool
) -> None:
    """A fresh controller per episode; its stepwise LSTM choices equal the argmax of the network run
    over the whole observation sequence at once."""
    policy = LearnedPolicy.load(reference_run)
    assert policy.feature_mask == () and policy.feature_names == feature_names(False, PAPER_ACTIONS)
    transfer, settings = pool.transfers[2], cell.settings
    strut = PinocchioStrutPlant(load_plant("ur5"), settings.dt)
    controller = policy.controller()
    episode = execute(
        RetimedTiming(transfer.retimer()),
        strut,
        Payload(3.0),
        transfer.q_start,
        settings,
        controller=controller,
        seed=4,
    )
    q, _ = policy.network(torch.as_tensor(episode.observations, dtype=torch.float32)[None])
    assert controller.actions == q[0].argmax(dim=1).tolist()
    assert episode.scales == pytest.approx(ACTION_SCALES[controller.actions])

    stepped, again = (
        Execution(RetimedTiming(transfer.retimer()), strut, Payload(3.0), transfer.q_start, settings, 4),
        policy.controller(),
    )
    while not stepped.done:
        stepped.step(again(stepped.k, stepped.observation))
    assert again.actions == controller.actions


# --- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("train.lr=-1", "train.lr"),
        ("train.n_envs=many", "train.n_envs"),
        ("train.lrate=0.1", "train.lrate"),
        ("train.time_reward=sometimes", "train.time_reward"),
        ("train.mass_range_kg=[3,1]", "train.mass_range_kg"),
        ("train.velocity_scalings=[0.5,1.5]", "train.velocity_scalings"),
        ("train.actors=often", "train.actors"),
    ],
)
def test_bad_recipe_values_are_one_line_naming_the_key(tmp_path: Path, override: str, key: str) -> None:
    with pytest.raises(InputError) as error:
        load_recipe(_recipe_file(tmp_path), [override])
    assert key in str(error.value) and "\n" not in str(error.value)


def test_actors_with_an_sb3_learner_are_one_line_naming_the_key(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="train.actors") as error:
        load_recipe(_recipe_file(tmp_path), ["train.algorithm=sb3-dqn", "train.actors=true"])
    assert "\n" not in str(error.value)


def test_the_cli_exits_2_on_a_bad_recipe_value(tmp_path: Path) -> None:
    done = evoplan("train", str(_recipe_file(tmp_path)), "--out", str(tmp_path / "run"), "--set", "train.gamma=2")
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "train.gamma" in done.stderr, done.stderr
    assert not (tmp_path / "run").exists()


def test_corrupt_or_mismatched_checkpoints_exit_2_naming_the_file(
    tiny: Recipe, reference_run: Path, tmp_path: Path
) -> None:
    recipe_file = _recipe_file(tmp_path)
    corrupt = tmp_path / "corrupt"
    (corrupt / "checkpoints").mkdir(parents=True)
    (corrupt / "checkpoints" / "episode-0000064.pt").write_bytes(b"not a checkpoint")
    done = evoplan("train", str(recipe_file), "--out", str(corrupt), "--resume")
    assert done.returncode == 2 and "episode-0000064.pt" in done.stderr and done.stderr.count("\n") == 1, done.stderr

    latest = sorted((reference_run / "checkpoints").glob("*.pt"))[-1]
    contents = torch.load(latest, weights_only=True)
    contents["online"]["encoder.0.weight"] = contents["online"]["encoder.0.weight"][:, :23]  # a 23-feature model
    contents["feature_names"] = contents["feature_names"][:23]
    narrow = tmp_path / "narrow"
    (narrow / "checkpoints").mkdir(parents=True)
    torch.save(contents, narrow / "checkpoints" / latest.name)
    done = evoplan("train", str(recipe_file), "--out", str(narrow), "--resume")
    assert done.returncode == 2 and "23 features" in done.stderr and done.stderr.count("\n") == 1, done.stderr

    with pytest.raises(InputError, match="train.lr: differs from the run being resumed"):
        changed = tiny.model_copy(update={"train": tiny.train.model_copy(update={"lr": 0.5})})
        train(Cell.from_recipe(changed), reference_run, resume=True)


def test_missing_corrupt_or_mismatched_models_raise_one_line(reference_run: Path, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no trained model"):
        LearnedPolicy.load(tmp_path)
    shutil.copy(reference_run / "train_log.parquet", tmp_path)
    (tmp_path / "model.pt").write_bytes(b"not a model")
    with pytest.raises(InputError, match="no meta/manifest.json"):
        LearnedPolicy.load(tmp_path)  # a model file that no finished run wrote
    write_manifest(tmp_path)  # from here on each bad model.pt comes with a manifest that agrees with it
    with pytest.raises(InputError, match="not an evoplan model") as error:
        LearnedPolicy.load(tmp_path)
    assert "\n" not in str(error.value)
    contents = torch.load(reference_run / "model.pt", weights_only=True)
    torch.save(contents | {"format": "evoplan-lstm-dqn/1"}, tmp_path / "model.pt")  # an older model file
    write_manifest(tmp_path)
    with pytest.raises(InputError, match="retrain it"):
        LearnedPolicy.load(tmp_path)
    contents["feature_names"] = contents["feature_names"][:23]
    torch.save(contents, tmp_path / "model.pt")
    write_manifest(tmp_path)
    with pytest.raises(InputError, match="23 features"):
        LearnedPolicy.load(tmp_path)
