"""duet plots: figures like the paper's Figs 10-15 from any recorded LCM log.

    build/venv/bin/python tools/plot.py RUN/run.lcmlog [--out DIR]

Reads PLANNER_STATUS (and SIM_TRUTH when present) and writes:
  trajectories_3d.png  end-effector paths of both arms, left base frame (Figs 10-11)
  forces.png           |f_att| and |f_rep| per arm over time (Figs 12-13)
  errors.png           position and yaw error per arm over time (Fig 14)
  dmin.png             inter-arm d_min with d_stop and d_slow (Fig 15)
Prints one line with what it read. Exit 1 if the log has no PLANNER_STATUS.
"""

import argparse
import math
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "build", "lcmtypes", "python"))
os.environ.setdefault("MPLCONFIGDIR", os.path.join(ROOT, "build", "mpl"))

import lcm  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from duet import planner_status_t, sim_truth_t  # noqa: E402

ARMS = ("left", "right")
COLORS = ("tab:blue", "tab:orange")


def norm(v):
    return math.sqrt(sum(x * x for x in v))


def read(path):
    status, truth = [], []
    t0 = None
    for ev in lcm.EventLog(path, "r"):
        if t0 is None:
            t0 = ev.timestamp
        t = (ev.timestamp - t0) * 1e-6
        try:
            if ev.channel == "PLANNER_STATUS":
                status.append((t, planner_status_t.decode(ev.data)))
            elif ev.channel == "SIM_TRUTH":
                truth.append((t, sim_truth_t.decode(ev.data)))
        except ValueError:
            pass  # another type on the channel, or a corrupt event: skip it
    return status, truth


def plot(status, truth, out):
    os.makedirs(out, exist_ok=True)
    ts = [t for t, _ in status]

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for i, arm in enumerate(ARMS):
        xs = [s.arms[i].tool_xyz for _, s in status]
        ax.plot([p[0] for p in xs], [p[1] for p in xs], [p[2] for p in xs], color=COLORS[i], label=arm)
        goals = {tuple(round(g, 3) for g in s.arms[i].goal_xyz) for _, s in status}
        ax.scatter([g[0] for g in goals], [g[1] for g in goals], [g[2] for g in goals],
                   color=COLORS[i], marker="x", s=15)
    ax.set_xlabel("x (m)"); ax.set_ylabel("y (m)"); ax.set_zlabel("z (m)")
    ax.set_title("End-effector trajectories (left base frame); x = goals")
    ax.legend()
    fig.savefig(os.path.join(out, "trajectories_3d.png"), dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for i, arm in enumerate(ARMS):
        axes[i].plot(ts, [norm(s.arms[i].f_att) for _, s in status], label="|f_att|")
        axes[i].plot(ts, [norm(s.arms[i].f_rep) for _, s in status], label="|f_rep|")
        axes[i].plot(ts, [norm(s.arms[i].f_home) for _, s in status], label="|f_home|", alpha=0.7)
        axes[i].set_ylabel(arm + " force")
        axes[i].legend(loc="upper right")
    axes[1].set_xlabel("time (s)")
    fig.suptitle("Attractive and repulsive force magnitudes")
    fig.savefig(os.path.join(out, "forces.png"), dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for i, arm in enumerate(ARMS):
        axes[0].plot(ts, [s.arms[i].pos_err for _, s in status], color=COLORS[i], label=arm)
        axes[1].plot(ts, [math.degrees(abs(s.arms[i].yaw_err)) for _, s in status], color=COLORS[i], label=arm)
    axes[0].set_ylabel("position error (m)")
    axes[1].set_ylabel("yaw error (deg)")
    axes[1].set_xlabel("time (s)")
    axes[0].legend()
    fig.suptitle("Position and yaw error convergence")
    fig.savefig(os.path.join(out, "errors.png"), dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(ts, [s.d_min for _, s in status], label="d_min (planner)")
    if truth:
        ax.plot([t for t, _ in truth], [m.d_min for _, m in truth], label="d_min (sim truth)", alpha=0.7)
    ax.plot(ts, [s.d_stop for _, s in status], "r--", label="d_stop")
    ax.plot(ts, [s.d_slow for _, s in status], "y--", label="d_slow")
    ax.set_xlabel("time (s)"); ax.set_ylabel("distance (m)")
    ax.set_title("Inter-arm minimum distance")
    ax.legend()
    fig.savefig(os.path.join(out, "dmin.png"), dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log")
    ap.add_argument("--out", help="directory for the PNGs (default: beside the log)")
    args = ap.parse_args()
    out = args.out or os.path.dirname(os.path.abspath(args.log))
    status, truth = read(args.log)
    if not status:
        print("plot: %s has no PLANNER_STATUS messages; nothing to plot" % args.log, file=sys.stderr)
        return 1
    plot(status, truth, out)
    dmin = min(s.d_min for _, s in status)
    print("plot: %d planner ticks, %d truth messages, %.1f s, min d_min %.3f m -> %s" %
          (len(status), len(truth), status[-1][0] - status[0][0], dmin, out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
