/* log: one line per event on stderr, "level component: message" (journald keeps it).
 * Thread-safe (each line is written with one call). Nothing is printed per tick:
 * callers log state changes, and log_every() rate-limits repeated events.
 */
#ifndef DUET_LOG_H
#define DUET_LOG_H

#include <stdint.h>

typedef enum { LOG_DEBUG = 0, LOG_INFO = 1, LOG_WARN = 2, LOG_ERROR = 3, LOG_OFF = 4 } log_level_t;

/* Sets the component name shown on each line (copied; at most 31 chars) and the
 * threshold. Defaults: "duet", LOG_INFO; DUET_LOG_LEVEL=debug|info|warn|error overrides. */
void log_init(const char *component, log_level_t level);
void log_set_level(log_level_t level);
log_level_t log_get_level(void);
/* "debug", "info", "warn", "error" -> level; returns -1 for anything else. */
int  log_level_parse(const char *name);

#if defined(__GNUC__)
#define LOG_PRINTF(a, b) __attribute__((format(printf, a, b)))
#else
#define LOG_PRINTF(a, b)
#endif

void log_msg(log_level_t level, const char *fmt, ...) LOG_PRINTF(2, 3);

#define log_debug(...) log_msg(LOG_DEBUG, __VA_ARGS__)
#define log_info(...)  log_msg(LOG_INFO, __VA_ARGS__)
#define log_warn(...)  log_msg(LOG_WARN, __VA_ARGS__)
#define log_error(...) log_msg(LOG_ERROR, __VA_ARGS__)

/* Rate limiter for repeated events: returns 1 when at least period_us has passed
 * since the last time it returned 1 for this limiter (and on first use), else 0.
 * Counts suppressed calls in *lim so the next line can say how many. */
typedef struct { int64_t last_us; int64_t suppressed; } log_limit_t;
int log_every(log_limit_t *lim, int64_t period_us);

#endif
