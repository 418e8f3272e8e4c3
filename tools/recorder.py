"""duet recorder: writes every LCM channel into one log file, some channels decimated.

    build/venv/bin/python tools/recorder.py RUN/run.lcmlog [--rate CAMERA=1.5] ...

What lcm-logger does, plus a rate limit per channel: camera frames (~83 kB each at 30 Hz)
made a 100 s simulated run 265 MB; the launcher keeps 1.5 a second (--camera-hz), under
30 MB. Everything else is
written whole, in the order received, into the same file, so lcm-logplayer-gui,
tools/plot.py and tools/video.py read one log.

- Decimation keeps the first message of each 1/HZ interval of the message's own time
  stamp (its first field, `int64_t utime`, after the 8-byte LCM fingerprint: image_t's
  capture time, sim time in simulation), so the recorded rate follows the cell's clock,
  not the recorder's scheduling; a message too short to carry one uses the receive time.
  `--rate CHAN=0` drops the channel.
- The file is opened for appending (O_APPEND), never truncated: a restarted recorder
  adds to what the last one wrote. Each event is one write(2) of a whole record straight
  to the kernel (no buffer in the process), so a SIGKILL loses nothing already received;
  a record cut short by a kill in the middle of its write is skipped by LCM's reader,
  which resynchronises on the next sync word.
- A full disk (ENOSPC, or a short write) cuts the file back to its last whole record,
  prints one line and exits with status 3 (EXIT_DISK_FULL); the launcher then stops
  restarting it and the cell runs on. Any other write error exits 1.
- Prints `ready recorder` once subscribed with the file open; SIGINT/SIGTERM close it and
  print what was written.

Record layout (LCM's log file format, lcm-proj.github.io "LCM Log File format"): sync word
0xEDA1DA01, int64 event number, int64 timestamp (us since the epoch), int32 channel length,
int32 data length, the channel name (no terminator), the data; integers big-endian.
"""

import argparse
import errno
import os
import signal
import struct
import sys
import time

SYNC = 0xEDA1DA01
HEADER = struct.Struct(">IqqII")
EXIT_DISK_FULL = 3
NAME = "recorder"


def log(level, msg):
    """One line stamped like duet's C processes: UTC to the millisecond, level, name."""
    now = time.time()
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(now)) + ".%03dZ" % (int(now * 1000) % 1000)
    sys.stdout.write("%s %s %s: %s\n" % (stamp, level, NAME, msg))
    sys.stdout.flush()


def parse_rate(text):
    """CHAN=HZ -> (CHAN, HZ); a ValueError names what is wrong and the expected form."""
    chan, sep, hz = text.partition("=")
    if not sep or not chan:
        raise ValueError("--rate %r: expected CHANNEL=HZ, e.g. CAMERA=2" % text)
    try:
        value = float(hz)
    except ValueError:
        raise ValueError("--rate %r: %r is not a number (expected HZ >= 0, 0 drops the channel)" % (text, hz))
    if not (value >= 0 and value < 1e6):
        raise ValueError("--rate %r: %s is out of range (expected 0 <= HZ < 1e6, 0 drops the channel)" % (text, hz))
    return chan, value


def message_utime(data, fallback_us):
    """The message's own time stamp: the int64 after the fingerprint (duet types start
    with `int64_t utime`). A message too short for one, or stamped <= 0, uses the
    receive time."""
    if len(data) >= 16:
        (utime,) = struct.unpack_from(">q", data, 8)
        if utime > 0:
            return utime
    return fallback_us


class Decimator:
    """Keeps the first message of each 1/HZ interval of message time, per channel."""

    def __init__(self, rates):
        self.period_us = {c: (int(round(1e6 / hz)) if hz > 0 else 0) for c, hz in rates.items()}
        self.bucket = {}
        self.seen = {c: 0 for c in rates}
        self.kept = {c: 0 for c in rates}

    def keep(self, channel, data, recv_us):
        period = self.period_us.get(channel)
        if period is None:
            return True
        self.seen[channel] += 1
        if period == 0:
            return False
        bucket = message_utime(data, recv_us) // period
        if self.bucket.get(channel) == bucket:
            return False
        self.bucket[channel] = bucket
        self.kept[channel] += 1
        return True


class DiskFull(Exception):
    pass


class LogWriter:
    """Appends whole LCM log records, one write(2) each."""

    def __init__(self, path):
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            self.size = os.fstat(self.fd).st_size
        except OSError:
            self.size = 0
        self.events = 0
        self.bytes = 0

    def write(self, utime, channel, data):
        chan = channel.encode()
        rec = HEADER.pack(SYNC, self.events, utime, len(chan), len(data)) + chan + data
        try:
            n = os.write(self.fd, rec)
        except OSError as e:
            if e.errno in (errno.ENOSPC, errno.EDQUOT):
                self._cut()
                raise DiskFull(e.strerror)
            raise
        if n != len(rec):  # a short write: the file system filled up mid-record
            self._cut()
            raise DiskFull("short write (%d of %d bytes)" % (n, len(rec)))
        self.size += n
        self.events += 1
        self.bytes += n

    def _cut(self):
        """Back to the last whole record (nothing to cut on a device such as /dev/full)."""
        try:
            if os.path.isfile(self.path):
                os.ftruncate(self.fd, self.size)
        except OSError:
            pass

    def close(self):
        os.close(self.fd)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", help="the log file (appended to, created if missing)")
    ap.add_argument("--rate", action="append", default=[], metavar="CHANNEL=HZ",
                    help="record CHANNEL at most HZ times a second of its own time stamps "
                         "(0 drops it); repeatable. Other channels are recorded whole")
    ap.add_argument("--lcm-url", default=None, help="default: $LCM_DEFAULT_URL")
    args = ap.parse_args(argv)
    try:
        rates = dict(parse_rate(r) for r in args.rate)
    except ValueError as e:
        log("error", str(e))
        return 2

    import lcm  # the tools venv (make deps)

    try:
        writer = LogWriter(args.log)
    except OSError as e:
        log("error", "cannot open %s for appending (%s): check the run directory exists and is writable"
            % (args.log, e.strerror or e))
        return 1
    dec = Decimator(rates)
    state = {"stop": False, "error": None, "code": 0}

    def on_message(channel, data):
        if state["error"] is not None:
            return
        recv_us = int(time.time() * 1e6)
        if not dec.keep(channel, data, recv_us):
            return
        try:
            writer.write(recv_us, channel, data)
        except DiskFull as e:
            state["error"] = ("%s: disk full (%s) after %d events (%.1f MB); recording stopped, "
                              "the file ends on its last whole record: free space and start a new run"
                              % (args.log, e, writer.events, writer.bytes / 1e6))
            state["code"] = EXIT_DISK_FULL
        except OSError as e:
            state["error"] = "%s: cannot write (%s) after %d events; recording stopped" % (
                args.log, e.strerror or e, writer.events)
            state["code"] = 1

    def on_signal(sig, frame):
        state["stop"] = True
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    lc = lcm.LCM(args.lcm_url) if args.lcm_url else lcm.LCM()
    lc.subscribe(".*", on_message)
    desc = ", ".join("%s at %g Hz" % (c, hz) for c, hz in sorted(rates.items())) or "none"
    log("info", "recording every channel into %s (decimated: %s)" % (args.log, desc))
    log("info", "ready %s" % NAME)
    while not state["stop"] and state["error"] is None:
        try:
            lc.handle_timeout(100)
        except OSError:
            time.sleep(0.01)
    if state["error"] is not None:
        log("error", state["error"])
    writer.close()
    kept = "; ".join("%s kept %d of %d" % (c, dec.kept[c], dec.seen[c]) for c in sorted(rates))
    log("info", "%d events, %.1f MB written to %s%s" % (writer.events, writer.bytes / 1e6, args.log,
                                                       ("; " + kept) if kept else ""))
    return state["code"]


if __name__ == "__main__":
    sys.exit(main())
