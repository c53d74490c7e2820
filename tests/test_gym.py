"""The Gymnasium environment evoplan/StrutTransfer-v0 and the Stable-Baselines3 learners (issue 13).

The environment is an adapter over the trainer's TransferEnv: the ecosystem's checkers pass, a seed
fixes the episode sequence, the per-step rewards add up to the trainer's episode result, the true
payload is in ``info`` only, and an SB3 run writes a run folder that ``evoplan eval`` accepts.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pandas as pd
import pytest
from conftest import TINY_RECIPE
from evoplan_run import evoplan, evoplan_main
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from evoplan_cli.learning.env import EpisodeSampler
from evoplan_cli.learning.gym_env import ENV_ID, StrutTransferEnv
from evoplan_cli.learning.policy import LearnedPolicy


@pytest.fixture(scope="module")
def pool_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("pool")


@pytest.fixture(scope="module")
def env(tiny_recipe: Path, pool_dir: Path) -> gymnasium.Env:
    return gymnasium.make(ENV_ID, recipe=str(tiny_recipe), pool_dir=pool_dir)


def _trajectory(env: gymnasium.Env, seed: int, episodes: int = 3) -> list[tuple]:
    """(observation, action, reward, terminated, mass) of every step of ``episodes`` episodes after
    ``reset(seed)``, actions drawn from a generator of the same seed."""
    rng, steps = np.random.default_rng(seed), []
    observation, info = env.reset(seed=seed)
    for _ in range(episodes):
        terminated = False
        while not terminated:
            action = int(rng.integers(env.action_space.n))
            next_observation, reward, terminated, truncated, info = env.step(action)
            steps.append((observation.copy(), action, reward, terminated, info["mass_kg"]))
            assert not truncated
            observation = next_observation
        observation, info = env.reset()
    return steps


def test_the_ecosystem_checkers_pass(env: gymnasium.Env) -> None:
    """Gymnasium's and Stable-Baselines3's checkers, with no warning but the unbounded features'."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gymnasium_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
    other = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert other == []
    assert env.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP


def test_reset_with_a_seed_replays_the_same_trajectories(env: gymnasium.Env) -> None:
    first, again, other = _trajectory(env, 7), _trajectory(env, 7), _trajectory(env, 8)
    assert len(first) == len(again)
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:] == b[1:]
    assert [s[4] for s in first] != [s[4] for s in other]


def test_episodes_are_the_trainers_and_rewards_add_up_to_its_result(env: gymnasium.Env) -> None:
    """reset(seed=s) draws the episodes of the trainer's EpisodeSampler(seed=s); the step rewards are
    the result's rewards (the trainer's replay), the result's observations those the agent got."""
    raw: StrutTransferEnv = env.unwrapped
    sampler = EpisodeSampler(raw.cell.recipe.train, raw.cell.settings.violation_n, 11)
    observation, info = env.reset(seed=11)
    for _ in range(3):
        spec = sampler.sample(raw.pool)
        assert info["mass_kg"] == spec.payload.mass_kg
        assert info["transfer"] == raw.pool.transfers[spec.transfer].name
        observations, rewards, terminated = [observation], [], False
        while not terminated:
            observation, reward, terminated, _, info = env.step(2)
            rewards.append(reward)
            observations.append(observation)
        result = info["result"]
        assert result.spec == spec
        np.testing.assert_allclose(rewards, result.rewards, rtol=1e-6, atol=1e-7)
        np.testing.assert_array_equal(np.array(observations[:-1]), result.observations)
        assert info["violations"] == int(result.violated.sum()) and info["dropped"] == result.dropped
        assert info["executed_time_s"] == result.executed_time_s and info["time_ratio"] == result.time_ratio
        observation, info = env.reset()


def test_the_payload_is_in_info_never_in_the_observation(tiny_recipe: Path, pool_dir: Path) -> None:
    """With every sensor group masked and no preview the observation is all zeros whatever the payload,
    while info carries each episode's own true mass (the observation is built by the ObservationBuilder only)."""
    masked = "execution.feature_mask=[force, torque, velocity, accel, q, qd]"
    env = gymnasium.make(ENV_ID, recipe=str(tiny_recipe), overrides=[masked], pool_dir=pool_dir)
    masses, observation = set(), None
    observation, info = env.reset(seed=0)
    for _ in range(3):
        terminated = False
        while not terminated:
            assert not observation.any()
            observation, _, terminated, _, info = env.step(0)
            masses.add(info["mass_kg"])
        observation, info = env.reset()
    assert len(masses) == 3 and env.observation_space.shape == (24,)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_steps_every_environment_and_autoresets(tiny_recipe: Path, pool_dir: Path, mode: str) -> None:
    """Two environments seeded s, s+1 equal two single environments reset with those seeds; a finished
    one starts its next episode at the following step (next-step autoreset)."""
    envs = gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode=mode, recipe=str(tiny_recipe), pool_dir=pool_dir)
    singles = [gymnasium.make(ENV_ID, recipe=str(tiny_recipe), pool_dir=pool_dir) for _ in range(2)]
    try:
        observations, _ = envs.reset(seed=5)
        single = [env.reset(seed=5 + i)[0] for i, env in enumerate(singles)]
        np.testing.assert_array_equal(observations, np.stack(single))
        ended, restarted = np.zeros(2, bool), 0
        for _ in range(30):
            observations, rewards, terminated, _, _ = envs.step(np.array([1, 4]))
            for i, env in enumerate(singles):
                if ended[i]:
                    expected, restarted = env.reset()[0], restarted + 1
                    assert rewards[i] == 0.0 and not terminated[i]
                else:
                    expected, reward, _, _, _ = env.step([1, 4][i])
                    assert rewards[i] == pytest.approx(reward)
                np.testing.assert_array_equal(observations[i], expected)
            ended = terminated.copy()
        assert restarted >= 2
    finally:
        envs.close()


@pytest.mark.slow
@pytest.mark.parametrize(("algorithm", "workers"), [("sb3-recurrent-ppo", 0), ("sb3-dqn", 4), ("sb3-qrdqn", 0)])
def test_an_sb3_run_writes_a_run_folder_that_eval_accepts(tmp_path: Path, algorithm: str, workers: int) -> None:
    """A tiny SB3 training through the CLI (in-process, or one worker process per environment): model.pt +
    the SB3 zip, a train_log row per episode, and an evaluation of it as 'proposed' beside the lstm-dqn-free
    baselines, then beside itself by name."""
    recipe = tmp_path / "tiny.yaml"
    recipe.write_text(TINY_RECIPE)
    run = tmp_path / "run"
    sets = ["--set", f"train.algorithm={algorithm}", "--set", f"train.workers={workers}"]
    result = evoplan("train", str(recipe), "--out", str(run), *sets, "--quiet")
    assert result.returncode == 0, result.stderr
    assert (run / "model.pt").is_file() and (run / "sb3_model.zip").is_file()
    log = pd.read_parquet(run / "train_log.parquet")
    steps = pd.read_parquet(run / "steps.parquet")
    assert list(log.episode_index) == list(range(24))
    assert steps.groupby("episode_index")["next.reward"].sum().to_numpy() == pytest.approx(log["return"], abs=1e-4)
    policy = LearnedPolicy.load(run)
    assert policy.algorithm == algorithm
    out = tmp_path / "eval"
    result = evoplan("eval", str(recipe), "--model", str(run), "--model", f"again={run}", "--out", str(out))
    assert result.returncode == 0, result.stderr
    episodes = pd.read_parquet(out / "episodes.parquet")
    episodes = episodes[episodes.path_set == "meander"]  # the held-out transfers' runs come on top
    proposed, again = episodes[episodes.method == "proposed"], episodes[episodes.method == "again"]
    assert len(proposed) == len(again) == 3  # two trials and the paper's case
    assert proposed.actions.map(len).min() > 0
    np.testing.assert_array_equal(proposed.executed_time_s.to_numpy(), again.executed_time_s.to_numpy())


def test_bad_algorithm_and_model_names_exit_2_with_one_line(tmp_path: Path, tiny_recipe: Path) -> None:
    cases = [
        ("train", str(tiny_recipe), "--out", str(tmp_path / "r"), "--set", "train.algorithm=sb3-a2c"),
        ("eval", str(tiny_recipe), "--model", f"ppo={tmp_path}"),
        ("eval", str(tiny_recipe), "--model", str(tmp_path), "--model", f"oracle={tmp_path}"),
        ("eval", str(tiny_recipe), "--model", str(tmp_path), "--model", f"bad/name={tmp_path}"),
    ]
    for args in cases:
        code, _, err = evoplan_main(*args)
        assert code == 2, (args, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "train.algorithm" in evoplan_main(*cases[0])[2]
