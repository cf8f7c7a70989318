"""A full rollout loop of `mjnav.env` with a simple policy (nothing is trained): steps per second, and a video.

    python examples/rollout.py [SCENE | --circle N] [--seconds 20] [--no-shield] [--video out.mp4] [--world W]

The policy reads only each robot's observation: it steers for the goal, bearing right of a neighbour ahead,
with a little noise; the shield (MA-CLF-QP's safety filter) keeps it safe. Printed: environment steps per
second (one step: every robot's action, sensing and the physics of one control period) and robot-steps per
second; rendering is not timed.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import mjnav
import mjnav.env as mjenv
from mjnav.scenario.parser import loads


def circle(n: int) -> mjnav.Scenario:
    """n robots swapping across a circle 0.65 m apart along it (the scaling benchmark's layout), 50 Hz."""
    radius = max(3.0, n * 0.65 / (2 * math.pi))
    return loads(f'<scenario name="circle_{n}"><robots><circle count="{n}" radius="{radius:.3f}"/></robots>'
                 "</scenario>", base_dir=".")


def policy(observation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Steer for the goal; with a neighbour ahead within a metre, bear right (the observation's nearest slot)."""
    own = dict(zip(mjenv.OWN, observation[: len(mjenv.OWN)], strict=True))
    nearest = dict(zip(mjenv.NEIGHBOR, observation[len(mjenv.OWN): len(mjenv.OWN) + len(mjenv.NEIGHBOR)],
                       strict=True))
    bearing = math.atan2(own["goal_y"], own["goal_x"])
    if nearest["present"] and nearest["x"] > 0 and math.hypot(nearest["x"], nearest["y"]) < 1.0:
        bearing -= 0.8  # to the right of the goal
    speed = min(own["goal_distance"], 1.0) * max(math.cos(bearing), 0.0)
    return np.clip([speed, bearing + rng.normal(0, 0.1)], -1.0, 1.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene", nargs="?", default="circle_15")
    parser.add_argument("--circle", type=int, metavar="N", help="an antipodal circle of N robots instead")
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds")
    parser.add_argument("--no-shield", action="store_true")
    parser.add_argument("--world", choices=("mujoco", "unicycle"), default="mujoco")
    parser.add_argument("--video", help="write the rollout's video here (rendering is not timed)")
    args = parser.parse_args()
    scene = circle(args.circle) if args.circle else args.scene
    env = mjenv.parallel_env(scene, duration=args.seconds, shield=not args.no_shield, world=args.world,
                             render_mode="rgb_array" if args.video else None)
    rng = np.random.default_rng(0)
    observations, _ = env.reset(seed=0)
    frames, steps, touched, rendering = [], 0, 0, 0.0
    started = time.perf_counter()
    while env.agents:
        actions = {agent: policy(observations[agent], rng) for agent in env.agents}
        observations, _, _, _, infos = env.step(actions)
        touched += sum(info["contacts"] for info in infos.values())
        steps += 1
        if args.video and steps % 2 == 0:  # 25 frames a second at 50 Hz
            drawn = time.perf_counter()
            frames.append(env.render())
            rendering += time.perf_counter() - drawn
    elapsed = time.perf_counter() - started - rendering
    n = len(env.possible_agents)
    arrived = int(np.sum(env.sim.reached))
    print(f"{env.scenario.name}: {n} robots, {steps} steps ({env.sim.time:.1f} s simulated, {args.world}, shield "
          f"{'off' if args.no_shield else 'on'}): {steps / elapsed:.1f} env steps/s, {steps * n / elapsed:.0f} "
          f"robot-steps/s, {env.sim.time / elapsed:.2f}x real time; {arrived}/{n} arrived, {touched} contact steps")
    if args.video:
        from pathlib import Path

        from mjnav.render import VideoOptions, video_file

        with video_file(Path(args.video), VideoOptions()) as writer:  # mjnav's ffmpeg and mp4 settings
            for frame in frames:
                writer.add_image(frame)
        print(f"video: {args.video}")
    env.close()


if __name__ == "__main__":
    main()
