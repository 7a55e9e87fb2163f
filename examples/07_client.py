# /// script
# dependencies = ["graspplan[serve]"]
# ///
"""Query `graspplan serve` from another process: the menu, a grasp for the robot, a reach.

    python examples/07_client.py                          # starts a server on a free port
    python examples/07_client.py --url http://127.0.0.1:8765 [--token T]

The client (graspplan.client.Client) needs only the standard library; a planner in another
language sends the same JSON (see /openapi.json, or the README's curl line).
"""

import argparse
import signal
import subprocess
import sys

from graspplan.client import Client


def start_server() -> tuple[subprocess.Popen, str]:
    """`graspplan serve` on 127.0.0.1, a port the OS picks; waits until it listens."""
    proc = subprocess.Popen([sys.executable, "-m", "graspplan", "serve", "--port", "0",
                             "--robot", "panda", "--workers", "1"],
                            stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()  # "graspplan serve: listening on http://127.0.0.1:PORT …"
    if "listening on" not in line:
        proc.kill()
        raise SystemExit(f"the server did not start: {line!r}")
    return proc, line.split("listening on ", 1)[1].split()[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", help="a running server (default: start one)")
    ap.add_argument("--token", default=None, help="its bearer token, if it has one")
    args = ap.parse_args()
    proc, url = (None, args.url) if args.url else start_server()
    try:
        c = Client(url, token=args.token)
        print(f"server {url}: objects {', '.join(c.objects())}")
        print("hammer grasps:", ", ".join(f"{r['name']} ({r['type']}, w={r['weight']:.2f})"
                                          for r in c.clusters("hammer")))
        hammer = [0.45, 0.05, 0.015, 0.9659, 0.0, 0.0, 0.2588]  # x y z qw qx qy qz, on a table
        sel = c.select(hammer, obj="hammer", robot="panda", table=0.0, n=3)
        best = sel["candidates"][0]
        print(f"best grasp: {best['cluster']}, score {best['score']:+.3f}, "
              f"{sum(sel['reachable'].values())} feasible (reachable, collision-free) of "
              f"{sum(sel['sampled'].values())} sampled in {sel['elapsed_s']:.2f} s")
        print("  grasp pose", " ".join(f"{v:.3f}" for v in best["grasp_pose"]))
        # the reach drives to the best grasp's own vetted configurations, collision-checked
        rep = c.reach(obj="hammer", object_pose=hammer, robot="panda", table=0.0)
        print(f"reach: converged: {rep['converged']}, final error "
              f"{rep['position_error'] * 1e3:.2f} mm in {rep['duration']:.2f} s")
    finally:
        if proc is not None:
            proc.send_signal(signal.SIGTERM)
            proc.wait(60)


if __name__ == "__main__":
    main()
