"""``rlga bag info | play | repair | render``: the rosbag2 tools of the graph's bags."""
from __future__ import annotations

import json

from ..core import exit_codes as ec


def main(args) -> int:
    from . import bag_info, format_info
    if args.bag_cmd == "info":
        info = bag_info(args.bag)
        print(json.dumps(info, indent=2) if args.json else format_info(info))
        return 0
    if args.bag_cmd == "play":
        from ..player import play
        return play(args)
    if args.bag_cmd == "repair":
        from . import repair
        res = repair(args.bag)
        if not res["repaired"]:
            print(f"{res['path']}: nothing to repair ({res['reason']})")
        else:
            print(f"{res['path']}: rebuilt from {res['source']} ({res['storage']}): {res['messages']} messages kept, "
                  f"{res['unreadable_tail_bytes']} bytes of an unfinished tail dropped; original kept as {res['damaged']}")
        return ec.OK
    if args.bag_cmd == "render":
        from .view import render
        render(args.bag, args.out, map_name=args.map, fps=args.fps, every=args.every, dpi=args.dpi)
        return ec.OK
    return ec.FAILURE
