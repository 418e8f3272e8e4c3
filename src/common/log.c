/* log: see log.h. */
#include "common/log.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "common/clock.h"

static char g_component[32] = "duet";
static log_level_t g_level = LOG_INFO;
static int g_env_checked;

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
    char line[1024];
    int n = snprintf(line, sizeof line, "%s %s: ", k_names[level], g_component);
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
