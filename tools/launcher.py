"""duet launcher: runs the simulated cell (or any subset of its processes) end to end.

Starts duet-sim, two duet-kortex, duet-detector and duet-control (each only if built),
plus the recorder (tools/recorder.py: every channel into run.lcmlog, CAMERA decimated to
--camera-hz), inside a private network namespace by default, waits for each one's
"ready" line, restarts a crashed process with backoff (10 ms doubling to 1 s, reset
after 10 s of healthy running), shows live progress from SIM_TRUTH and PLANNER_STATUS,
and stops everything cleanly on completion or Ctrl-C. Every run writes a directory
with the LCM log, each process's output, the plots (tools/plot.py) and cell.mp4
(tools/video.py); the launcher keeps the newest --keep-runs run directories.

Exit status: duet-sim's (0 = all objects sorted), 130 after Ctrl-C, 1 on a failure to
start, 2 when the config file is wrong (read through duet-config, before anything starts).
"""

import argparse
import ctypes
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import processes  # noqa: E402  (tools/processes.py: the process table)
sys.path.insert(0, os.path.join(ROOT, "build", "lcmtypes", "python"))

STATE_NAMES = ["IDLE", "PICK", "PICK_LOCK", "GRIP", "PLACE", "PLACE_LOCK", "UNGRIP", "DONE"]
BACKOFF_MIN_S, BACKOFF_MAX_S, HEALTHY_RESET_S = 0.010, 1.0, 10.0
CONFIG_ERROR = 2  # exit status of a duet process whose config or credentials are wrong
# Camera frames kept in run.lcmlog per second of camera time. A frame is ~83 kB (README,
# "Images on the bus"); measured on the default 100 s `make sim`: the other channels are
# 16 MB, the camera 246 MB at 30 Hz, 16.8 MB at 2 Hz (run.lcmlog 32.8 MB), so 1.5 Hz
# keeps the run under 30 MB (about 29 MB).
CAMERA_HZ_DEFAULT = 1.5
KEEP_RUNS_DEFAULT = 20
RECORDER = "recorder"
RECORDER_DISK_FULL = 3  # tools/recorder.py EXIT_DISK_FULL
# The launcher's own run directory names (runs/<date-time>[-N]); only these are pruned.
RUN_NAME = re.compile(r"^\d{8}-\d{6}(-\d+)?$")
PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _die_with_launcher():
    """In the child: a SIGTERM when the launcher dies, even by SIGKILL (no orphans)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass


def log(msg):
    """One line, stamped like duet's C processes (UTC, ms, ISO 8601)."""
    now = time.time()
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(now)) + ".%03dZ" % (int(now * 1000) % 1000)
    sys.stderr.write("%s launcher: %s\n" % (stamp, msg))
    sys.stderr.flush()


class Proc:
    """One supervised process. Output goes to RUN/<name>.log; readiness is a line."""

    def __init__(self, name, argv, ready, run_dir, final=False, restart=True, nice=0):
        self.name, self.argv, self.ready = name, argv, ready
        self.nice = nice            # added to the child's niceness (tools/processes.py)
        self.final = final          # its exit ends the run (duet-sim); killed by a signal, it is restarted
        self.restart = restart
        self.log_path = os.path.join(run_dir, name + ".log")
        self.popen = None
        self.started_at = 0.0
        self.backoff = BACKOFF_MIN_S
        self.restarts = 0
        self.ready_event = threading.Event()
        self.next_start = 0.0
        self.keep = None            # a file the process writes that a restart must keep
        self.output_lost = False    # its log file could not be written
        self.gave_up = None         # why it is no longer restarted (None: it is)

    def start(self):
        self.ready_event.clear()
        if self.keep and os.path.exists(self.keep):
            # A restart must not overwrite what the last run of this process recorded.
            os.replace(self.keep, "%s.%d" % (self.keep, self.restarts))
        try:
            logf = open(self.log_path, "ab")
        except OSError as e:
            log("cannot open %s (%s): %s output is discarded" % (self.log_path, e.strerror or e, self.name))
            logf, self.output_lost = None, True
        nice = self.nice

        def child_setup():
            _die_with_launcher()
            if nice:
                os.nice(nice)

        self.popen = subprocess.Popen(self.argv, cwd=ROOT, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, start_new_session=True,
                                      preexec_fn=child_setup)
        self.started_at = time.monotonic()
        threading.Thread(target=self._pump, args=(self.popen, logf), daemon=True).start()

    def _pump(self, popen, logf):
        """Copies the child's output to its log. A log that cannot be written (a full disk)
        is reported once and the output is drained unwritten: a child never blocks on a
        full pipe, and readiness is still seen."""
        for line in iter(popen.stdout.readline, b""):
            if logf is not None:
                try:
                    logf.write(line)
                    logf.flush()
                except OSError as e:
                    log("cannot write %s (%s): %s output is discarded from now on" %
                        (self.log_path, e.strerror or e, self.name))
                    self.output_lost = True
                    try:
                        logf.close()
                    except OSError:
                        pass
                    logf = None
            if self.ready and self.ready.encode() in line:
                self.ready_event.set()
        if logf is not None:
            try:
                logf.close()
            except OSError:
                pass

    def wait_ready(self, timeout):
        if not self.ready:
            return True
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.ready_event.wait(0.05):
                return True
            if self.popen.poll() is not None:
                return False
        return False

    def stop(self, sig=signal.SIGTERM):
        if self.popen and self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                pass


def have_python_lcm():
    try:
        import lcm  # noqa: F401  (the tools venv from make deps)
        return True
    except ImportError:
        return False


def is_logger(p):
    return p.name in (RECORDER, "lcm-logger")


def in_netns():
    return os.environ.get("DUET_NETNS") == "1"


def build_procs(args, run_dir):
    """The run's processes from the process table (tools/processes.py, which the cell's
    systemd units come from too), each only if built, plus the options of this run."""
    bin_dir = os.path.join(ROOT, "build", "bin")
    values = {"bin": bin_dir, "config": args.config, "run": run_dir, "root": ROOT,
              "python": sys.executable, "speed": str(args.speed),
              "camera_hz": "%g" % getattr(args, "camera_hz", CAMERA_HZ_DEFAULT),
              "journal": os.path.join(run_dir, "duet-control.journal")}
    exists = lambda path: os.access(path, os.X_OK)
    procs = []
    for e in processes.launcher_entries(values):
        argv = list(e["argv"])
        if e["name"] == RECORDER and not have_python_lcm():
            logger = "/usr/bin/lcm-logger"
            if not exists(logger):
                continue
            # Without the tools venv: lcm-logger, which cannot decimate, so no camera frames
            # at all (-v -c CAMERA: every channel but CAMERA). -a: a restarted logger appends
            # (LCM's reader resynchronises after a record cut by a kill); -f would truncate.
            log("the Python tools (make deps) are missing: lcm-logger records every channel but CAMERA")
            procs.append(Proc("lcm-logger", [logger, "-a", "-v", "-c", "CAMERA",
                                             os.path.join(run_dir, "run.lcmlog")],
                              "Opening log file", run_dir))
            continue
        if argv[0].startswith(bin_dir + os.sep) and not exists(argv[0]):
            continue
        # This run's options, beyond the table's arguments.
        if e["name"] == "duet-sim":
            if args.headless:
                argv.append("--headless")
            if args.scenario:
                argv += ["--scenario", args.scenario]
            elif args.random is not None:
                argv += ["--random", str(args.random), "--objects", str(args.objects)]
            if args.time_limit:
                argv += ["--time-limit", str(args.time_limit)]
        if e["name"] == "duet-control" and args.mode:
            argv += ["--mode", args.mode]
        p = Proc(e["name"], argv, e["ready"], run_dir, final=e["final"], restart=e["restart"], nice=e["nice"])
        p.keep = e["keep"]  # duet-control's journal: a restart keeps the last one's
        procs.append(p)
    return procs


class Progress:
    """Latest SIM_TRUTH and PLANNER_STATUS, and whether duet-control says the cell makes
    no progress (its heartbeat's message), read on a background thread."""

    def __init__(self):
        self.truth = None
        self.status = None
        self.stuck = None     # duet-control's "no progress for N s: ..." while it lasts
        self.stuck_seen = None  # the last such message, for the summary
        self.lc = None
        try:
            import lcm  # noqa: F401  (venv from make deps)
            from duet import heartbeat_t, planner_status_t, sim_truth_t
            self.lc = lcm.LCM()
            self.lc.subscribe("HEARTBEAT", lambda c, d: self._heartbeat(heartbeat_t.decode(d)))
            self.lc.subscribe("SIM_TRUTH", lambda c, d: setattr(self, "truth", sim_truth_t.decode(d)))
            self.lc.subscribe("PLANNER_STATUS",
                              lambda c, d: setattr(self, "status", planner_status_t.decode(d)))
            threading.Thread(target=self._loop, daemon=True).start()
        except Exception as e:  # progress is a convenience: never fail the run on it
            log("no live progress (%s); run 'make deps' for the Python tools" % e)

    def _heartbeat(self, hb):
        if hb.process != "duet-control":
            return
        msg = hb.message or ""
        self.stuck = msg.split(";")[0] if msg.startswith("no progress for") else None
        if self.stuck:
            self.stuck_seen = self.stuck

    def _loop(self):
        while True:
            try:
                self.lc.handle_timeout(200)
            except Exception:
                time.sleep(0.2)

    def line(self, elapsed):
        parts = ["%6.1fs" % elapsed]
        t = self.truth
        if t is not None:
            parts.append("sorted %d remaining %d contacts %d d_min %.3f m" %
                         (t.sorted, t.remaining, t.contacts, t.d_min))
        s = self.status
        if s is not None:
            for i, arm in enumerate(("left", "right")):
                a = s.arms[i]
                name = STATE_NAMES[a.state] if 0 <= a.state < len(STATE_NAMES) else "?"
                parts.append("%s %s%s" % (arm, name, "*" if a.lock else ""))
        if self.stuck:
            parts.append("STUCK: " + self.stuck)
        return " | ".join(parts)


def supervise(args, procs, run_dir):
    stopping = {"flag": False, "sig": 0}

    def on_signal(sig, frame):
        stopping["flag"], stopping["sig"] = True, sig
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    # Start in order, each after the previous one is ready.
    for p in procs:
        p.start()
        if not p.wait_ready(args.ready_timeout):
            code = p.popen.poll()
            why = ("exited with status %d" % code) if code is not None else \
                  ("did not become ready within %.0f s" % args.ready_timeout)
            tail = open(p.log_path, errors="replace").read().strip().splitlines()[-1:] or [""]
            log("%s %s: %s (full output: %s)" % (p.name, why, tail[0], p.log_path))
            return shutdown(procs, 1)
        log("%s ready (pid %d)" % (p.name, p.popen.pid))
        if stopping["flag"]:
            return shutdown(procs, 130)
    progress = Progress()
    t0 = time.monotonic()
    last_print = 0.0
    final = next((p for p in procs if p.final), None)
    tty = sys.stdout.isatty() and not args.headless
    rc = 0
    while True:
        if stopping["flag"]:
            rc = 130
            break
        now = time.monotonic()
        for p in procs:
            code = p.popen.poll() if p.popen else None
            if p.popen is None or code is None:
                if p.popen is None and now >= p.next_start and not p.gave_up:
                    p.start()
                    log("%s restarted (restart %d)" % (p.name, p.restarts))
                continue
            if p.final and code >= 0:
                rc = code
                log("%s exited with status %d" % (p.name, code))
                stopping["flag"] = True
                break
            if p.gave_up:
                continue
            if code == CONFIG_ERROR and not is_logger(p):
                # A bad config or a refused password: a restart cannot fix it (as systemd's
                # RestartPreventExitStatus=2). The run ends, saying what the process said.
                tail = open(p.log_path, errors="replace").read().strip().splitlines()[-1:] or [""]
                log("%s exited with status 2, a configuration error: %s (fix it and run again)" %
                    (p.name, tail[0].strip()))
                p.gave_up = "configuration error (status 2)"
                rc = 1
                stopping["flag"] = True
                break
            if is_logger(p) and ((p.name == RECORDER and code == RECORDER_DISK_FULL) or disk_full(run_dir)):
                # Restarting would only crash-loop: the cell runs on without its log.
                p.gave_up = "disk full after %.1f s: run.lcmlog holds only what came before" % (now - t0)
                log("%s exited with status %d and the disk is full; logging stopped, "
                    "the cell runs on (free space in %s)" % (p.name, code, run_dir))
                continue
            if now - p.started_at > HEALTHY_RESET_S:
                p.backoff = BACKOFF_MIN_S
            log("%s exited with status %d; restarting in %.0f ms" % (p.name, code, p.backoff * 1e3))
            p.popen, p.next_start = None, now + p.backoff
            p.restarts += 1
            p.backoff = min(p.backoff * 2, BACKOFF_MAX_S)
        if stopping["flag"] and rc != 130:
            break
        if final is None and args.time_limit and now - t0 > args.time_limit:
            break
        if now - last_print >= (0.25 if tty else 2.0):
            line = progress.line(now - t0)
            if tty:
                sys.stdout.write("\r\033[K" + line)
            else:
                sys.stdout.write(line + "\n")
            sys.stdout.flush()
            last_print = now
        time.sleep(0.01)
    if tty:
        sys.stdout.write("\n")
    rc = shutdown(procs, rc)
    # duet-sim's own last line is the authoritative result (the bus may lag behind).
    result = ""
    if final is not None and os.path.exists(final.log_path):
        lines = [l for l in open(final.log_path, errors="replace") if l.startswith("duet-sim: result=")]
        result = lines[-1].strip() if lines else ""
    t = progress.truth
    if progress.stuck_seen:
        print("stuck: duet-control reported %s" % progress.stuck_seen)
    for p in procs:
        if p.gave_up:
            print("lost: %s %s" % (p.name, p.gave_up))
        if p.output_lost:
            print("lost: %s output after its log could not be written (%s)" % (p.name, p.log_path))
    if result:
        print("summary: %s (elapsed %.1f s)" % (result[len("duet-sim: "):], time.monotonic() - t0))
    elif t is not None:
        print("summary: sorted %d remaining %d contacts %d elapsed %.1f s" %
              (t.sorted, t.remaining, t.contacts, time.monotonic() - t0))
    return rc


def shutdown(procs, rc):
    for p in reversed(procs):
        p.stop(signal.SIGINT if is_logger(p) else signal.SIGTERM)
    end = time.monotonic() + 3.0
    for p in procs:
        if p.popen:
            try:
                p.popen.wait(max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.stop(signal.SIGKILL)
                p.popen.wait()
    return rc


def disk_full(path, reserve=16 << 20):
    """Under `reserve` bytes free where the run is recorded."""
    try:
        st = os.statvfs(path)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < reserve


def new_run_dir(parent):
    """parent/<date-time>, with -2, -3 ... when a run of the same second exists: a new
    run never writes into an old one's directory."""
    base = os.path.join(parent, time.strftime("%Y%m%d-%H%M%S"))
    path, n = base, 1
    while True:
        try:
            os.makedirs(path)
            return path
        except FileExistsError:
            n += 1
            path = "%s-%d" % (base, n)


def prune_runs(current, keep):
    """Keeps the newest `keep` run directories beside `current` (the current one
    included, and never removed); older ones go, oldest first. Only directories named
    like the launcher's own (<date-time>[-N]) are counted or removed. keep = 0 keeps
    all. Returns the removed paths."""
    if keep <= 0:
        return []
    parent = os.path.dirname(os.path.abspath(current))
    cur = os.path.realpath(current)

    def order(name):  # 20261217-130052-10 after 20261217-130052-9
        stamp, _, n = name.partition("-")[2].partition("-")
        return (name[:8], stamp, int(n) if n else 1)
    try:
        names = sorted((n for n in os.listdir(parent) if RUN_NAME.match(n)
                        and os.path.isdir(os.path.join(parent, n))
                        and not os.path.islink(os.path.join(parent, n))), key=order)
    except OSError:
        return []
    others = [n for n in names if os.path.realpath(os.path.join(parent, n)) != cur]
    excess = len(others) + 1 - keep
    removed = []
    for name in others[:max(0, excess)]:
        path = os.path.join(parent, name)
        try:
            shutil.rmtree(path)
            removed.append(path)
        except OSError as e:
            log("cannot remove the old run %s (%s); it stays" % (path, e.strerror or e))
    if removed:
        log("kept the newest %d runs in %s: removed %d older (%s%s)" %
            (keep, parent, len(removed), ", ".join(os.path.basename(r) for r in removed[:3]),
             ", ..." if len(removed) > 3 else ""))
    return removed


CONFIG_TOOL = os.path.join(ROOT, "build", "bin", "duet-config")


class ConfigError(Exception):
    """The config file is wrong: the processes' own one-line message."""


def config_values(config_path):
    """Every key of the config file and its value, as the processes load it: read by
    duet-config (src/configtool/main.c) on the processes' own loader, from the folder
    they run in (ROOT), so @include, the schema's defaults and relative file names are
    resolved as they resolve them. None when duet-config is not built; ConfigError with
    the loader's line when the file is wrong."""
    if not os.access(CONFIG_TOOL, os.X_OK):
        return None
    r = subprocess.run([CONFIG_TOOL, "--config", config_path, "--json"], cwd=ROOT,
                       capture_output=True, text=True)
    if r.returncode != 0:
        lines = [l for l in r.stderr.splitlines() if l.strip()]
        raise ConfigError(lines[-1] if lines else "duet-config exited with status %d" % r.returncode)
    return json.loads(r.stdout)


def _config_file(config_path, key, values):
    """The file name `key` of the config (values: config_values(), read when None) as a
    path from here: relative names are the processes', relative to ROOT."""
    if values is None:
        values = config_values(config_path)
    path = (values or {}).get(key)
    if not path:
        return None
    return path if os.path.isabs(path) else os.path.join(ROOT, path)


def _create_once(full, data):
    """Writes data into a new file `full`, mode 0600, folders made as needed; True, or
    False when the file exists (it is then left as it is)."""
    os.makedirs(os.path.dirname(full), exist_ok=True)
    try:
        fd = os.open(full, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        return False
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, data)
    finally:
        os.close(fd)
    return True


def write_bus_key(config_path, values=None):
    """The simulated cell's bus key (bus.key_file): 32 random bytes, mode 0600, created
    only when missing. Every process of the run reads it (src/common/auth.h)."""
    full = _config_file(config_path, "bus.key_file", values)
    if full:
        _create_once(full, os.urandom(32))


def write_credentials(config_path, values=None):
    """The simulated arms accept admin:admin. The file is created 0600 as the driver
    demands, and only when it does not exist: an existing file may hold a real arm's
    credential (cell.conf names /etc/duet/kortex-credentials) and is never written."""
    full = _config_file(config_path, "arms.credentials_file", values)
    if full and not _create_once(full, b"admin:admin\n"):
        log("credentials: using the existing %s (the launcher never writes a file it did not create)" % full)


def main():
    ap = argparse.ArgumentParser(description="Run the simulated duet cell end to end.")
    ap.add_argument("--config", default="config/sim.conf")
    ap.add_argument("--scenario", help="scenario file (config/scenarios/*.conf)")
    ap.add_argument("--random", type=int, help="seeded random scenario instead of a file")
    ap.add_argument("--objects", type=int, default=10)
    ap.add_argument("--speed", default="1", help="1 = real time, N = N times, max")
    ap.add_argument("--time-limit", type=float, default=0, help="s of sim time (0 = sim default)")
    ap.add_argument("--headless", action="store_true", help="no live line; progress every 2 s")
    ap.add_argument("--mode", choices=["iapf", "apf"], help="planner mode (default: config)")
    ap.add_argument("--run-dir", help="default: runs/<date-time>")
    ap.add_argument("--ready-timeout", type=float, default=30.0)
    ap.add_argument("--no-netns", action="store_true",
                    help="use the host network (on the real cell: LCM must stay host-local)")
    ap.add_argument("--no-plots", action="store_true", help="neither the plots nor cell.mp4")
    ap.add_argument("--camera-hz", type=float, default=CAMERA_HZ_DEFAULT,
                    help="camera frames kept in run.lcmlog per second of camera time "
                         "(default %(default)g; 0 keeps none)")
    ap.add_argument("--keep-runs", type=int, default=KEEP_RUNS_DEFAULT,
                    help="run directories kept beside this one, this one included; the oldest "
                         "are removed (default %(default)d; 0 keeps all)")
    args = ap.parse_args()
    if not 0 <= args.camera_hz <= 1000:
        ap.error("--camera-hz %g is out of range (expected 0 .. 1000 frames a second; 0 keeps none)"
                 % args.camera_hz)
    if args.keep_runs < 0:
        ap.error("--keep-runs %d is out of range (expected 0 = keep all, or at least 1)" % args.keep_runs)

    if not args.no_netns and not in_netns():
        netns = os.path.join(ROOT, "test", "netns")
        os.execv(netns, [netns, sys.executable] + sys.argv)
    if not args.scenario and args.random is None:
        default = os.path.join("config", "scenarios", "default.conf")
        if os.path.exists(os.path.join(ROOT, default)):
            args.scenario = default
    if args.run_dir:
        run_dir = args.run_dir
        os.makedirs(run_dir, exist_ok=True)
    else:
        os.makedirs(os.path.join(ROOT, "runs"), exist_ok=True)
        run_dir = new_run_dir(os.path.join(ROOT, "runs"))
    prune_runs(run_dir, args.keep_runs)
    try:
        values = config_values(args.config)
    except ConfigError as e:
        log("%s (nothing started)" % e)
        return CONFIG_ERROR
    if values is not None:
        write_credentials(args.config, values)
        write_bus_key(args.config, values)
    procs = build_procs(args, run_dir)
    if not any(p.name.startswith("duet-") for p in procs):
        log("no duet process is built yet: run 'make all' (nothing to run)")
        return 0
    log("run directory %s; processes: %s" % (run_dir, ", ".join(p.name for p in procs)))
    rc = supervise(args, procs, run_dir)
    log_file = os.path.join(run_dir, "run.lcmlog")
    if not args.no_plots and os.path.exists(log_file) and os.path.getsize(log_file) > 0:
        subprocess.call([sys.executable, os.path.join(ROOT, "tools", "plot.py"), log_file,
                         "--out", run_dir])
        subprocess.call([sys.executable, os.path.join(ROOT, "tools", "video.py"), log_file,
                         "--out", os.path.join(run_dir, "cell.mp4")])
    log("done (status %d); logs, plots, cell.mp4 and run.lcmlog in %s" % (rc, run_dir))
    return rc


if __name__ == "__main__":
    sys.exit(main())
