/* log: see log.h. */
#include "common/log.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "common/clock.h"

static char g_component[32] = "duet";
static log_level_t g_level = LOG_INFO;
static int g_env_checked;
static int g_stamp = 1;   /* 0 under journald, which stamps each line itself */

static const char *const k_names[] = {"debug", "info", "warn", "error"};

int log_level_parse(const char *name)
{
    if (!name)
        return -1;
    for (int i = 0; i < 4; i++)
        if (strcmp(name, k_names[i]) == 0)
            return i;
    return -1;
}

static void log_check_env(void)
{
    if (g_env_checked)
        return;
    g_env_checked = 1;
    /* systemd sets JOURNAL_STREAM when stderr is the journal (systemd.exec(5)). */
    g_stamp = getenv("JOURNAL_STREAM") == NULL;
    int l = log_level_parse(getenv("DUET_LOG_LEVEL"));
    if (l >= 0)
        g_level = (log_level_t)l;
}

void log_init(const char *component, log_level_t level)
{
    if (component) {
        strncpy(g_component, component, sizeof g_component - 1);
        g_component[sizeof g_component - 1] = '\0';
    }
    g_level = level;
    g_env_checked = 0;
    log_check_env();
}

void log_set_level(log_level_t level) { g_level = level; }
log_level_t log_get_level(void) { log_check_env(); return g_level; }

void log_msg(log_level_t level, const char *fmt, ...)
{
    log_check_env();
    if (level < g_level || level >= LOG_OFF)
        return;
    char line[1024], stamp[64] = "";
    if (g_stamp) {
        /* UTC to the millisecond, ISO 8601: lines of all processes sort together. */
        int64_t us = clock_wall_us();
        time_t sec = (time_t)(us / 1000000);
        struct tm tm;
        if (gmtime_r(&sec, &tm))
            snprintf(stamp, sizeof stamp, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ ", tm.tm_year + 1900,
                     tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, (int)(us / 1000 % 1000));
    }
    int n = snprintf(line, sizeof line, "%s%s %s: ", stamp, k_names[level], g_component);
    if (n < 0)
        return;
    va_list ap;
    va_start(ap, fmt);
    int m = vsnprintf(line + n, sizeof line - (size_t)n, fmt, ap);
    va_end(ap);
    size_t len = (m < 0) ? (size_t)n : strlen(line);
    /* One event, one line: fold embedded newlines. */
    for (size_t i = 0; i < len; i++)
        if (line[i] == '\n' || line[i] == '\r')
            line[i] = ' ';
    if (len > sizeof line - 2)
        len = sizeof line - 2;
    line[len++] = '\n';
    ssize_t w = write(STDERR_FILENO, line, len); /* one write: lines never interleave */
    (void)w;
}

int log_every(log_limit_t *lim, int64_t period_us)
{
    int64_t now = clock_mono_us();
    if (lim->last_us == 0 || now - lim->last_us >= period_us) {
        lim->last_us = now;
        return 1;
    }
    lim->suppressed++;
    return 0;
}
