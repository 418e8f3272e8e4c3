/* drv_core: every decision of duet-kortex in one deterministic object: the deadman,
 * the twist slot, the fault latch, homing and the arm link's health. No LCM, no
 * sockets, no clock reads, no globals, no allocation after drv_create().
 *
 * The process shell (duet_kortex.c) hands each bus message, each Kortex completion,
 * notification and link change to a drv_feed_*() function together with the time,
 * calls drv_step() whenever drv_next_due_s() says so, and then carries out what the
 * call put into its drv_out_t: Kortex requests to send (in order), an ARM_STATE to
 * publish, the heartbeat state, log lines. Each call starts by clearing *out.
 *
 * Time: t is monotonic seconds (any origin, never decreasing); wall is the wall
 * clock in seconds since the Unix epoch, used only to age messages by their own
 * utime stamp (twist_cmd_t.utime, lcmtypes/twist_cmd_t.lcm).
 *
 * Request accounting: every DRV_CMD_* the shell takes from an out gets exactly one
 * answer back: drv_feed_feedback / drv_feed_actions / drv_feed_topic for a decoded
 * success of those three, drv_feed_done for everything else (success, an error frame,
 * a timeout, a closed link, a call that could not be queued, or an answer that did not
 * decode: KORTEX_E_MALFORMED).
 *
 * Threading: one thread owns a drv_t. Re-entrant use from inside the shell's own
 * carrying out of an out (a completion that fires while a request is queued) is fine:
 * each call takes its own out.
 */
#ifndef DUET_DRV_CORE_H
#define DUET_DRV_CORE_H

#include <stdint.h>

#include "common/config.h"
#include "duet_arm_action_t.h"
#include "duet_arm_state_t.h"
#include "duet_gripper_cmd_t.h"
#include "duet_twist_cmd_t.h"
#include "kortex/kortex_codec.h"
#include "kortex/kortex_convert.h"

/* At most this many SendTwistCommand requests in flight; newer twists wait in one
 * slot (latest wins) so a slow arm gets the newest command, not a backlog. */
#define DRV_MAX_TWIST_IN_FLIGHT 2
/* Requests one call can emit (deadman: zero twist + Stop; link up: SetServoingMode +
 * RefreshFeedback; home: ActionTopic + ReadAllActions). */
#define DRV_MAX_CMDS 6
#define DRV_MAX_LOG  4
#define DRV_TEXT_LEN 192

/* Kortex requests the core asks for. */
typedef enum {
    DRV_CMD_TWIST = 0,     /* SendTwistCommand(cmd.twist) */
    DRV_CMD_STOP,          /* Base.Stop */
    DRV_CMD_GRIPPER,       /* SendGripperCommand(cmd.gripper) */
    DRV_CMD_SERVOING,      /* SetServoingMode(SINGLE_LEVEL_SERVOING) */
    DRV_CMD_FEEDBACK,      /* BaseCyclic.RefreshFeedback */
    DRV_CMD_ACTION_TOPIC,  /* ActionTopic (empty NotificationOptions) */
    DRV_CMD_READ_ACTIONS,  /* ReadAllActions(REACH_JOINT_ANGLES) */
    DRV_CMD_EXECUTE,       /* ExecuteActionFromReference(cmd.handle) */
    DRV_CMD_CLEAR_FAULTS,  /* ClearFaults */
    DRV_CMD_ESTOP,         /* ApplyEmergencyStop */
    DRV_CMD_NKINDS
} drv_cmd_kind_t;

typedef struct {
    drv_cmd_kind_t           kind;
    kortex_twist_command_t   twist;    /* DRV_CMD_TWIST: BASE frame, m/s, deg/s */
    kortex_gripper_command_t gripper;  /* DRV_CMD_GRIPPER */
    kortex_action_handle_t   handle;   /* DRV_CMD_EXECUTE */
} drv_cmd_t;

typedef enum { DRV_LOG_INFO = 0, DRV_LOG_WARN = 1, DRV_LOG_ERROR = 2 } drv_log_level_t;

/* Heartbeat states: the values of heartbeat_t (lcmtypes/heartbeat_t.lcm). */
enum { DRV_HB_STARTING = 0, DRV_HB_OK = 1, DRV_HB_DEGRADED = 2, DRV_HB_FAULT = 3 };

typedef struct {
    int       n_cmd;
    drv_cmd_t cmd[DRV_MAX_CMDS];
    /* An ARM_STATE to publish. The shell stamps utime (wall, now) and feedback_utime
     * (utime - feedback_age_s; 0 when there was no feedback yet). state.fault_text
     * points into the drv_t (valid until the next call). */
    int              publish_state;
    duet_arm_state_t state;
    double           feedback_age_s;  /* s since the newest good feedback; < 0: none */
    /* The heartbeat as it should be now (every call fills it). */
    int8_t hb_state;                  /* DRV_HB_* */
    char   hb_text[DRV_TEXT_LEN];
    int    n_log;
    struct { drv_log_level_t level; char text[DRV_TEXT_LEN]; } log[DRV_MAX_LOG];
} drv_out_t;

/* Why a bus message was refused (DRV_OK: accepted). */
typedef enum {
    DRV_OK = 0,
    DRV_REJ_WRONG_ARM = 1,   /* arm field does not match the channel */
    DRV_REJ_NONFINITE = 2,   /* NaN or inf in a value used */
    DRV_REJ_STALE = 3,       /* stamped longer ago than the deadman (own utime) */
    DRV_REJ_FUTURE = 4,      /* stamped more than max_clock_skew_s in the future */
    DRV_REJ_UNKNOWN = 5,     /* unknown action code */
    DRV_REJ_NKINDS = 6
} drv_reject_t;

typedef struct {
    int    arm;                   /* 0 left, 1 right: the channel's arm */
    double deadman_s;             /* no fresh twist for this long -> zero twist + Stop */
    double max_clock_skew_s;      /* a twist stamped further in the future is refused */
    double feedback_hz;           /* ARM_STATE rate (RefreshFeedback at this rate) */
    double feedback_max_age_s;    /* older feedback is published as not fresh */
    double max_linear;            /* m/s, tool speed limit (norm) */
    double max_angular;           /* rad/s */
    double home_timeout_s;        /* a Home without its notification is forgotten */
    char   where[96];             /* "host:port", for messages */
} drv_params_t;

/* Same host: duet-control and duet-kortex read the same wall clock (README, the cell
 * computer runs every process), so a twist stamped ahead of the receiver is only
 * plausible by the scheduling jitter between stamping and the clock read. 20 ms. */
#define DRV_MAX_CLOCK_SKEW_S 0.02
/* Home is a joint move to a stored pose: well under a minute on a Gen3 Lite at its
 * speed limits (docs/gen3-lite.md); a lost notification must not wedge Home forever. */
#define DRV_HOME_TIMEOUT_S 60.0

/* Fills p from a loaded config (kortex.*, limits.*, arms.<arm>.host/port). */
void drv_params_from_config(const duet_config_t *cfg, int arm, drv_params_t *p);

typedef struct {
    int64_t twist_rx, twist_clamped, twist_sent, deadman_stops;
    int64_t rejected[DRV_REJ_NKINDS];
    int64_t feedback_ok, feedback_failed, feedback_rejected; /* answers */
    int64_t states_published, states_stale;
    int64_t homes_started, homes_done, homes_aborted, notifications_ignored;
    int64_t fault_latches, fault_clears;
} drv_stats_t;

typedef struct drv drv_t;

/* Validates p (rates and times > 0, finite limits); NULL and a reason in err when
 * unusable. The caller owns the result: drv_destroy() (NULL is fine). */
drv_t *drv_create(const drv_params_t *p, char *err, int err_len);
void   drv_destroy(drv_t *d);

/* Bus inputs. Return DRV_OK or the reason (counted in stats). */
drv_reject_t drv_feed_twist(drv_t *d, double t, double wall, const duet_twist_cmd_t *m, drv_out_t *out);
drv_reject_t drv_feed_gripper(drv_t *d, double t, const duet_gripper_cmd_t *m, drv_out_t *out);
drv_reject_t drv_feed_action(drv_t *d, double t, const duet_arm_action_t *m, drv_out_t *out);

/* Link: link is KORTEX_LINK_*; session the client's session id; auth_failed 1 after the
 * arm refused the credentials. Call it on every change (and it is cheap to repeat). */
void drv_feed_link(drv_t *d, double t, int link, uint16_t session, int auth_failed, drv_out_t *out);

/* Completion of a request the core asked for. status 0, or KORTEX_E_REMOTE (err holds
 * the arm's error), KORTEX_E_TIMEOUT, KORTEX_E_CLOSED, KORTEX_E_BUSY, KORTEX_E_MALFORMED.
 * err may be NULL unless status is KORTEX_E_REMOTE. */
void drv_feed_done(drv_t *d, double t, drv_cmd_kind_t kind, int status, const kortex_error_t *err,
                   drv_out_t *out);
/* Decoded successes. Returns DRV_REJ_NONFINITE for feedback with NaN/inf (not
 * published as a measurement; counted as a failed refresh). */
drv_reject_t drv_feed_feedback(drv_t *d, double t, const kortex_feedback_t *fb, drv_out_t *out);
void drv_feed_actions(drv_t *d, double t, const kortex_action_list_t *list, drv_out_t *out);
void drv_feed_topic(drv_t *d, double t, uint32_t notification_handle, drv_out_t *out);
/* An ActionTopic notification (the frame's handle, the decoded ActionNotification). */
void drv_feed_notification(drv_t *d, double t, uint32_t notification_handle,
                           const kortex_action_notification_t *n, drv_out_t *out);

/* Timers: deadman, the twist slot, the ARM_STATE tick, the Home timeout. */
void drv_step(drv_t *d, double t, drv_out_t *out);
/* Seconds from t until drv_step() has something to do (>= 0). */
double drv_next_due_s(const drv_t *d, double t);
/* Shutting down: zero twist + Stop if a twist may be executing. */
void drv_shutdown(drv_t *d, double t, drv_out_t *out);

const drv_stats_t *drv_stats(const drv_t *d);
int drv_twist_active(const drv_t *d);   /* a non-zero twist may be executing */
int drv_homing(const drv_t *d);         /* a Home is under way */
int drv_fault_latched(const drv_t *d);  /* an error frame said fault, feedback not yet clear */
const char *drv_reject_name(drv_reject_t r);
const char *drv_cmd_name(drv_cmd_kind_t k);

#endif
