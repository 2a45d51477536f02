"""The vector environment (issue 21, item 2; docs/gym.md, "Vector environment"):
``gymnasium.make_vec("auvtrack/TrackPath-v0", num_envs=N, vectorization_mode="sync")`` is
gymnasium's SyncVectorEnv of N environments (the batched engine does not exist yet). The
references: a SyncVectorEnv of N single environments built here, and each single
environment stepped on its own with the seed gymnasium gives it (``seed + i``), step for
step through an autoreset, with randomisation on.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytest.importorskip("gymnasium")

import gymnasium
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from auvtrack.gym import ENV_ID, TrackPathEnv

STATIC = "actuators.mode='static'"
#: 0.5 s at 10 Hz: an episode is 5 steps; 12 steps run through two autoresets.
KW: dict[str, Any] = {"overrides": ["duration=0.5", STATIC], "randomize": True}
N, STEPS, SEED = 3, 12, 40


def same(a: Any, b: Any, where: str = "info") -> None:
    """Equal, recursively through dicts and (object) arrays, bit for bit."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert isinstance(b, np.ndarray) and a.shape == b.shape, where
        for i, (x, y) in enumerate(zip(a.ravel(), b.ravel(), strict=True)):
            same(x, y, f"{where}[{i}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            same(x, y, f"{where}[{i}]")
    else:
        np.testing.assert_array_equal(a, b, err_msg=where)


def actions(space: Any) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    return [rng.uniform(space.low, space.high).astype(space.dtype) for _ in range(STEPS)]


def run_vec(env: Any, acts: list[np.ndarray], seed: Any = SEED) -> list[tuple[Any, ...]]:
    out: list[tuple[Any, ...]] = [env.reset(seed=seed)]
    for a in acts:
        out.append(env.step(a))
    return out


@pytest.fixture(scope="module")
def made() -> Any:
    env = gymnasium.make_vec(ENV_ID, num_envs=N, vectorization_mode="sync", **KW)
    yield env
    env.close()


def test_make_vec_is_a_sync_vector_env_of_the_environment(made: Any) -> None:
    assert isinstance(made, SyncVectorEnv) and made.num_envs == N
    assert all(isinstance(e.unwrapped, TrackPathEnv) for e in made.envs)
    assert made.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    single = TrackPathEnv(**KW)
    assert made.single_action_space == single.action_space
    assert made.single_observation_space == single.observation_space


def test_it_equals_sync_vector_env_and_each_single_env_step_for_step(made: Any) -> None:
    ref = SyncVectorEnv([lambda: TrackPathEnv(**KW) for _ in range(N)])
    acts = actions(made.action_space)
    ours, theirs = run_vec(made, acts), run_vec(ref, acts)
    for k, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        for x, y in zip(a, b, strict=True):
            same(x, y, f"step {k}")
    # each environment on its own, with seed SEED + i, autoreset by hand (NEXT_STEP: the
    # step after the end resets and returns the first observation, reward 0, not done)
    trunc_seen = 0
    for i in range(N):
        env = TrackPathEnv(**KW)
        obs, _ = env.reset(seed=SEED + i)
        np.testing.assert_array_equal(ours[0][0][i], obs)
        done = False
        for k, a in enumerate(acts, start=1):
            if done:
                obs, _ = env.reset()
                reward, term, trunc = 0.0, False, False
            else:
                obs, reward, term, trunc, _ = env.step(a[i])
            obs_v, rew_v, term_v, trunc_v, _ = ours[k]
            np.testing.assert_array_equal(obs_v[i], obs, err_msg=f"env {i} step {k}")
            assert (rew_v[i], term_v[i], trunc_v[i]) == (reward, term, trunc), (i, k)
            trunc_seen += bool(trunc)
            done = bool(term or trunc)
    assert trunc_seen >= 2 * N  # two episodes ended (and autoreset) in every environment


def test_each_environment_has_its_own_randomisation(made: Any) -> None:
    """The premise of the comparison: the N environments differ (their seeds draw other
    currents and payloads); given one seed each, they are the same."""
    acts = actions(made.action_space)
    _, info = made.reset(seed=SEED)
    drawn = info["randomized"]
    currents = np.asarray([np.asarray(c) for c in drawn["current_n"]])
    assert len({tuple(c) for c in currents}) == N
    one = [np.repeat(a[:1], N, axis=0) for a in acts[:3]]  # every environment the same action
    out = run_vec(made, one, seed=[SEED] * N)
    obs = out[-1][0]
    for i in range(1, N):
        np.testing.assert_array_equal(obs[i], obs[0])
    out = run_vec(made, one)
    assert not np.array_equal(out[-1][0][1], out[-1][0][0])
