"""duet plots: figures like the paper's Figs 10-15 from any recorded LCM log.

    build/venv/bin/python tools/plot.py RUN/run.lcmlog [--out DIR]

Reads PLANNER_STATUS (and SIM_TRUTH when present) and writes:
  trajectories_3d.png  end-effector paths of both arms, left base frame (Figs 10-11)
  forces.png           |f_att| and |f_rep| per arm over time (Figs 12-13)
  errors.png           position and yaw error per arm over time (Fig 14)
  dmin.png             inter-arm d_min with d_stop and d_slow (Fig 15), each curve named
                       by what it measures: the planner's link centre lines
                       (PLANNER_STATUS.d_min) and, in simulation, the simulator's link
                       surfaces (SIM_TRUTH.d_min) and centre lines (SIM_TRUTH.d_min_axes);
                       centre lines minus surfaces is the two closest links' radii
                       (~70 mm), measured on the log and written on the plot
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
DMIN_PLANNER = "planner: link centre lines (PLANNER_STATUS.d_min)"
DMIN_SIM_SURFACES = "simulator: link surfaces (SIM_TRUTH.d_min)"
DMIN_SIM_AXES = "simulator: link centre lines (SIM_TRUTH.d_min_axes)"
DSTOP = "d_stop (applies to the planner's centre lines)"
DSLOW = "d_slow (applies to the planner's centre lines)"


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


def median(xs):
    xs = sorted(xs)
    n = len(xs)
    return None if n == 0 else (xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2]))


def dmin_offset(status, truth):
    """Median of planner centre-line d_min minus the simulator's surface d_min at the
    nearest earlier SIM_TRUTH, m (None without truth): the two closest links' radii."""
    if not truth:
        return None
    diffs, j = [], 0
    for t, s in status:
        while j + 1 < len(truth) and truth[j + 1][0] <= t:
            j += 1
        if truth[j][0] <= t:
            diffs.append(s.d_min - truth[j][1].d_min)
    return median(diffs)


def dmin_figure(status, truth):
    """The d_min curves and the note under the plot: [(times, values, label, style)], note."""
    ts = [t for t, _ in status]
    curves = [(ts, [s.d_min for _, s in status], DMIN_PLANNER, {})]
    note = ("Centre lines: distance between the links' axis segments (the paper's model, what the planner "
            "uses).\nSurfaces: between the links' capsules in the simulator, smaller by the two links' radii.")
    if truth:
        tt = [t for t, _ in truth]
        curves.append((tt, [m.d_min for _, m in truth], DMIN_SIM_SURFACES, {"alpha": 0.8}))
        if any(m.d_min_axes != 0.0 for _, m in truth):
            curves.append((tt, [m.d_min_axes for _, m in truth], DMIN_SIM_AXES, {"alpha": 0.6, "ls": ":"}))
        off = dmin_offset(status, truth)
        if off is not None:
            note += "\nHere planner centre lines - simulator surfaces = %.0f mm (median): the link radii." % (off * 1e3)
    curves.append((ts, [s.d_stop for _, s in status], DSTOP, {"color": "r", "ls": "--"}))
    curves.append((ts, [s.d_slow for _, s in status], DSLOW, {"color": "y", "ls": "--"}))
    return curves, note


def plot(status, truth, out):
    """Writes the four PNGs into `out`; returns {figure: (legend labels, note)}."""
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

    fig, ax = plt.subplots(figsize=(10, 6.5))
    curves, note = dmin_figure(status, truth)
    for xs, ys, label, style in curves:
        ax.plot(xs, ys, label=label, **style)
    ax.set_xlabel("time (s)"); ax.set_ylabel("distance (m)")
    ax.set_title("Inter-arm minimum distance")
    # Legend and note below the axes, where they hide no curve.
    legend = ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, -0.12), ncol=2)
    fig.text(0.01, 0.01, note, fontsize=8, va="bottom")
    fig.subplots_adjust(bottom=0.31)
    fig.savefig(os.path.join(out, "dmin.png"), dpi=110)
    plt.close(fig)
    return {"dmin": ([t.get_text() for t in legend.get_texts()], note)}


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
    off = dmin_offset(status, truth)
    print("plot: %d planner ticks, %d truth messages, %.1f s, min d_min %.3f m (centre lines)%s -> %s" %
          (len(status), len(truth), status[-1][0] - status[0][0], dmin,
           "; centre lines - surfaces %.0f mm (median)" % (off * 1e3) if off is not None else "", out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
