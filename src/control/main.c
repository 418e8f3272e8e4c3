/* duet-control: the planner process. Subscribes ARM_STATE_LEFT/RIGHT and DETECTIONS,
 * runs control_step() at control.rate_hz and publishes ARM_TWIST_*, ARM_GRIPPER_* and
 * PLANNER_STATUS. Every decision is in control.c; this file only moves bytes.
 *
 *   duet-control [--config PATH] [--mode iapf|apf] [--fsm paper|scoped] [--attraction paper|braking]
 *                [--repulsion paper|horizontal] [--rest paper|hold] [--lift auto|free|locked]
 *                [--descent vertical|funnel] [--journal FILE [--journal-max-mb N]]
 *   duet-control [--config PATH] [--mode ..] [--fsm ..] [--attraction ..] [--repulsion ..] [--rest ..]
 *                [--lift ..] [--descent ..] --replay LOGFILE
 *
 * --mode, --fsm, --attraction, --repulsion, --rest, --lift and --descent override
 * control.mode, control.fsm, control.attraction, control.repulsion, control.rest,
 * control.lift and control.descent (the comparisons of README "iAPF against classic
 * APF"; a journal recorded under the paper's planner replays with --fsm paper
 * --attraction paper --repulsion paper --rest paper --descent vertical).
 *
 * --journal FILE records, as an LCM log, every input message with its monotonic
 * receive time, a CONTROL_TICK event per tick (its time, and the wall clock stamped on
 * the outputs: 8 bytes big-endian) and every command sent. Writes are buffered (stdio),
 * outside control_step().
 *
 * --replay feeds a log's ARM_STATE_* and DETECTIONS events to the same planner and
 * publishes nothing. A journal replays exactly: the ticks happen where they happened,
 * and each recorded command is compared, byte for byte, with the one the replay
 * computes ("replay ticks=... compared=... mismatches=0 ...", exit 1 on a mismatch).
 * A plain lcm-logger log has no ticks: the replay then ticks at the configured rate on
 * the log's timestamps, which is deterministic (the same log gives the same hash) but
 * not the live run's timing. */
#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <lcm/eventlog.h>
#include <lcm/lcm.h>

#include "common/args.h"
#include "common/auth.h"
#include "common/bus.h"
#include "common/clock.h"
#include "common/config.h"
#include "common/log.h"
#include "common/proc.h"
#include "control/control.h"

/* Encode buffers, sized once: no allocation while ticking. */
static uint8_t g_buf_status[16384];
static uint8_t g_buf_small[512];

#define CH_TICK "CONTROL_TICK"
/* Written once on a clean stop (8 bytes: the tick count): a journal without it was cut. */
#define CH_END "CONTROL_END"
#define JOURNAL_FLUSH_US 1000000   /* a SIGKILL loses at most this much of the journal */
/* First event of a journal that continues another (8 bytes: the segment number). */
#define CH_SEGMENT "CONTROL_SEGMENT"

typedef struct {
    control_t *ctl;
    bus_heartbeat_t *hb;
    lcm_eventlog_t *journal;   /* --journal, NULL when off */
    log_limit_t lim[CONTROL_REJ_NKINDS];
    log_limit_t lim_decode;
    log_limit_t lim_restart;
    int64_t last_seq[2];       /* of the latest decoded arm state, for the restart line */
    int64_t journal_flushed_us;
    const char *journal_path;
    long journal_max_bytes;    /* control.journal_max_mb: past it FILE becomes FILE.1 */
    int64_t journal_segment;
    double state_max_age, det_max_age, clock_skew;   /* s, from safety.* */
    int64_t stale_dropped;     /* messages older than their limit by their own stamp */
    log_limit_t lim_stale[2];  /* arm states, detections */
    int64_t tick_utime, tick_mono;   /* the latest tick's wall and monotonic time, us */
    int stuck_logged;          /* the no-progress line went out (control_no_progress) */
    double no_progress_s;      /* control.no_progress_s, for that line */
} app_t;

static void note_reject(app_t *app, control_reject_t r, const char *what)
{
    if (app->hb)
        app->hb->rx_rejected++;
    if (log_every(&app->lim[r], 5000000))
        log_warn("rejected %s: %s (%" PRId64 " more since last report)", what,
                 control_reject_name(r), app->lim[r].suppressed);
}

static const char *const k_op_names[] = { "?", "enable", "pause", "resume", "stop", "home",
                                           "clear-faults", "speed" };

/* An operator command: aged on the planner's own tick clock (the latest tick's wall time
 * plus the monotonic time since), which a replay has too, so a replay judges it alike.
 * Every command is logged with its sender and what became of it. */
static void feed_operator(app_t *app, const void *data, int len, int64_t t_us)
{
    duet_operator_cmd_t m;
    if (duet_operator_cmd_t_decode(data, 0, len, &m) < 0) {
        if (log_every(&app->lim_decode, 5000000))
            log_warn("undecodable %s message", BUS_CH_OPERATOR);
        if (app->hb)
            app->hb->rx_rejected++;
        return;
    }
    double age = app->tick_utime ? (double)(app->tick_utime + (t_us - app->tick_mono) - m.utime) * 1e-6 : NAN;
    op_verdict_t v = control_feed_operator(app->ctl, &m, age);
    const op_gate_t *g = control_operator(app->ctl);
    const char *name = m.command >= 1 && m.command <= 7 ? k_op_names[m.command] : "unknown command";
    if (v == OP_TAKEN)
        log_info("operator: %s from %s (seq %" PRId64 "): taken; now %s, speed %.0f %%", name, m.sender, m.seq,
                 op_mode_name(g->mode), 100.0 * g->speed_scale);
    else
        log_warn("operator: %s from %s (seq %" PRId64 ", %.3f s old): refused (%s); still %s", name, m.sender,
                 m.seq, age, op_verdict_name(v), op_mode_name(g->mode));
    if (app->hb)
        v == OP_TAKEN ? app->hb->rx_messages++ : app->hb->rx_rejected++;
    duet_operator_cmd_t_decode_cleanup(&m);
}

static void feed_raw(app_t *app, const char *channel, const void *data, int len, int64_t t_us)
{
    if (strcmp(channel, BUS_CH_OPERATOR) == 0) {
        feed_operator(app, data, len, t_us);
        return;
    }
    if (strcmp(channel, BUS_CH_DETECTIONS) == 0) {
        duet_detection_list_t m;
        if (duet_detection_list_t_decode(data, 0, len, &m) < 0) {
            if (log_every(&app->lim_decode, 5000000))
                log_warn("undecodable %s message", channel);
            if (app->hb)
                app->hb->rx_rejected++;
            return;
        }
        control_reject_t r = control_feed_detections(app->ctl, &m, t_us);
        duet_detection_list_t_decode_cleanup(&m);
        if (r != CONTROL_OK)
            note_reject(app, r, channel);
        else if (app->hb)
            app->hb->rx_messages++;
        return;
    }
    for (int arm = 0; arm < 2; arm++) {
        if (strcmp(channel, bus_ch_arm_state(arm)) != 0)
            continue;
        duet_arm_state_t m;
        if (duet_arm_state_t_decode(data, 0, len, &m) < 0) {
            if (log_every(&app->lim_decode, 5000000))
                log_warn("undecodable %s message", channel);
            if (app->hb)
                app->hb->rx_rejected++;
            return;
        }
        int64_t restarts = control_stats(app->ctl)->sender_restarts[arm];
        control_reject_t r = control_feed_arm_state(app->ctl, arm, &m, t_us);
        if (control_stats(app->ctl)->sender_restarts[arm] != restarts &&
            log_every(&app->lim_restart, 1000000))
            log_info("%s: seq %" PRId64 " after %" PRId64 ": a new sender (driver restarted)",
                     channel, m.seq, app->last_seq[arm]);
        app->last_seq[arm] = m.seq;
        duet_arm_state_t_decode_cleanup(&m);
        if (r != CONTROL_OK)
            note_reject(app, r, channel);
        else if (app->hb)
            app->hb->rx_messages++;
    }
}

static void journal_write(app_t *app, int64_t t_us, const char *channel, const void *data, int len)
{
    if (!app->journal)
        return;
    lcm_eventlog_event_t ev;
    memset(&ev, 0, sizeof ev);
    ev.timestamp = t_us;
    ev.channellen = (int32_t)strlen(channel);
    ev.channel = (char *)channel;
    ev.datalen = len;
    ev.data = (void *)data;
    if (lcm_eventlog_write_event(app->journal, &ev) != 0) {
        /* Disk full or gone: the journal stops, the cell runs on. */
        log_error("journal: write failed (%s); journaling stopped, the cell runs on (free disk space)",
                  strerror(errno));
        lcm_eventlog_destroy(app->journal);
        app->journal = NULL;
    }
}

static void put_be64(uint8_t b[8], int64_t v);

/* Size bound: the journal ends (with its end record) and becomes FILE.1, replacing an
 * older one, and a new segment starts: at most two segments, 2 x journal_max_mb. */
static void journal_rotate(app_t *app, int64_t t_us)
{
    uint8_t n[8];
    put_be64(n, control_stats(app->ctl)->ticks);
    journal_write(app, t_us, CH_END, n, 8);
    if (!app->journal)
        return;
    lcm_eventlog_destroy(app->journal);
    char old[1024];
    snprintf(old, sizeof old, "%s.1", app->journal_path);
    if (rename(app->journal_path, old) != 0)
        log_warn("journal: cannot rename %s to %s (%s)", app->journal_path, old, strerror(errno));
    app->journal = lcm_eventlog_create(app->journal_path, "w");
    if (!app->journal) {
        log_error("journal: cannot start a new segment in %s (%s); journaling stopped", app->journal_path,
                  strerror(errno));
        return;
    }
    put_be64(n, ++app->journal_segment);
    journal_write(app, t_us, CH_SEGMENT, n, 8);
    log_info("journal: segment %" PRId64 " in %s (the previous one is %s)", app->journal_segment,
             app->journal_path, old);
}

/* At least once a second, so that a killed process leaves its journal but the last second. */
static void journal_flush(app_t *app, int64_t t_us)
{
    if (app->journal && t_us - app->journal_flushed_us >= JOURNAL_FLUSH_US) {
        fflush(app->journal->f);
        app->journal_flushed_us = t_us;
        if (app->journal_max_bytes > 0 && ftell(app->journal->f) > app->journal_max_bytes)
            journal_rotate(app, t_us);
    }
}

static void put_be64(uint8_t b[8], int64_t v)
{
    for (int i = 0; i < 8; i++)
        b[i] = (uint8_t)((uint64_t)v >> (56 - 8 * i));
}

static int64_t get_be64(const uint8_t b[8])
{
    uint64_t v = 0;
    for (int i = 0; i < 8; i++)
        v = v << 8 | b[i];
    return (int64_t)v;
}

/* A message's own stamp: arm states and detection lists begin, after the 8-byte LCM
 * fingerprint, with their utime (wall clock, us, when published). Not a detection
 * list's frame_utime: that is the camera's clock (sim time in duet-sim, the device's
 * in duet-camera), which need not be ours. 0 when the message is too short to say. */
static int64_t message_stamp(const uint8_t *d, int len)
{
    return len >= 16 ? get_be64(d + 8) : 0;
}

/* Messages are aged by their own stamp, not by when they are dispatched: after a
 * stall of this process the socket still holds seconds-old states, and a detection
 * list stamped an hour ago is not a picture of the table. Dropped before the journal,
 * so that a replay sees exactly what the planner was fed. */
static int too_old(app_t *app, const char *channel, const void *data, int len)
{
    if (strcmp(channel, BUS_CH_OPERATOR) == 0)
        return 0;  /* judged by the operator gate, and logged, in feed_operator */
    int64_t stamp = message_stamp(data, len);
    if (stamp == 0)
        return 0;  /* undecodable: feed_raw says so */
    int det = strcmp(channel, BUS_CH_DETECTIONS) == 0;
    double age = (double)(clock_wall_us() - stamp) * 1e-6;
    double max_age = det ? app->det_max_age : app->state_max_age;
    if (age <= max_age + app->clock_skew && age >= -app->clock_skew)
        return 0;
    app->stale_dropped++;
    if (app->hb)
        app->hb->rx_rejected++;
    if (log_every(&app->lim_stale[det], 5000000))
        log_warn("dropped %s stamped %.3f s %s (limit %.3f s): %" PRId64 " so far; check the sender's clock",
                 channel, fabs(age), age >= 0 ? "ago" : "in the future", age >= 0 ? max_age : app->clock_skew,
                 app->stale_dropped);
    return 1;
}

static void on_msg(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    app_t *app = user;
    int64_t t = clock_mono_us();
    /* Every input is sealed by its channel's publisher (common/auth.h): anything else
     * is refused, counted and logged before it is looked at. */
    int len = (int)rbuf->data_size;
    if (bus_auth_check(channel, rbuf->data, &len, app->hb) != 0 || too_old(app, channel, rbuf->data, len))
        return;
    journal_write(app, t, channel, rbuf->data, len);
    feed_raw(app, channel, rbuf->data, len, t);
}


/* One command out: the journal keeps its encoding (what a replay recomputes; t_us < 0:
 * not a tick's command, not journaled), the bus gets it sealed as ours. */
static void send_command(lcm_t *lcm, app_t *app, int64_t t_us, const char *channel, int n)
{
    if (n <= 0)
        return;
    if (t_us >= 0)
        journal_write(app, t_us, channel, g_buf_small, n);
    bus_publish_sealed(lcm, channel, g_buf_small, n);
}

static void publish_out(lcm_t *lcm, app_t *app, int64_t t_us, const control_out_t *out)
{
    for (int i = 0; i < 2; i++) {
        if (out->send_action[i])
            send_command(lcm, app, t_us, bus_ch_arm_action(i),
                         duet_arm_action_t_encode(g_buf_small, 0, sizeof g_buf_small, &out->action[i]));
        if (out->send_twist)
            send_command(lcm, app, t_us, bus_ch_arm_twist(i),
                         duet_twist_cmd_t_encode(g_buf_small, 0, sizeof g_buf_small, &out->twist[i]));
        if (out->send_gripper[i])
            send_command(lcm, app, t_us, bus_ch_arm_gripper(i),
                         duet_gripper_cmd_t_encode(g_buf_small, 0, sizeof g_buf_small, &out->gripper[i]));
    }
    if (out->send_status) {
        int n = duet_planner_status_t_encode(g_buf_status, 0, sizeof g_buf_status, &out->status);
        if (n > 0)
            lcm_publish(lcm, BUS_CH_PLANNER_STATUS, g_buf_status, (unsigned)n);
    }
}

/* Logs FSM and safety changes: one line per event, never per tick. */
static void log_changes(const control_out_t *out, int8_t prev_state[2], int8_t prev_safety[2])
{
    static const char *names[8] = { "IDLE", "PICK", "PICK_LOCK", "GRIP", "PLACE",
                                    "PLACE_LOCK", "UNGRIP", "DONE" };
    for (int i = 0; i < 2; i++) {
        const duet_arm_plan_t *p = &out->status.arms[i];
        if (p->state != prev_state[i] && p->state >= 0 && p->state < 8)
            log_info("%s arm: %s (object %d)", bus_arm_name(i), names[p->state], (int)p->object_id);
        if (p->safety != prev_safety[i])
            log_info("%s arm: safety %s%s%s", bus_arm_name(i),
                     p->safety == 0 ? "ok" : p->safety == 1 ? "slow" : "stop",
                     p->safety_reason[0] ? ": " : "", p->safety_reason);
        prev_state[i] = p->state;
        prev_safety[i] = p->safety;
    }
}

static uint64_t fnv(uint64_t h, const void *p, size_t n)
{
    const uint8_t *b = p;
    for (size_t i = 0; i < n; i++) {
        h ^= b[i];
        h *= 1099511628211ULL;
    }
    return h;
}

/* 1 if the log holds CONTROL_TICK events (a --journal file). */
static int log_has_ticks(const char *path)
{
    lcm_eventlog_t *log = lcm_eventlog_create(path, "r");
    if (!log)
        return 0;
    int found = 0;
    lcm_eventlog_event_t *ev;
    while (!found && (ev = lcm_eventlog_read_next_event(log)) != NULL) {
        found = strcmp(ev->channel, CH_TICK) == 0;
        lcm_eventlog_free_event(ev);
    }
    lcm_eventlog_destroy(log);
    return found;
}

static uint64_t hash_out(uint64_t h, const control_out_t *out)
{
    for (int i = 0; i < 2; i++) {
        h = fnv(h, out->twist[i].linear, sizeof out->twist[i].linear);
        h = fnv(h, out->twist[i].angular, sizeof out->twist[i].angular);
        h = fnv(h, &out->gripper[i].position, sizeof out->gripper[i].position);
    }
    return h;
}

/* Compares a recorded command with the replay's: 1 same, 0 different, -1 not a command. */
static int same_command(const lcm_eventlog_event_t *ev, const control_out_t *out)
{
    for (int i = 0; i < 2; i++) {
        int n = -1;
        if (strcmp(ev->channel, bus_ch_arm_twist(i)) == 0)
            n = out->send_twist ? duet_twist_cmd_t_encode(g_buf_small, 0, sizeof g_buf_small, &out->twist[i]) : 0;
        else if (strcmp(ev->channel, bus_ch_arm_action(i)) == 0)
            n = out->send_action[i] ? duet_arm_action_t_encode(g_buf_small, 0, sizeof g_buf_small, &out->action[i]) : 0;
        else if (strcmp(ev->channel, bus_ch_arm_gripper(i)) == 0)
            n = out->send_gripper[i] ? duet_gripper_cmd_t_encode(g_buf_small, 0, sizeof g_buf_small, &out->gripper[i]) : 0;
        else
            continue;
        return n == ev->datalen && memcmp(g_buf_small, ev->data, (size_t)n) == 0;
    }
    return -1;
}

static int run_replay(control_t *ctl, const char *path)
{
    int journal = log_has_ticks(path);
    lcm_eventlog_t *log = lcm_eventlog_create(path, "r");
    if (!log) {
        log_error("cannot open log %s (check the path; any lcm-logger file or --journal file)", path);
        return 1;
    }
    app_t app;
    memset(&app, 0, sizeof app);
    app.ctl = ctl;
    static control_out_t out;
    int64_t period = control_period_us(ctl), next = -1, ticks = 0, compared = 0, mismatches = 0;
    int have_out = 0, ended = 0, segment = 0;
    uint64_t h = 1469598103934665603ULL;
    lcm_eventlog_event_t *ev;
    long read_to = 0;   /* file offset after the last whole event */
    while ((ev = lcm_eventlog_read_next_event(log)) != NULL) {
        int64_t ts = ev->timestamp;
        read_to = ftell(log->f);
        if (journal) {
            /* Exactly as it ran: ticks where they were, inputs in their order. */
            int same;
            if (strcmp(ev->channel, CH_END) == 0) {
                ended = 1;
            } else if (strcmp(ev->channel, CH_SEGMENT) == 0 && ev->datalen == 8) {
                segment = (int)get_be64(ev->data);
            } else if (strcmp(ev->channel, CH_TICK) == 0 && ev->datalen == 8) {
                control_step(ctl, ts, get_be64(ev->data), &out);
                app.tick_utime = get_be64(ev->data);
                app.tick_mono = ts;
                h = hash_out(h, &out);
                ticks++;
                have_out = 1;
            } else if (have_out && (same = same_command(ev, &out)) >= 0) {
                compared++;
                if (!same && mismatches++ == 0)
                    log_warn("replay differs from the recorded %s at tick %" PRId64, ev->channel, ticks);
            } else {
                feed_raw(&app, ev->channel, ev->data, ev->datalen, ts);
            }
        } else {
            if (next < 0)
                next = ts;
            while (next <= ts) {
                control_step(ctl, next, next, &out);
                app.tick_utime = app.tick_mono = next;
                h = hash_out(h, &out);
                next += period;
                ticks++;
            }
            feed_raw(&app, ev->channel, ev->data, ev->datalen, ts);
        }
        lcm_eventlog_free_event(ev);
    }
    /* The reader stops at the first event it cannot read whole: bytes after the last
     * whole event mean a file cut mid-record. */
    int cut = fseek(log->f, 0, SEEK_END) == 0 && ftell(log->f) > read_to;
    lcm_eventlog_destroy(log);
    const control_stats_t *st = control_stats(ctl);
    printf("replay %s ticks=%" PRId64 " compared=%" PRId64 " mismatches=%" PRId64 " placed=%" PRId64
           " d_min_seen=%.4f hash=%016" PRIx64 "\n",
           journal ? "journal" : "log", ticks, compared, mismatches, st->placed, st->d_min_seen, h);
    if (cut || (journal && !ended)) {
        log_error("replay: %s %s at tick %" PRId64 " (%s); only the ticks before it were compared",
                  journal ? "the journal" : "the log", cut ? "is cut mid-record" : "ends without its end record",
                  ticks, "the recording was truncated, or its process was killed or ran out of disk");
        return 3;
    }
    if (segment > 0 && mismatches) {
        /* The planner's state when this segment began is in the segment before. */
        printf("replay: segment %d continues an earlier one: its first commands depend on the state before it, "
               "so differences are expected (replay the whole run from segment 0 to compare exactly)\n", segment);
        return 0;
    }
    return mismatches ? 1 : 0;
}

/* The command line (common/args.h). */
typedef struct {
    const char *cfg_path, *replay, *journal, *mode, *fsm, *attraction, *repulsion, *rest, *lift, *descent;
    double journal_max_mb;   /* < 0: control.journal_max_mb */
} opts_t;

static const args_spec_t *control_args(opts_t *o)
{
    static args_opt_t opts[] = {
        { "--config", ARGS_STRING, NULL, "PATH", "configuration file", 0, 0, NULL, NULL },
        { "--mode", ARGS_CHOICE, NULL, "iapf|apf", "planner mode (overrides control.mode)", 0, 0, "iapf|apf", NULL },
        { "--journal", ARGS_STRING, NULL, "FILE", "record inputs, ticks and commands to FILE", 0, 0, NULL, NULL },
        { "--journal-max-mb", ARGS_DOUBLE, NULL, "N", "journal segment size (overrides control.journal_max_mb)",
          0, 1e9, NULL, NULL },
        { "--replay", ARGS_STRING, NULL, "LOGFILE", "replay a journal or an lcm-logger log, publish nothing", 0, 0,
          NULL, NULL },
        { "--fsm", ARGS_CHOICE, NULL, "paper|scoped", "priority lock (overrides control.fsm)", 0, 0, "paper|scoped",
          NULL },
        { "--attraction", ARGS_CHOICE, NULL, "paper|braking", "attraction near a goal (overrides control.attraction)",
          0, 0, "paper|braking", NULL },
        { "--repulsion", ARGS_CHOICE, NULL, "paper|horizontal", "repulsion direction (overrides control.repulsion)",
          0, 0, "paper|horizontal", NULL },
        { "--rest", ARGS_CHOICE, NULL, "paper|hold", "waiting arm near its equilibrium (overrides control.rest)",
          0, 0, "paper|hold", NULL },
        { "--lift", ARGS_CHOICE, NULL, "auto|free|locked", "lift after a grasp (overrides control.lift)",
          0, 0, "auto|free|locked", NULL },
        { "--descent", ARGS_CHOICE, NULL, "vertical|funnel", "descent to a part (overrides control.descent)",
          0, 0, "vertical|funnel", NULL },
        ARGS_END
    };
    static const args_spec_t spec = {
        "duet-control",
        "usage: duet-control [--config PATH] [--mode iapf|apf] [--fsm paper|scoped] [--attraction paper|braking]\n"
        "                    [--repulsion paper|horizontal] [--rest paper|hold] [--lift auto|free|locked]\n"
        "                    [--descent vertical|funnel] [--journal FILE [--journal-max-mb N]]\n"
        "                    | --replay LOGFILE\n",
        opts, 0, NULL, NULL, 0
    };
    opts[0].ptr = &o->cfg_path;
    opts[1].ptr = &o->mode;
    opts[2].ptr = &o->journal;
    opts[3].ptr = &o->journal_max_mb;
    opts[4].ptr = &o->replay;
    opts[5].ptr = &o->fsm;
    opts[6].ptr = &o->attraction;
    opts[7].ptr = &o->repulsion;
    opts[8].ptr = &o->rest;
    opts[9].ptr = &o->lift;
    opts[10].ptr = &o->descent;
    return &spec;
}

/* --journal: opened before ready, so that an unwritable path is one line and status 1. */
static int open_journal(app_t *app, const opts_t *o, const duet_config_t *cfg)
{
    app->journal = lcm_eventlog_create(o->journal, "w");
    if (!app->journal) {
        log_error("cannot write the journal %s (check the directory exists and is writable)", o->journal);
        return 1;
    }
    app->journal_path = o->journal;
    double mb = o->journal_max_mb >= 0.0 ? o->journal_max_mb : cfg->control.journal_max_mb;
    app->journal_max_bytes = (long)(mb * 1048576.0);
    log_info("journal: recording inputs, ticks and commands to %s (%s)", o->journal,
             mb > 0.0 ? "two segments of at most control.journal_max_mb each" : "unbounded");
    return 0;
}

static void subscribe_all(lcm_t *lcm, app_t *app, lcm_subscription_t *subs[4])
{
    subs[0] = lcm_subscribe(lcm, bus_ch_arm_state(0), on_msg, app);
    subs[1] = lcm_subscribe(lcm, bus_ch_arm_state(1), on_msg, app);
    subs[2] = lcm_subscribe(lcm, BUS_CH_DETECTIONS, on_msg, app);
    subs[3] = lcm_subscribe(lcm, BUS_CH_OPERATOR, on_msg, app);
    for (int i = 0; i < 4; i++)
        if (subs[i])
            lcm_subscription_set_queue_capacity(subs[i], 64);
}

static void log_start(const duet_config_t *cfg, const char *cfg_path)
{
    log_info("mode %s, %.0f Hz, allocation %s, config %s",
             cfg->control.mode == CONFIG_MODE_APF ? "apf" : "iapf", cfg->control.rate_hz,
             cfg->control.alloc_mode == CONFIG_ALLOC_NEAREST ? "nearest" : "class", cfg_path);
    if (cfg->control.start_enabled)
        log_info("operator: motion enabled at start (operator.start_enabled)");
    else
        log_info("operator: motion disabled until 'duet-ctl enable'");
}

/* Task events, one line each (counters from the planner). */
static void log_task_events(const control_t *ctl)
{
    static int64_t seen_placed, seen_failed, seen_aborts;
    const control_stats_t *cs = control_stats(ctl);
    if (cs->placed != seen_placed)
        log_info("placed an object (%" PRId64 " in total)", cs->placed);
    if (cs->grasp_failures != seen_failed)
        log_warn("grasp failed: the fingers closed on nothing (%" PRId64 " so far)", cs->grasp_failures);
    if (cs->aborts != seen_aborts)
        log_warn("pick aborted: target lost or timed out (%" PRId64 " so far)", cs->aborts);
    seen_placed = cs->placed;
    seen_failed = cs->grasp_failures;
    seen_aborts = cs->aborts;
    /* Parts found in a gripper at start: carried on, never dropped. */
    static int64_t seen_adopted[2];
    for (int i = 0; i < 2; i++) {
        if (cs->adopted[i] != seen_adopted[i])
            log_info("%s arm: found holding a part at start: carrying it to its bin", bus_arm_name(i));
        seen_adopted[i] = cs->adopted[i];
    }
}

/* The heartbeat: OK, or DEGRADED with why. A cell that places nothing while parts are
 * pending says so: one line when it begins, one when it ends, and the heartbeat's
 * message while it lasts. */
static void report_health(app_t *app, const control_out_t *out)
{
    char stuck_msg[160];
    int stuck = control_no_progress(app->ctl, stuck_msg, sizeof stuck_msg);
    if (stuck && !app->stuck_logged)
        log_warn("%s (control.no_progress_s = %.0f s)", stuck_msg, app->no_progress_s);
    else if (!stuck && app->stuck_logged)
        log_info("progress again: %" PRId64 " placed", control_stats(app->ctl)->placed);
    app->stuck_logged = stuck;
    const duet_arm_plan_t *a = out->status.arms;
    int ok = a[0].safety != 2 && a[1].safety != 2;
    if (ok && !stuck)
        bus_heartbeat_set(app->hb, DUET_HEARTBEAT_T_OK, "running");
    else if (ok)
        bus_heartbeat_set(app->hb, DUET_HEARTBEAT_T_DEGRADED, "%s", stuck_msg);
    else
        bus_heartbeat_set(app->hb, DUET_HEARTBEAT_T_DEGRADED, "%s%sleft %s, right %s", stuck ? stuck_msg : "",
                          stuck ? "; " : "", a[0].safety_reason[0] ? a[0].safety_reason : "ok",
                          a[1].safety_reason[0] ? a[1].safety_reason : "ok");
    bus_heartbeat_poll(app->hb);
}

/* One tick: step the planner, journal the tick, publish, log what changed. */
static void tick(lcm_t *lcm, app_t *app, control_out_t *out)
{
    int64_t t0 = clock_mono_us();
    int64_t utime = clock_wall_us();
    control_step(app->ctl, t0, utime, out);
    app->tick_utime = utime;
    app->tick_mono = t0;
    int64_t t1 = clock_mono_us();
    out->status.tick_us = (float)(t1 - t0);
    if (app->journal) {
        uint8_t tk[8];
        put_be64(tk, utime);
        journal_write(app, t0, CH_TICK, tk, 8);
    }
    publish_out(lcm, app, t0, out);
    journal_flush(app, t0);
}

/* The live loop until SIGINT/SIGTERM; leaves the last outputs in *out. */
static void run_live(lcm_t *lcm, app_t *app, control_out_t *out)
{
    /* The period is the planner's (control_period_us): live runs tick exactly as the
     * planner counts time, and as --replay of an lcm-logger log paces itself. */
    clock_rate_t rate;
    clock_rate_init_us(&rate, control_period_us(app->ctl));
    int8_t prev_state[2] = { -1, -1 }, prev_safety[2] = { -1, -1 };
    int64_t overruns_logged = 0;
    while (!proc_should_stop()) {
        /* Wait for the deadline, dispatching messages as they come (never past it). */
        int64_t rem;
        while ((rem = clock_rate_remaining_us(&rate)) > 0 && !proc_should_stop())
            if (bus_handle_for(lcm, rem) < 0)
                break;
        if (proc_should_stop())
            break;
        tick(lcm, app, out);
        clock_rate_advance(&rate);
        log_changes(out, prev_state, prev_safety);
        log_task_events(app->ctl);
        report_health(app, out);
        /* The loop itself is healthy even while the arms are stopped for safety. */
        proc_watchdog();
        if (rate.overruns > overruns_logged && rate.overruns % 100 == 1) {
            log_warn("control loop overran %" PRId64 " times", rate.overruns);
            overruns_logged = rate.overruns;
        }
    }
}

/* Leave the arms still (one last zero twist each), close the bus, end the journal. */
static void shut_down(lcm_t *lcm, app_t *app, control_out_t *out, lcm_subscription_t *subs[4])
{
    for (int i = 0; i < 2; i++) {
        memset(out->twist[i].linear, 0, sizeof out->twist[i].linear);
        memset(out->twist[i].angular, 0, sizeof out->twist[i].angular);
        out->twist[i].utime = clock_wall_us();
        send_command(lcm, app, -1, bus_ch_arm_twist(i),
                     duet_twist_cmd_t_encode(g_buf_small, 0, sizeof g_buf_small, &out->twist[i]));
    }
    proc_stopping();
    bus_heartbeat_set(app->hb, DUET_HEARTBEAT_T_STOPPING, "stopping");
    for (int i = 0; i < 4; i++)
        if (subs[i])
            lcm_unsubscribe(lcm, subs[i]);
    lcm_destroy(lcm);
    if (app->journal) {
        uint8_t n[8];
        put_be64(n, control_stats(app->ctl)->ticks);
        journal_write(app, clock_mono_us(), CH_END, n, 8);
        lcm_eventlog_destroy(app->journal);
        app->journal = NULL;
    }
}

/* Live: bus, key, journal, then the loop. Exit status 0, 1 (bus, journal) or 2 (key). */
static int live(control_t *ctl, const duet_config_t *cfg, const opts_t *o)
{
    char err[256];
    proc_install_signals();
    lcm_t *lcm = bus_open(cfg->lcm.url);
    if (!lcm)
        return 1;
    static bus_heartbeat_t hb;
    bus_heartbeat_init(&hb, lcm, "duet-control");
    static app_t app;
    app.ctl = ctl;
    app.hb = &hb;
    if (bus_auth_init(cfg->bus.key_file, AUTH_SENDER_CONTROL, err, sizeof err) != 0) {
        log_error("%s", err);
        lcm_destroy(lcm);
        return 2;
    }
    app.state_max_age = cfg->safety.state_max_age;
    app.no_progress_s = cfg->control.no_progress_s;
    app.det_max_age = cfg->safety.det_max_age;
    app.clock_skew = cfg->safety.clock_skew;
    if (o->journal && open_journal(&app, o, cfg) != 0) {
        lcm_destroy(lcm);
        return 1;
    }
    lcm_subscription_t *subs[4];
    subscribe_all(lcm, &app, subs);
    log_start(cfg, o->cfg_path);
    proc_ready("duet-control");
    static control_out_t out;
    run_live(lcm, &app, &out);
    shut_down(lcm, &app, &out, subs);
    return 0;
}

int main(int argc, char **argv)
{
    opts_t o = { config_default_path(), NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, -1.0 };
    int status;
    if (args_parse(control_args(&o), argc, argv, &status))
        return status;
    log_init("duet-control", LOG_INFO);
    static duet_config_t cfg;
    config_load_or_exit(o.cfg_path, &cfg);
    /* The launcher's and bench's comparison switches, each its config key's choice by
     * name (args_parse has checked it against the same names). */
    const struct { const char *name, *key; } over[] = {
        { o.mode, "control.mode" },           { o.fsm, "control.fsm" },
        { o.attraction, "control.attraction" }, { o.repulsion, "control.repulsion" },
        { o.rest, "control.rest" },           { o.lift, "control.lift" },
        { o.descent, "control.descent" },
    };
    for (size_t k = 0; k < sizeof over / sizeof over[0]; k++)
        if (over[k].name && config_set_enum(&cfg, over[k].key, over[k].name) != 0) {
            log_error("%s = \"%s\": not one of its choices (duet-control --help lists them)", over[k].key,
                      over[k].name);
            return 2;
        }
    char err[256];
    control_t *ctl = control_create(&cfg, err, sizeof err);
    if (!ctl) {
        log_error("%s", err);
        return 2;
    }
    int rc = o.replay ? run_replay(ctl, o.replay) : live(ctl, &cfg, &o);
    control_destroy(ctl);
    if (rc == 0 && !o.replay)
        log_info("stopped");
    return rc;
}
