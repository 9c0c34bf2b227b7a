"""The Gymnasium environment ``hcvstr/GridMaze-v0``: a random agent, then an hcvstr rat.

``import hcvstr.gym`` registers the environment (``docs/gym.md``). The random agent draws among the
moves the action mask allows. The rat learns the maze with hcvstr's compiled loop
(:meth:`hcvstr.Rat.train`) and then acts through the environment step by step, greedily on its
decision values ``rat.V`` (indexed by the environment's observation, the state). The last frame
is rendered as an ``rgb_array`` image (what ``gymnasium.wrappers.RecordVideo`` records).

Run: ``python examples/gym_agents.py [OUT_DIR]`` (a few seconds once compiled).
"""

import sys
from pathlib import Path

import gymnasium
import numpy as np

import hcvstr.gym  # noqa: F401  (registers hcvstr/GridMaze-v0)
from hcvstr import GridWorld, Rat

LAYOUT = """
#########
#A.....B#
####C####
####.####
####S####
#########
"""


def episode(env, act, seed=None):
    """Run one episode with the policy ``act(obs, info)``; (steps, return, reached the goal)."""
    obs, info = env.reset(seed=seed)
    total, steps = 0.0, 0
    while True:
        obs, r, terminated, truncated, info = env.step(act(obs, info))
        total, steps = total + r, steps + 1
        if terminated or truncated:
            return steps, total, terminated


env = gymnasium.make("hcvstr/GridMaze-v0", layout=LAYOUT, goal="A", max_steps=60,
                     render_mode="rgb_array")
rng = np.random.default_rng(0)
random_agent = lambda obs, info: int(rng.choice(np.flatnonzero(info["action_mask"])))  # noqa: E731
runs = [episode(env, random_agent, seed=k) for k in range(5)]
print("random agent: steps", [s for s, _, _ in runs], "reached", sum(t for *_, t in runs), "of 5")

rat = Rat(GridWorld(LAYOUT, rewards={"max_steps": 60}), "vte-dyna-q",
          rng=np.random.default_rng(1))
rat.train(40, goal="A")                          # learns in its own (identical) world


def rat_agent(obs, info):
    """The rat's greedy choice among the allowed moves."""
    return int(np.argmax(np.where(info["action_mask"] > 0, rat.V[obs], -np.inf)))


steps, total, reached = episode(env, rat_agent, seed=0)
print(f"hcvstr rat: {steps} steps, return {total:.2f}, reached the goal: {reached}")
frame = env.render()
print("rgb_array frame", frame.shape, frame.dtype)
out = Path(sys.argv[1] if len(sys.argv) > 1 else "examples-output")
out.mkdir(parents=True, exist_ok=True)
np.save(out / "last_frame.npy", frame)
