#!/usr/bin/python3
"""Submits a sweep, follows it, and prints dim_C of joint 1 against r per robot.

    export CLPSWEEP_SERVER=127.0.0.1:7461 CLPSWEEP_CLIENT_TOKEN=$(cat client.token)
    PYTHONPATH=client/python /usr/bin/python3 client/python/examples/submit_and_plot.py \
        examples/small-sweep.json

(or, after `pip install -e client/python`, with that environment's python).
With matplotlib installed (python3-matplotlib), --plot FILE.png draws the curves.
Every module it needs is checked before anything is submitted.
"""

import argparse
import sys

try:
    import clpsweep  # first: it says what is missing, and how to install it
    import numpy as np
except ImportError as e:
    sys.exit(f"submit_and_plot.py: {e}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("spec", help="a sweep file (docs/SWEEP-FORMAT.md)")
    parser.add_argument("--server", help="host:port (default $CLPSWEEP_SERVER or 127.0.0.1:7461)")
    parser.add_argument("--metric", default="dim_c")
    parser.add_argument("--joint", type=int, default=1)
    parser.add_argument("--plot", metavar="PNG", help="draw the curves with matplotlib")
    args = parser.parse_args(argv)
    if args.plot:
        try:
            import matplotlib  # noqa: F401 (checked now, used at the end)
        except ImportError:
            print("submit_and_plot.py: --plot needs matplotlib: apt-get install "
                  "python3-matplotlib (nothing was submitted)", file=sys.stderr)
            return 1
    np.set_printoptions(precision=4, linewidth=120)

    with clpsweep.Client(args.server) as client:
        sweep = client.submit(args.spec)
        print(f"sweep {sweep} submitted")
        final = client.wait(sweep, progress=lambda s: print(
            f"  {s['state']:9s} {s['points_done']}/{s['points_total']} points "
            f"({s['points_ok']} OK, {s['points_singular']} SINGULAR, {s['points_diverged']} "
            f"DIVERGED, {s['points_failed']} FAILED; {s['points_cached']} cached)"))
        if final["state"] != "DONE":
            print(f"sweep {sweep} ended {final['state']}", file=sys.stderr)
            return 1
        surface = client.surface(sweep, args.metric, x="r", joint=args.joint)
    for series in surface:
        print(f"{series.labels}:\n  r     = {series.x}\n  {args.metric} = {series.values}")
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        for series in surface:
            plt.plot(series.x, series.values, "o-", label=", ".join(
                f"{k}={v}" for k, v in series.labels.items()) or args.metric)
        plt.xlabel("r (m)")
        plt.ylabel(f"{args.metric} (joint {args.joint})")
        plt.legend()
        plt.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
