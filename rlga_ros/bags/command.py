"""``rlga bag info | repair | render``: the ROS-free bag tools (``rlga bag play``: :mod:`rlga_ros.nodes.player`)."""

from __future__ import annotations

import json

from ..core import exit_codes as ec


def info(args) -> int:
    from . import bag_info, format_info

    doc = bag_info(args.bag)
    print(json.dumps(doc, indent=2) if args.json else format_info(doc))
    return ec.OK


def repair(args) -> int:
    from . import repair as repair_bag

    res = repair_bag(args.bag)
    if not res["repaired"]:
        print(f"{res['path']}: nothing to repair ({res['reason']})")
    else:
        print(
            f"{res['path']}: rebuilt from {res['source']} ({res['storage']}): {res['messages']} messages kept, "
            f"{res['unreadable_tail_bytes']} bytes of an unfinished tail dropped; original kept as {res['damaged']}"
        )
    return ec.OK


def render(args) -> int:
    from .view import render as render_bag

    render_bag(args.bag, args.out, map_name=args.map, fps=args.fps, every=args.every, dpi=args.dpi)
    return ec.OK
