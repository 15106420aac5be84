"""The ``rapolicy`` command line. Subcommands grow with the framework."""

from __future__ import annotations

import argparse
import sys

USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, KeyError)


def _demos(args) -> None:
    from .data.record import record_demos

    s = record_demos(args.task, args.n, args.seed, args.out, noise=args.noise,
                     image_size=None if args.no_images else args.image_size, progress=not args.quiet)
    print(f"recorded {s.episodes} successful {s.task} episodes in {s.attempts} attempts -> {s.out}")


def _render(args) -> None:
    from .render import render_tasks

    for path in render_tasks(args.task, args.out, size=args.size, seed=args.seed, gif=not args.no_gif):
        print(path)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rapolicy", description="RAPolicy on Ray: tasks, demos, training.")
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demos", help="record scripted-expert demonstrations as Arrow files")
    d.add_argument("--task", required=True, help="plug-charger, pick-banana, stack-blocks, wipe-whiteboard, five-task")
    d.add_argument("--n", type=int, default=10, help="successful episodes per prompt (five-task: per prompt)")
    d.add_argument("--seed", type=int, default=0, help="reset seed of the first episode; episode k uses seed+k")
    d.add_argument("--out", required=True, help="empty directory to write meta.json and episode_*.arrow into")
    d.add_argument("--noise", type=float, default=0.0, help="expert action noise std (normalised units)")
    d.add_argument("--image-size", type=int, default=96, help="camera image side (px)")
    d.add_argument("--no-images", action="store_true", help="record proprio/state/actions only")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=_demos)

    r = sub.add_parser("render", help="write a PNG of both cameras per task and a GIF of an expert episode")
    r.add_argument("--task", default="all", help="a task name or 'all'")
    r.add_argument("--out", required=True, help="directory for the images")
    r.add_argument("--size", type=int, default=256, help="image side (px)")
    r.add_argument("--seed", type=int, default=0, help="reset seed")
    r.add_argument("--no-gif", action="store_true", help="skip the expert-episode GIFs")
    r.set_defaults(func=_render)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except USER_ERRORS as e:
        # A user's mistake gets one clear line, not a traceback.
        print(f"rapolicy {args.command}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
