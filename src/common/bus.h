/* bus: LCM helpers shared by every duet process.
 *
 * The URL comes from config (lcm.url), overridden by LCM_DEFAULT_URL when that is set.
 * When LCM cannot be created, bus_open() logs one line naming the cause and the fix
 * (for udpm, usually the missing multicast route) and returns NULL.
 */
#ifndef DUET_BUS_H
#define DUET_BUS_H

#include <stdint.h>
#include <lcm/lcm.h>

#include "duet_heartbeat_t.h"

/* Creates an LCM instance. url may be NULL or "" (LCM_DEFAULT_URL, then LCM's default).
 * The caller owns the result and frees it with lcm_destroy(). */
lcm_t *bus_open(const char *url);
/* The URL bus_open() would use for `url` (LCM_DEFAULT_URL wins). Static storage. */
const char *bus_effective_url(const char *url);

/* Waits up to timeout_us for messages and dispatches them. Returns the number of
 * handle calls made (0 on timeout), -1 on an LCM error. Never blocks longer. */
int bus_handle_for(lcm_t *lcm, int64_t timeout_us);

/* Heartbeat publisher: publish at most every period (1 s) or at once on a state change. */
typedef struct {
    lcm_t  *lcm;
    char    process[48];
    int64_t start_us;
    int64_t last_us;
    int8_t  state;
    char    message[160];
    int64_t rx_messages;  /* the owner updates these counters */
    int64_t rx_rejected;
} bus_heartbeat_t;

void bus_heartbeat_init(bus_heartbeat_t *hb, lcm_t *lcm, const char *process);
/* Sets the state and message (printf-like); publishes at once if the state changed. */
void bus_heartbeat_set(bus_heartbeat_t *hb, int8_t state, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
/* Publishes if a period has passed. Call from the main loop. */
void bus_heartbeat_poll(bus_heartbeat_t *hb);

/* Typed subscription that counts what does not decode (LCM's generated subscribe
 * drops malformed bytes with a line on stderr and nothing counted). ti is the type's
 * duet_<T>_get_type_info(); fn gets the decoded message (valid during the call only).
 * Undecodable messages increment hb->rx_rejected (hb may be NULL) and are logged at
 * most every 5 s; decoded ones increment nothing (the handler judges them).
 * queue_capacity > 0 bounds LCM's queue for this channel (newest kept).
 * Returns NULL on failure. Free with bus_unsubscribe(). */
typedef void (*bus_typed_fn)(const char *channel, const void *msg, void *user);
typedef struct bus_sub bus_sub_t;
bus_sub_t *bus_subscribe_typed(lcm_t *lcm, const char *channel, const lcm_type_info_t *ti, bus_typed_fn fn,
                               void *user, bus_heartbeat_t *hb, int queue_capacity);
void       bus_unsubscribe(lcm_t *lcm, bus_sub_t *sub);  /* NULL is fine */

/* The process's seal on safety-relevant messages (common/auth.h). Once bus_auth_init
 * has loaded the cell's key, bus_subscribe_typed refuses (counts in hb, logs once per
 * 5 s) anything on a safety channel that is not sealed by that channel's publisher,
 * and bus_publish_sealed seals what this process sends as `self`. Returns 0, or -1
 * with a one-line reason and fix in err. */
int  bus_auth_init(const char *key_file, int self, char *err, int err_len);
/* 0 if a received message may be used (no safety channel, or sealed by its publisher);
 * counts a refusal in hb (may be NULL). *len becomes the encoding's length. */
int  bus_auth_check(const char *channel, const void *data, int *len, bus_heartbeat_t *hb);
/* Seals a copy of buf[0..len) and publishes it; 0, or -1. */
int  bus_publish_sealed(lcm_t *lcm, const char *channel, const void *buf, int len);
/* The counters of refusals by kind (auth_verdict_t), for heartbeats and tests. */
const int64_t *bus_auth_rejected(void);

/* Channel names, one place. arm: 0 left, 1 right. */
#define BUS_CH_CAMERA         "CAMERA"
#define BUS_CH_DETECTIONS     "DETECTIONS"
#define BUS_CH_PLANNER_STATUS "PLANNER_STATUS"
#define BUS_CH_SIM_TRUTH      "SIM_TRUTH"
#define BUS_CH_HEARTBEAT      "HEARTBEAT"
#define BUS_CH_OPERATOR       "OPERATOR"      /* operator_cmd_t, duet-ctl -> duet-control */
const char *bus_ch_arm_state(int arm);    /* "ARM_STATE_LEFT" / "ARM_STATE_RIGHT" */
const char *bus_ch_arm_twist(int arm);    /* "ARM_TWIST_*" */
const char *bus_ch_arm_gripper(int arm);  /* "ARM_GRIPPER_*" */
const char *bus_ch_arm_action(int arm);   /* "ARM_ACTION_*" */
/* "left" / "right" -> 0 / 1; -1 otherwise. */
int bus_arm_parse(const char *name);
const char *bus_arm_name(int arm);        /* "left" / "right" */

#endif
