/* proc: process life cycle shared by every duet process: SIGINT/SIGTERM handling,
 * systemd notification (READY, WATCHDOG, STATUS via libsystemd's sd_notify; no-ops
 * when not run under systemd) and the start-up line tests wait for.
 */
#ifndef DUET_PROC_H
#define DUET_PROC_H

/* Installs SIGINT/SIGTERM handlers that set the stop flag; ignores SIGPIPE. */
void proc_install_signals(void);
/* 1 once SIGINT or SIGTERM arrived (async-signal-safe flag). */
int  proc_should_stop(void);
/* Requests a stop from inside the process (same effect as a signal). */
void proc_request_stop(void);
/* Tells systemd READY=1 and prints "ready <name>" at info level: the line the test
 * harness and the launcher wait for. Call once, after subscriptions are in place. */
void proc_ready(const char *name);
/* WATCHDOG=1: call only after a healthy loop iteration. Cheap; rate-limited inside
 * to half of WATCHDOG_USEC. */
void proc_watchdog(void);
/* STATUS=... for systemctl status (one line). */
void proc_status(const char *line);
/* STOPPING=1. */
void proc_stopping(void);

#endif
