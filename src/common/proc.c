/* proc: see proc.h. */
#include "common/proc.h"

#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <systemd/sd-daemon.h>

#include "common/clock.h"
#include "common/log.h"

static volatile sig_atomic_t g_stop;

static void on_signal(int sig) { (void)sig; g_stop = 1; }

void proc_install_signals(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN); /* a peer closing a socket is an error value, not a death */
}

int proc_should_stop(void) { return g_stop != 0; }
void proc_request_stop(void) { g_stop = 1; }

void proc_ready(const char *name)
{
    sd_notify(0, "READY=1");
    log_info("ready %s", name);
}

void proc_watchdog(void)
{
    static int64_t period_us = -1, last_us;
    if (period_us < 0) {
        uint64_t usec = 0;
        period_us = (sd_watchdog_enabled(0, &usec) > 0) ? (int64_t)(usec / 2) : 0;
    }
    if (period_us == 0)
        return;
    int64_t now = clock_mono_us();
    if (now - last_us >= period_us) {
        last_us = now;
        sd_notify(0, "WATCHDOG=1");
    }
}

void proc_status(const char *line)
{
    char buf[256];
    snprintf(buf, sizeof buf, "STATUS=%s", line);
    sd_notify(0, buf);
}

void proc_stopping(void) { sd_notify(0, "STOPPING=1"); }
