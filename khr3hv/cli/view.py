"""`khr3hv view`: dm_control's interactive viewer on the khr3hv.envs walk
environment, driven by a controller (default `table2`) or random actions."""

from __future__ import annotations

import argparse
import os
import sys

from khr3hv.cli import error
from khr3hv.config import EpisodeConfig

HELP = "open dm_control's viewer on an environment (needs a display)"
DESCRIPTION = __doc__


def register(p) -> None:
    """Add the command's arguments to its parser, p."""
    p.add_argument(
        "--terrain",
        default=EpisodeConfig.terrain,  # run's ground
        help=f"preset name or .toml path (default {EpisodeConfig.terrain}, as run)",
    )
    p.add_argument("--seed", type=int, default=0, help="first episode's seed")
    p.add_argument(
        "--policy",
        default="table2",
        help="who acts: a controller (`khr3hv list`; table2) or random",
    )
    p.add_argument(
        "--duration", type=float, default=10.0, help="episode length [s] (10)"
    )


def display_problem(environ=None, platform: str | None = None) -> str | None:
    """Why no window can open here, or None if one may."""
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    gl = environ.get("MUJOCO_GL", "")
    if gl and gl.lower() != "glfw":
        return (
            f"MUJOCO_GL={gl} selects off-screen rendering; the viewer needs a "
            "window: unset MUJOCO_GL or set MUJOCO_GL=glfw"
        )
    if platform.startswith("linux") and not (
        environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY")
    ):
        return (
            "no display: DISPLAY and WAYLAND_DISPLAY are unset, so the viewer "
            "cannot open a window (run it on a desktop, through ssh -X, or "
            "under Xvfb)"
        )
    return None


def handle(args: argparse.Namespace) -> int:
    from khr3hv import config, controllers

    try:  # named as the option, before dm_control and a window are set up
        config.load({}, {"terrain": args.terrain}, labels={"terrain": "--terrain"})
    except config.ConfigError as e:
        return error("view", str(e))
    if args.policy != "random" and args.policy not in controllers.names():
        why = controllers.why_not(args.policy)
        return error("view", f"--policy {args.policy!r}: {why}, or 'random'")
    from khr3hv import envs

    try:
        env = envs.load(
            "walk", terrain=args.terrain, seed=args.seed, duration=args.duration
        )
    except ValueError as e:
        return error("view", str(e))
    problem = display_problem()  # after the arguments: they are named first
    if problem:
        return error("view", problem)
    if args.policy == "random":
        policy = envs.RandomPolicy(env, seed=args.seed)
    else:
        policy = envs.ControllerPolicy(env, args.policy)
    from dm_control import viewer

    try:
        viewer.launch(env, policy=policy)
    except RuntimeError as e:
        error("view", f"the viewer could not open a window: {e}")
        return 1  # it ran and failed, as docs/envs.md says
    return 0
