#!/usr/bin/env python3
"""duet's process table: the one source of the launcher's processes (tools/launcher.py
build_procs) and of the cell computer's systemd units (tools/systemd/).

Each entry names a process, its arguments, its readiness, its restart policy and, when
systemd runs it on the cell, the rest of its unit. The units in tools/systemd/ are
generated from it and committed (tools/install.sh and src/camera/install.sh install
them; install.sh refuses stale ones):

    tools/processes.py --write     regenerate tools/systemd/*.service and duet.target
    tools/processes.py --check     exit 1, naming each stale file, when they differ

test/scripts/test_processes checks that the committed units are current and that the
launcher's processes and the units' ExecStart lines agree (same processes, same
arguments).

Arguments are templates filled per context:
    {bin}      the binaries          launcher: build/bin          unit: @BINDIR@
    {config}   the config file       launcher: --config (sim.conf) unit: @CONFDIR@/cell.conf
    {arm}      the instance          launcher: left, right        unit: %i
    {journal}  duet-control's journal launcher: RUN/duet-control.journal
                                      unit: /var/lib/duet/journal/duet-control.journal
    {run}, {root}, {python}, {speed}, {camera_hz}: launcher only (its run directory,
    the repository, its interpreter, --speed, --camera-hz).
The @BINDIR@-style placeholders are filled by tools/install.sh.

Restart policy: `restart` is systemd's Restart= (every duet process: on-failure) and
`restart_sec` its RestartSec=; the launcher restarts a process whose policy is not "no"
with its own backoff (10 ms doubling to 1 s, tools/launcher.py), except the `final` one
(duet-sim), whose exit ends the run. Readiness: the launcher waits for the `ready`
line on the process's output; systemd for sd_notify READY=1 (Type=notify), which duet's
C processes send at the same point (src/common).
"""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
SYSTEMD_DIR = os.path.join(HERE, "systemd")

LAUNCHER, UNIT, BOTH = "launcher", "unit", "both"

# Options every duet service shares, in this order, after its own [Service] lines.
HARDENING = [
    "User=duet",
    "Group=duet",
]
PROTECT = [
    "NoNewPrivileges=yes",
    "ProtectSystem=strict",
    "ProtectHome=yes",
    "PrivateTmp=yes",
]
PROTECT_KERNEL = [
    "ProtectKernelTunables=yes",
    "ProtectKernelModules=yes",
    "ProtectControlGroups=yes",
]
# The network a duet service may open (LCM over UDP, the arms over TCP, the kernel's
# route queries), and no personality changes.
NET_ONLY = [
    "RestrictAddressFamilies=AF_INET AF_UNIX AF_NETLINK",
    "LockPersonality=yes",
]
# Restart bursts: up to 20 starts a minute, so a flapping process still recovers.
START_LIMIT = ["StartLimitIntervalSec=60", "StartLimitBurst=20"]

# The table. Order: the launcher starts its processes in this order, each after the
# previous one is ready; duet.target wants the units in this order.
PROCESSES = [
    {
        "name": "recorder", "where": LAUNCHER,
        # One file, every channel, CAMERA decimated; appends on restart (never truncates).
        "argv": ["{python}", "{root}/tools/recorder.py", "{run}/run.lcmlog", "--rate", "CAMERA={camera_hz}"],
        "ready": "ready recorder", "restart": "on-failure",
    },
    {
        "name": "duet-sim", "where": LAUNCHER,
        # The checkpoint lets a crashed simulator resume the run where it was.
        "argv": ["{bin}/duet-sim", "--config", "{config}", "--speed", "{speed}",
                 "--checkpoint", "{run}/sim-checkpoint.conf"],
        "ready": "ready duet-sim", "restart": "on-failure", "final": True,
    },
    {
        "name": "duet-kortex", "config_error_exit": True, "where": BOTH, "instances": ("left", "right"),
        "argv": ["{bin}/duet-kortex", "--arm", "{arm}", "--config", "{config}"],
        "ready": "ready duet-kortex-{arm}", "restart": "on-failure", "restart_sec": "200ms",
        "notify": True,
        "header": [
            "duet-kortex for one arm: `systemctl enable --now duet-kortex@left duet-kortex@right`.",
            "Owns the deadman: a stale command stream stops the arm, and the arm's own",
            "connection_inactivity_timeout stops it if this process dies.",
        ],
        "unit": [
            "Description=duet Kortex driver (%i arm)",
            "Documentation=file://@DOCDIR@/README.md",
            "After=network-online.target",
            "Wants=network-online.target",
            "PartOf=duet.target",
            "# Restart bursts: up to 20 starts a minute, so a flapping link still recovers.",
        ] + START_LIMIT,
        "service": [
            "@TYPE@",
            "@EXEC@",
            "# sd_notify WATCHDOG=1 is sent only after a healthy loop iteration.",
            "WatchdogSec=2s",
            "@RESTART@",
            "TimeoutStopSec=5s",
        ] + HARDENING + PROTECT + ["PrivateDevices=yes"] + PROTECT_KERNEL + NET_ONLY + [
            "MemoryDenyWriteExecute=yes",
            "RestrictRealtime=no",
            "CPUSchedulingPolicy=fifo",
            "CPUSchedulingPriority=40",
            "# The credentials file (user:password, 0600, owned by duet) is read, never logged.",
            "ReadOnlyPaths=@CONFDIR@",
        ],
    },
    {
        "name": "duet-detector", "config_error_exit": True, "where": BOTH,
        "argv": ["{bin}/duet-detector", "--config", "{config}"],
        "ready": "ready duet-detector", "restart": "on-failure", "restart_sec": "500ms",
        # The detector takes what CPU it finds (two threads, two passes a frame); the
        # planner and the drivers must never wait for it: a starved planner let the
        # drivers' 100 ms deadman fire (test_cell_survives_kills on a loaded 2-core host).
        # systemd: Nice= as well as the others' fifo policies; the launcher: os.nice.
        "nice": 10,
        "notify": True,
        "header": ["duet-detector: YOLOv8-OBB (OpenCV DNN) on the overhead RGB-D camera."],
        "unit": [
            "Description=duet nut and bolt detector",
            "Documentation=file://@DOCDIR@/README.md",
            "PartOf=duet.target",
        ] + START_LIMIT,
        "service": [
            "@TYPE@",
            "@EXEC@",
            "WatchdogSec=3s",
            "@RESTART@",
            "TimeoutStopSec=5s",
            "Nice=10",
        ] + HARDENING + [
            "# The camera's V4L2 nodes (colour and Z16 depth) belong to the video group.",
            "SupplementaryGroups=video",
        ] + PROTECT + PROTECT_KERNEL + NET_ONLY + [
            "ReadOnlyPaths=@CONFDIR@ @DATADIR@",
        ],
    },
    {
        "name": "duet-control", "config_error_exit": True, "where": BOTH,
        # The journal replays with: build/bin/duet-control --replay RUN/duet-control.journal
        "argv": ["{bin}/duet-control", "--config", "{config}", "--journal", "{journal}"],
        "keep": "{journal}",
        "ready": "ready duet-control", "restart": "on-failure", "restart_sec": "200ms",
        "notify": True,
        "header": ["duet-control: FK, inter-arm distance, iAPF, PD, priority FSM and safety layer."],
        "unit": [
            "Description=duet planner and safety layer",
            "Documentation=file://@DOCDIR@/README.md",
            "After=duet-kortex@left.service duet-kortex@right.service",
            "PartOf=duet.target",
        ] + START_LIMIT,
        "service": [
            "@TYPE@",
            "# The journal (inputs, ticks, commands) replays with `duet-control --replay`; two segments",
            "# of control.journal_max_mb at most, in /var/lib/duet/journal.",
            "@EXEC@",
            "StateDirectory=duet duet/journal",
            "WatchdogSec=1s",
            "@RESTART@",
            "TimeoutStopSec=5s",
        ] + HARDENING + PROTECT + ["PrivateDevices=yes"] + PROTECT_KERNEL + NET_ONLY + [
            "MemoryDenyWriteExecute=yes",
            "CPUSchedulingPolicy=fifo",
            "CPUSchedulingPriority=30",
            "ReadOnlyPaths=@CONFDIR@",
        ],
    },
    {
        # The real camera; in simulation duet-sim publishes CAMERA itself.
        "name": "duet-camera", "config_error_exit": True, "where": UNIT,
        "argv": ["{bin}/duet-camera", "--config", "{config}"],
        "ready": "ready duet-camera", "restart": "on-failure", "restart_sec": "1s",
        "notify": True,
        "header": [
            "duet-camera: the overhead RealSense camera (D415) on CAMERA, depth aligned to colour",
            "by Intel's SDK (src/camera). Installed with `make install` and src/camera/install.sh.",
            "`systemctl enable --now duet-camera` (WantedBy duet.target).",
        ],
        "unit": [
            "Description=duet RealSense camera capture",
            "Documentation=file://@DOCDIR@/README.md",
            "PartOf=duet.target",
            "Before=duet-detector.service",
        ] + START_LIMIT,
        "service": [
            "@TYPE@",
            "# READY=1 once it publishes: its first frame, or its first heartbeat saying why there is",
            "# none (no camera: it retries and stays up, so no restart loop).",
            "NotifyAccess=main",
            "@EXEC@",
            "# Fed only from healthy loop iterations (streaming or waiting for the camera); a USB",
            "# stall that blocks the SDK for 5 s restarts the process.",
            "WatchdogSec=5s",
            "TimeoutStartSec=30s",
            "@RESTART@",
            "TimeoutStopSec=5s",
        ] + HARDENING + [
            "# The camera's USB and V4L2 nodes: Intel's udev rules give them to plugdev / video.",
            "SupplementaryGroups=video plugdev",
        ] + PROTECT + PROTECT_KERNEL + [
            "# AF_NETLINK: the SDK watches udev for the camera coming and going.",
            "RestrictAddressFamilies=AF_INET AF_UNIX AF_NETLINK",
            "LockPersonality=yes",
            "ReadOnlyPaths=@CONFDIR@",
            "# --record FILE writes under /var/lib/duet/recordings.",
            "StateDirectory=duet duet/recordings",
        ],
    },
    {
        # The cell's recorder: lcm-logger, every channel (the launcher's is the recorder).
        "name": "duet-logger", "where": UNIT,
        "argv": ["/usr/bin/lcm-logger", "--increment", "--lcm-url=${{DUET_LCM_URL}}",
                 "/var/lib/duet/logs/duet.lcmlog"],
        "ready": None, "restart": "on-failure", "restart_sec": "1s",
        "header": ["lcm-logger: every run of the cell is recorded (for plots, replay and audits)."],
        "unit": [
            "Description=duet LCM logger",
            "PartOf=duet.target",
        ] + START_LIMIT,
        "service": [
            "@TYPE@",
            "@EXEC@",
            "Environment=DUET_LCM_URL=udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304",
            "KillSignal=SIGINT",
            "@RESTART@",
        ] + HARDENING + [
            "StateDirectory=duet duet/logs",
        ] + PROTECT + ["PrivateDevices=yes"],
    },
]

UNIT_VARS = {"bin": "@BINDIR@", "config": "@CONFDIR@/cell.conf", "arm": "%i",
             "journal": "/var/lib/duet/journal/duet-control.journal"}


def fill(template, values):
    """A template with {name} fields filled; a field it lacks values for is an error."""
    return template.format(**values)


def instances(p):
    return p.get("instances") or (None,)


def launcher_name(p, inst):
    return p["name"] + ("-" + inst if inst else "")


def launcher_entries(values):
    """The launcher's processes, in start order: dicts with name, binary (argv[0] before
    filling, for the launcher's is-it-built test), argv, ready, final, restart, keep, nice.
    values: the launcher's template fields (see the top; arm is set per instance)."""
    out = []
    for p in PROCESSES:
        if p["where"] == UNIT:
            continue
        for inst in instances(p):
            v = dict(values, arm=inst or "")
            out.append({
                "name": launcher_name(p, inst),
                "argv": [fill(a, v) for a in p["argv"]],
                "ready": fill(p["ready"], v) if p.get("ready") else None,
                "final": bool(p.get("final")),
                "restart": p["restart"] != "no",
                "keep": fill(p["keep"], v) if p.get("keep") else None,
                "nice": int(p.get("nice", 0)),
            })
    return out


def unit_file_name(p):
    return p["name"] + ("@" if p.get("instances") else "") + ".service"


def unit_names(p):
    """The unit names duet.target wants for p: one per instance of a template unit."""
    if p.get("instances"):
        return ["%s@%s.service" % (p["name"], i) for i in p["instances"]]
    return [p["name"] + ".service"]


def unit_text(p):
    lines = ["# " + h for h in p["header"]]
    exec_line = "ExecStart=" + " ".join(fill(a, UNIT_VARS) for a in p["argv"])
    restart = ["Restart=" + p["restart"]]
    if p.get("config_error_exit"):
        # duet's processes exit 2 on a configuration error (the launcher stops the same way).
        restart += ["# Status 2 is a configuration error (bad config, refused password): restarting cannot fix it.",
                    "RestartPreventExitStatus=2"]
    restart += ["RestartSec=" + p["restart_sec"]] if p.get("restart_sec") else []
    typ = "Type=notify" if p.get("notify") else "Type=simple"
    lines += ["[Unit]"] + p["unit"] + ["", "[Service]"]
    for s in p["service"]:
        lines += {"@EXEC@": [exec_line], "@RESTART@": restart, "@TYPE@": [typ]}.get(s, [s])
    lines += ["", "[Install]", "WantedBy=duet.target"]
    return "\n".join(lines) + "\n"


def target_text():
    wants = [u for p in PROCESSES if p["where"] != LAUNCHER for u in unit_names(p)]
    return ("# The whole cell: `systemctl enable --now duet.target`.\n[Unit]\n"
            "Description=duet dual-arm cell\nWants=%s\n\n[Install]\nWantedBy=multi-user.target\n"
            % " ".join(wants))


def generated():
    """{file name in tools/systemd: text}."""
    files = {unit_file_name(p): unit_text(p) for p in PROCESSES if p["where"] != LAUNCHER}
    files["duet.target"] = target_text()
    return files


def main(argv):
    args = argv[1:]
    unit_dir = SYSTEMD_DIR
    if len(args) == 3 and args[1] == "--dir":
        unit_dir = args[2]
        args = args[:1]
    if len(args) != 1 or args[0] not in ("--write", "--check"):
        sys.stderr.write("usage: tools/processes.py --write | --check [--dir DIR]  (default DIR %s)\n"
                         % SYSTEMD_DIR)
        return 2
    files = generated()
    shown = "tools/systemd" if unit_dir == SYSTEMD_DIR else unit_dir
    if args[0] == "--write":
        for name, text in files.items():
            with open(os.path.join(unit_dir, name), "w") as f:
                f.write(text)
        return 0
    stale = []
    for name, text in sorted(files.items()):
        try:
            with open(os.path.join(unit_dir, name)) as f:
                current = f.read()
        except OSError:
            current = None
        if current != text:
            stale.append(name)
    extra = sorted(set(n for n in os.listdir(unit_dir) if n.endswith((".service", ".target"))) - set(files))
    for name in stale:
        sys.stderr.write("processes: %s/%s is not what tools/processes.py generates: "
                         "edit the table there, then run tools/processes.py --write\n" % (shown, name))
    for name in extra:
        sys.stderr.write("processes: %s/%s is in no entry of tools/processes.py: "
                         "add it to the table there, or remove the file\n" % (shown, name))
    return 1 if stale or extra else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
