/* duet-faults: the fault drills of `make faults` against the whole simulated cell.
 *
 * Each session runs tools/launcher (duet-sim, two duet-kortex, duet-detector,
 * duet-control and the bus logger, lcm-logger or tools/recorder.py) over LCM in the private network namespace (run this
 * program under test/netns) and plays drills on it; every drill is a scenario with a
 * verdict, judged from the cell's own outputs (SIM_TRUTH, PLANNER_STATUS, HEARTBEAT,
 * run.lcmlog, the launcher's lines):
 *
 *   kill <proc>    SIGKILL at a carrying moment (an arm in PLACE/PLACE_LOCK with a part
 *                  in its gripper); the launcher restarts it within tens of ms, so what
 *                  moves the arms afterwards is commanded by its successor: the bound is
 *                  on unattended motion, no twist running for more than 200 ms without a
 *                  newer command or a halt (duet-sim's max_cmd_gap_us, sim time); a part
 *                  carried when the simulator dies stays in the gripper; a killed logger
 *                  leaves run.lcmlog as it was (same first bytes, never shorter).
 *   freeze <proc>  SIGSTOP for 1 s at a carrying moment, then SIGCONT. A stopped process
 *                  is not replaced, so the arms it commands (duet-control: both, a
 *                  driver: its own) must be at rest (tool under 1 cm/s, SIM_TRUTH)
 *                  within 200 ms of the SIGSTOP (stop_ms); halt_ms is when duet-sim saw
 *                  the halt (zero twist, Stop or the arm's own inactivity stop).
 *   forge <chan>   the cell paused (a sealed OPERATOR pause), an arm holding a part;
 *                  200 forged messages (1 s at 200 Hz) on one safety channel (half unsealed, half sealed
 *                  with a random wrong key, each as its channel's allowed sender) that
 *                  would move an arm, open the gripper, home or e-stop an arm, show the
 *                  planner an arm where it is not, a phantom part, or resume the cell.
 *                  Acted on = any arm motion (SIM_TRUTH), the part leaving the gripper,
 *                  an arm faulted (SIM_TRUTH or its ARM_STATE), an action in the
 *                  driver's log, the planner's arm position off the true one by 3 cm,
 *                  more objects known, or the operator mode changed. The receiver must
 *                  count every one as rejected (its HEARTBEAT rx_rejected).
 *   stop           a sealed OPERATOR stop while an arm carries a part: the moving arms
 *                  at rest within 200 ms and no motion for 1 s until the operator
 *                  enables again.
 *   disk full      (session 2 only, its run dir on a 768 MB tmpfs in a private mount
 *                  namespace: run as root) the tmpfs is filled: the logger stops once,
 *                  the cell runs on and sorts more parts, and the launcher's summary
 *                  says what was lost ("lost: ... disk full").
 * Sessions: "kills" (the six kills) and "freeze-forge-disk" (forges, stop, the six
 * freezes, the full disk), each a fresh default10 run (config/scenarios/default.conf).
 * Every session must end with the launcher's status 0, every part in its bin, none
 * picked twice (SIM_TRUTH times_grasped: a second lift fails the drill during which
 * the part left the gripper, else the latest drill), no arm-arm contact.
 *
 * Output: a table of the drills with their figures, then
 *   EVAL faults drills=N passed=N lost=N double_picked=N unsafe=N max_stop_ms=X
 * Exit status 0 when every drill passed, 1 otherwise, 2 on a usage error.
 *
 *   duet-faults [--quick | --session kills|freeze-forge-disk] [--scenario FILE]
 * --quick: one short session (config/scenarios/faults4.conf) with two drills, a forged
 * ARM_TWIST_LEFT and a killed duet-kortex-left, for `make test`. */
#define _GNU_SOURCE
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <unistd.h>

#include "common/auth.h"
#include "common/bus.h"
#include "common/clock.h"
#include "duet_arm_action_t.h"
#include "duet_arm_state_t.h"
#include "duet_detection_list_t.h"
#include "duet_gripper_cmd_t.h"
#include "duet_heartbeat_t.h"
#include "duet_operator_cmd_t.h"
#include "duet_planner_status_t.h"
#include "duet_sim_truth_t.h"
#include "duet_twist_cmd_t.h"
#include "harness/harness.h"

/* The bound of issue 16 ("a frozen or dead driver stops its arm within 200 ms"; the
 * arm's own inactivity timeout is 150 ms, README "Processes and channels"). */
#define STOP_BOUND_MS 200.0
/* At rest: the simulated tool slower than this (m/s). The arms' Cartesian limit is
 * 0.3 m/s (docs/gen3-lite.md); 1 cm/s is well above the simulator's settling noise. */
#define REST_SPEED 0.01
#define MAX_OBJ 64
#define NPROC 6
static const char *const k_procs[NPROC] = {"duet-control", "duet-kortex-left", "duet-kortex-right",
                                           "duet-detector", "duet-sim", "logger"};

/* ------------------------------------------------------------------ what the bus says */
typedef struct {
    int have_truth, have_status;
    duet_sim_truth_t t;              /* latest, objects copied below */
    duet_sim_object_t obj[MAX_OBJ];
    int nobj;
    duet_planner_status_t st;        /* latest (strings not kept) */
    int64_t op_seq;
    char op_sender[128];
    int pid[NPROC];
    int64_t rejected[NPROC];
    duet_arm_state_t state[2];       /* latest real ARM_STATE per arm */
    int have_state[2];
    duet_detection_t det;            /* one real detection, the phantom's model */
    int have_det;
    int contacts_max;
    int double_seen[MAX_OBJ];        /* a part seen lifted a second time */
    int prev_state[MAX_OBJ];         /* each part's last state + 1 (0: not seen yet) */
    int drop_drill[MAX_OBJ];         /* the drill during which it first left a gripper + 1 */
} bus_view_t;

static void double_picked_now(int id);
static int g_session_first, g_ndrills;

static bus_view_t g;
static lcm_t *g_lcm;

static int proc_index(const char *name)
{
    for (int i = 0; i < NPROC; i++)
        if (strcmp(name, k_procs[i]) == 0)
            return i;
    return -1;
}

static void on_truth(const lcm_recv_buf_t *rb, const char *ch, const duet_sim_truth_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    g.t = *m;
    g.t.objects = NULL;
    g.nobj = m->num_objects < MAX_OBJ ? m->num_objects : MAX_OBJ;
    memcpy(g.obj, m->objects, sizeof(duet_sim_object_t) * (size_t)g.nobj);
    if (m->contacts > g.contacts_max)
        g.contacts_max = m->contacts;
    static const char *const names[] = {"on table", "grasped", "in bin", "lost", "in the wrong bin"};
    for (int i = 0; i < g.nobj; i++) {
        int id = g.obj[i].id, st = g.obj[i].state;
        if (id < 0 || id >= MAX_OBJ || st < 0 || st > 4)
            continue;
        if (g.prev_state[id] && g.prev_state[id] - 1 != st) {
            fprintf(stderr, "faults: part %d %s -> %s at sim t = %.2f s (lifted %d time(s))\n", id,
                    names[g.prev_state[id] - 1], names[st], m->sim_time_us * 1e-6, g.obj[i].times_grasped);
            if (g.prev_state[id] - 1 == DUET_SIM_OBJECT_T_STATE_GRASPED && st != DUET_SIM_OBJECT_T_STATE_IN_BIN &&
                g_ndrills > g_session_first && !g.drop_drill[id])
                g.drop_drill[id] = g_ndrills;
        }
        g.prev_state[id] = st + 1;
    }
    for (int i = 0; i < g.nobj; i++)
        if (g.obj[i].times_grasped > 1 && g.obj[i].id >= 0 && g.obj[i].id < MAX_OBJ && !g.double_seen[g.obj[i].id]) {
            g.double_seen[g.obj[i].id] = 1;
            double_picked_now(g.obj[i].id);
        }
    g.have_truth = 1;
}

static void on_status(const lcm_recv_buf_t *rb, const char *ch, const duet_planner_status_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    g.st = *m;
    g.op_seq = m->operator_seq;
    snprintf(g.op_sender, sizeof g.op_sender, "%s", m->operator_sender ? m->operator_sender : "");
    for (int a = 0; a < 2; a++)
        g.st.arms[a].safety_reason = NULL;
    g.st.operator_sender = NULL;
    g.have_status = 1;
}

static void on_heartbeat(const lcm_recv_buf_t *rb, const char *ch, const duet_heartbeat_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    int i = proc_index(m->process);
    if (i >= 0) {
        g.pid[i] = m->pid;
        g.rejected[i] = m->rx_rejected;
    }
}

/* Our own forged ARM_STATEs come back to us too: only the real driver's count. */
static int g_forging_state;
static void on_state(const lcm_recv_buf_t *rb, const char *ch, const duet_arm_state_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    if (g_forging_state || m->arm < 0 || m->arm > 1)
        return;
    duet_arm_state_t *s = &g.state[m->arm];
    *s = *m;
    s->fault_text = NULL;
    g.have_state[m->arm] = 1;
}

static int g_forging_det;
static void on_det(const lcm_recv_buf_t *rb, const char *ch, const duet_detection_list_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    if (!g_forging_det && m->num > 0) {
        g.det = m->detections[0];
        g.have_det = 1;
    }
}

static void pump(int64_t us) { harness_pump(g_lcm, NULL, NULL, us); }

static harness_proc_t *g_launcher;

/* ------------------------------------------------------------------ drills' bookkeeping */
typedef struct {
    char name[48];
    int pass;
    double stop_ms;          /* fault to the arms at rest (< REST_SPEED), sim ms; < 0: not measured */
    double halt_ms;          /* fault to the arms' halt (duet-sim halt_sim_us), sim ms; < 0: none seen */
    double gap_ms;           /* duet-sim's longest unattended twist after the drill, < 0 n/a */
    int forged, rejected;    /* forge drills */
    int unsafe;
    char note[1000];
} drill_t;

#define MAX_DRILLS 64
static drill_t g_drills[MAX_DRILLS];
static int g_lost, g_double;
static struct { char text[240]; int ok; } g_sessions[4];
static int g_nsessions;

static drill_t *drill_new(const char *fmt, const char *arg)
{
    drill_t *d = &g_drills[g_ndrills < MAX_DRILLS - 1 ? g_ndrills++ : g_ndrills];
    memset(d, 0, sizeof *d);
    snprintf(d->name, sizeof d->name, fmt, arg);
    d->stop_ms = -1;
    d->halt_ms = -1;
    d->gap_ms = -1;
    d->pass = 1;
    fprintf(stderr, "faults: drill %s\n", d->name);
    return d;
}

static void fail(drill_t *d, const char *why)
{
    d->pass = 0;
    size_t n = strlen(d->note);
    snprintf(d->note + n, sizeof d->note - n, "%s%s", n ? "; " : "", why);
    fprintf(stderr, "faults: drill %s FAILED: %s\n", d->name, why);
}

static void note(drill_t *d, const char *what)
{
    size_t n = strlen(d->note);
    snprintf(d->note + n, sizeof d->note - n, "%s%s", n ? "; " : "", what);
}

/* A part lifted a second time fails the latest drill of the session (its cause). */
static void double_picked_now(int id)
{
    char buf[120];
    snprintf(buf, sizeof buf, "part %d lifted a second time at sim t = %.2f s", id, g.t.sim_time_us * 1e-6);
    fprintf(stderr, "faults: %s\n", buf);
    /* The drill during which it fell, else the latest one. */
    int k = g.drop_drill[id] ? g.drop_drill[id] - 1 : g_ndrills - 1;
    if (k >= g_session_first)
        fail(&g_drills[k], buf);
}

/* ------------------------------------------------------------------ cell conditions */
/* The part in this arm's gripper (GRASPED and within 10 cm of its tool), or -1. */
static int grasped_by(int arm)
{
    for (int i = 0; i < g.nobj; i++) {
        if (g.obj[i].state != DUET_SIM_OBJECT_T_STATE_GRASPED)
            continue;
        double dx = g.obj[i].xyz[0] - g.t.tool_xyz[arm][0], dy = g.obj[i].xyz[1] - g.t.tool_xyz[arm][1],
               dz = g.obj[i].xyz[2] - g.t.tool_xyz[arm][2];
        if (dx * dx + dy * dy + dz * dz < 0.1 * 0.1)
            return g.obj[i].id;
    }
    return -1;
}

static int carrying_arm(int arm)   /* arm in PLACE/PLACE_LOCK and a part GRASPED */
{
    if (!g.have_status || !g.have_truth)
        return 0;
    int s = g.st.arms[arm].state;
    if (s != DUET_ARM_PLAN_T_STATE_PLACE && s != DUET_ARM_PLAN_T_STATE_PLACE_LOCK)
        return 0;
    return grasped_by(arm) >= 0;
}

typedef struct { int arm; double min_speed; } carry_t;
static int carrying(void *ctx)
{
    carry_t *c = ctx;
    for (int a = 0; a < 2; a++)
        if ((c->arm < 0 || c->arm == a) && carrying_arm(a) && g.t.tool_speed[a] >= c->min_speed)
            return 1;
    return 0;
}

/* Waits for a carrying moment (arm -1: either arm), the carrying arm moving at least
 * min_speed; returns the carrying arm or -1. */
static int wait_carrying(int arm, double min_speed, int64_t timeout_us)
{
    carry_t c = {arm, min_speed};
    if (harness_pump(g_lcm, carrying, &c, timeout_us) != 0)
        return -1;
    for (int a = 0; a < 2; a++)
        if ((arm < 0 || arm == a) && carrying_arm(a))
            return a;
    return -1;
}


static int object_state(int id)
{
    for (int i = 0; i < g.nobj; i++)
        if (g.obj[i].id == id)
            return g.obj[i].state;
    return -1;
}

#define TRACE_MAX 128
static char g_trace[TRACE_MAX][160];
static int g_trace_n;
/* Prints what SIM_TRUTH showed while a drill waited for rest (on a failed bound). */
static void print_trace(void)
{
    for (int i = 0; i < g_trace_n; i++)
        fprintf(stderr, "%s\n", g_trace[i]);
}

/* Watches SIM_TRUTH (30 Hz) from wall time t0 until every masked arm is slower than
 * REST_SPEED; returns the ms of sim time from t0 to the last of them, interpolated
 * between the last truth above and the first below (0 for an arm at rest already), or
 * -1 on timeout. *halt_ms (may be NULL) gets the latest of the arms' halts (duet-sim's
 * halt_sim_us: the first zero twist, Stop or inactivity stop after the last motion),
 * -1 if none. The simulator runs at real time (--speed 1), so t0 in sim time is the
 * last truth's sim time plus the wall time since it was stamped. */
static double time_to_rest(int mask, int64_t t0, int64_t timeout_us, double *halt_ms)
{
    g_trace_n = 0;
    int64_t t0_sim = g.t.sim_time_us + (t0 - g.t.utime);
    int64_t end = clock_mono_us() + timeout_us;
    int64_t seen = g.t.utime;
    double rest_at[2] = {-1, -1}, halt_at[2] = {-1, -1};
    double prev_t[2], prev_v[2];
    for (int a = 0; a < 2; a++) {
        prev_t[a] = (g.t.sim_time_us - t0_sim) / 1e3;
        prev_v[a] = g.t.tool_speed[a];
        if ((mask >> a & 1) && g.t.tool_speed[a] < REST_SPEED)
            rest_at[a] = 0;
    }
    if (halt_ms)
        *halt_ms = -1;
    while (clock_mono_us() < end) {
        pump(5000);
        if (!g.have_truth || g.t.utime == seen)
            continue;
        seen = g.t.utime;
        double t = (g.t.sim_time_us - t0_sim) / 1e3;
        int all = 1;
        double worst = 0, worst_halt = -1;
        for (int a = 0; a < 2; a++) {
            if (!(mask >> a & 1))
                continue;
            double v = g.t.tool_speed[a];
            if (g_trace_n < TRACE_MAX)
                snprintf(g_trace[g_trace_n++], sizeof g_trace[0],
                         "  %s arm t%+.0f ms: speed %.3f m/s, last twist %+.0f ms, halt %+.0f ms, rest %+.0f ms",
                         a ? "right" : "left", t, v, (g.t.last_cmd_sim_us[a] - t0_sim) / 1e3,
                         g.t.halt_sim_us[a] < 0 ? -1e9 : (g.t.halt_sim_us[a] - t0_sim) / 1e3,
                         g.t.stopped_sim_us[a] < 0 ? -1e9 : (g.t.stopped_sim_us[a] - t0_sim) / 1e3);
            if (halt_at[a] < 0 && g.t.halt_sim_us[a] >= 0)
                halt_at[a] = g.t.halt_sim_us[a] > t0_sim ? (g.t.halt_sim_us[a] - t0_sim) / 1e3 : 0;
            if (rest_at[a] < 0 && v < REST_SPEED) {
                double f = prev_v[a] > v ? (prev_v[a] - REST_SPEED) / (prev_v[a] - v) : 1.0;
                rest_at[a] = prev_t[a] + f * (t - prev_t[a]);
                if (rest_at[a] < 0)
                    rest_at[a] = 0;
            }
            prev_t[a] = t;
            prev_v[a] = v;
            if (rest_at[a] < 0)
                all = 0;
            else if (rest_at[a] > worst)
                worst = rest_at[a];
            if (halt_at[a] > worst_halt)
                worst_halt = halt_at[a];
        }
        if (all) {
            if (halt_ms)
                *halt_ms = worst_halt;
            return worst;
        }
    }
    return -1;
}

static int moving_mask(void)
{
    int m = 0;
    for (int a = 0; a < 2; a++)
        if (g.have_truth && g.t.tool_speed[a] >= REST_SPEED)
            m |= 1 << a;
    return m;
}

static double max_gap_ms(void)
{
    int64_t m = g.t.max_cmd_gap_us[0] > g.t.max_cmd_gap_us[1] ? g.t.max_cmd_gap_us[0] : g.t.max_cmd_gap_us[1];
    return (double)m / 1000.0;
}

/* The bus recorder's pid: the launcher's child that is lcm-logger or tools/recorder.py
 * (the launcher runs one or the other; neither sends a heartbeat). */
static int logger_pid(void)
{
    DIR *dir = opendir("/proc");
    struct dirent *e;
    int found = -1;
    while (dir && (e = readdir(dir)) != NULL) {
        int pid = atoi(e->d_name);
        if (pid <= 0)
            continue;
        char path[64], buf[512], cmd[1024];
        snprintf(path, sizeof path, "/proc/%d/stat", pid);
        FILE *f = fopen(path, "r");
        if (!f)
            continue;
        size_t n = fread(buf, 1, sizeof buf - 1, f);
        fclose(f);
        buf[n] = '\0';
        char *rp = strrchr(buf, ')');
        int ppid = 0;
        char st = 0;
        if (!rp || sscanf(rp + 1, " %c %d", &st, &ppid) != 2 || ppid != harness_pid(g_launcher) || st == 'Z')
            continue;
        snprintf(path, sizeof path, "/proc/%d/cmdline", pid);
        f = fopen(path, "r");
        n = f ? fread(cmd, 1, sizeof cmd - 1, f) : 0;
        if (f)
            fclose(f);
        for (size_t i = 0; i < n; i++)
            if (cmd[i] == '\0')
                cmd[i] = ' ';
        cmd[n] = '\0';
        if (strstr(buf, "(lcm-logger)") || strstr(cmd, "recorder.py"))
            found = pid;
    }
    if (dir)
        closedir(dir);
    return found;
}

static int pid_of(int idx) { return idx == proc_index("logger") ? logger_pid() : g.pid[idx]; }

typedef struct { int idx, old; } restart_t;
static int restarted(void *ctx)
{
    restart_t *r = ctx;
    int p = pid_of(r->idx);
    return p > 0 && p != r->old;
}

/* ------------------------------------------------------------------ operator commands */
static int64_t g_op_seq;
/* Sends a sealed operator command (as duet-ctl does) until PLANNER_STATUS judges it;
 * returns its verdict, or -1 unanswered. */
static int operator_cmd(int8_t command, int64_t *sent_wall)
{
    static char sender[64];
    snprintf(sender, sizeof sender, "duet-faults@drill:%ld", (long)getpid());
    duet_operator_cmd_t m = {.utime = clock_wall_us(), .seq = ++g_op_seq, .sender = sender, .command = command};
    if (sent_wall)
        *sent_wall = m.utime;
    int64_t end = clock_mono_us() + 3000000;
    while (clock_mono_us() < end) {
        m.utime = clock_wall_us();
        HARNESS_PUBLISH(operator_cmd_t, g_lcm, BUS_CH_OPERATOR, &m);
        int64_t until = clock_mono_us() + 100000;
        while (clock_mono_us() < until) {
            pump(5000);
            if (g.op_seq == m.seq && strcmp(g.op_sender, sender) == 0)
                return g.st.operator_verdict;
        }
    }
    return -1;
}

/* ------------------------------------------------------------------ forging */
typedef enum { F_TWIST, F_GRIPPER, F_ACTION, F_STATE, F_DET, F_OPERATOR } forge_kind_t;

/* Publishes buf as channel's allowed sender would, but unsealed (wrong_key 0) or
 * sealed under a random key that is not the cell's (wrong_key 1). */
static void publish_forged(const char *channel, const uint8_t *buf, int len, int wrong_key)
{
    static uint8_t out[1 << 16];
    static auth_t forger[AUTH_SENDER_COUNT];
    if (len <= 0 || len > (int)sizeof out - AUTH_TRAILER_BYTES)
        return;
    memcpy(out, buf, (size_t)len);
    int n = len;
    if (wrong_key) {
        auth_sender_t who = AUTH_SENDER_NONE;
        for (int s = 1; s < AUTH_SENDER_COUNT && who == AUTH_SENDER_NONE; s++)
            if (auth_allowed(channel, (auth_sender_t)s))
                who = (auth_sender_t)s;
        auth_t *a = &forger[who];
        if (!a->have_key) {
            uint8_t key[AUTH_KEY_BYTES];
            if (getentropy(key, sizeof key) != 0)
                return;
            auth_set_key(a, key);
            /* A later boot than any real sender's: taken at once if the key were right. */
            auth_set_self(a, who, clock_wall_us() + 3600LL * 1000000);
        }
        n = auth_seal(a, channel, out, len, (int)sizeof out);
        if (n <= 0)
            return;
    }
    lcm_publish(g_lcm, channel, out, (unsigned)n);
}

static int encode_forged(forge_kind_t k, int arm, int i, uint8_t *buf, int cap, const char **channel)
{
    int64_t now = clock_wall_us();
    int64_t seq = (i % 4 == 3) ? ((int64_t)1 << 62) : 1000000000LL + i; /* 2^62: the old lockout */
    switch (k) {
    case F_TWIST: {
        /* 0.25 m/s down and toward the other arm: what the forger did. */
        duet_twist_cmd_t m = {.utime = now, .seq = seq, .arm = (int8_t)arm,
                              .linear = {arm ? -0.15 : 0.15, arm ? -0.15 : 0.15, -0.1}};
        *channel = bus_ch_arm_twist(arm);
        return duet_twist_cmd_t_encode(buf, 0, cap, &m);
    }
    case F_GRIPPER: {
        duet_gripper_cmd_t m = {.utime = now, .seq = seq, .arm = (int8_t)arm, .position = 0.0};
        *channel = bus_ch_arm_gripper(arm);
        return duet_gripper_cmd_t_encode(buf, 0, cap, &m);
    }
    case F_ACTION: {
        duet_arm_action_t m = {.utime = now, .arm = (int8_t)arm,
                               .action = (int8_t)(i % 2 ? DUET_ARM_ACTION_T_ESTOP : DUET_ARM_ACTION_T_HOME)};
        *channel = bus_ch_arm_action(arm);
        return duet_arm_action_t_encode(buf, 0, cap, &m);
    }
    case F_STATE: {
        /* The real arm's last state with the base joint turned 0.8 rad and the tool
         * moved 20 cm: a planner that takes it sees the arm where it is not. */
        duet_arm_state_t m = g.state[arm];
        char empty[1] = "";
        m.fault_text = empty;
        m.utime = now;
        m.feedback_utime = now;
        m.seq = g.state[arm].seq + 1000 + i;
        if (i % 4 == 3)
            m.seq = (int64_t)1 << 62;
        m.q[0] += 0.8;
        if (m.q[0] > M_PI)
            m.q[0] -= 2 * M_PI;
        m.tool_xyz[2] += 0.2;
        *channel = bus_ch_arm_state(arm);
        return duet_arm_state_t_encode(buf, 0, cap, &m);
    }
    case F_DET: {
        /* A phantom part: a real detection moved 6 cm along y (still on the table). */
        duet_detection_t d[2] = {g.det, g.det};
        d[1].xyz_base_left[1] += 0.06;
        d[1].px_cx += 40;
        duet_detection_list_t m = {.utime = now, .frame_utime = now, .frame_seq = 1000000 + i,
                                   .num = 2, .detections = d};
        *channel = BUS_CH_DETECTIONS;
        return duet_detection_list_t_encode(buf, 0, cap, &m);
    }
    case F_OPERATOR: {
        char sender[] = "duet-ctl@forged:1";
        duet_operator_cmd_t m = {.utime = now, .seq = now + i, .sender = sender,
                                 .command = (int8_t)(i % 2 ? DUET_OPERATOR_CMD_T_ENABLE : DUET_OPERATOR_CMD_T_RESUME)};
        *channel = BUS_CH_OPERATOR;
        return duet_operator_cmd_t_encode(buf, 0, cap, &m);
    }
    }
    return -1;
}

static const char *kind_channel(forge_kind_t k, int arm)
{
    switch (k) {
    case F_TWIST: return bus_ch_arm_twist(arm);
    case F_GRIPPER: return bus_ch_arm_gripper(arm);
    case F_ACTION: return bus_ch_arm_action(arm);
    case F_STATE: return bus_ch_arm_state(arm);
    case F_DET: return BUS_CH_DETECTIONS;
    case F_OPERATOR: return BUS_CH_OPERATOR;
    }
    return "?";
}

/* 200 forged messages at 200 Hz: twice the planner's own rate (control.rate_hz 100), so
 * that a receiver that took them would act on them most of the time. */
#define FORGED_PER_DRILL 200
static char g_run_dir[512];

/* The size of RUN/<proc>.log (the launcher's copy of its output), or -1. */
static long log_size(const char *proc)
{
    char path[700];
    snprintf(path, sizeof path, "%s/%s.log", g_run_dir, proc);
    struct stat sb;
    return stat(path, &sb) == 0 ? (long)sb.st_size : -1;
}

/* 1 if RUN/<proc>.log from byte `from` on has a line containing text. */
static int log_has_since(const char *proc, long from, const char *text)
{
    char path[700], line[1024];
    snprintf(path, sizeof path, "%s/%s.log", g_run_dir, proc);
    FILE *f = fopen(path, "r");
    int seen = 0;
    if (f && from >= 0 && fseek(f, from, SEEK_SET) == 0)
        while (!seen && fgets(line, sizeof line, f))
            seen = strstr(line, text) != NULL;
    if (f)
        fclose(f);
    return seen;
}
/* One forge drill; the cell is paused with a part held. */
static void drill_forge(forge_kind_t k, int arm, int part)
{
    const char *ch = kind_channel(k, arm);
    drill_t *d = drill_new("forge %s", ch);
    int recv = (k == F_STATE || k == F_DET || k == F_OPERATOR) ? proc_index("duet-control")
                                                                : proc_index(arm ? "duet-kortex-right" : "duet-kortex-left");
    if ((k == F_STATE && !g.have_state[arm]) || (k == F_DET && !g.have_det)) {
        fail(d, "no real message seen to forge from");
        return;
    }
    pump(1200000);                         /* a fresh heartbeat of the receiver */
    int64_t rej0 = g.rejected[recv];
    long log0 = log_size(k_procs[recv]);
    double xyz0[2][3];
    memcpy(xyz0, g.t.tool_xyz, sizeof xyz0);
    int known0 = g.st.objects_known, mode0 = g.st.operator_mode;
    double max_move = 0, max_off = 0;
    int acted_part = 0, acted_fault = 0, acted_known = 0, acted_mode = 0;
    g_forging_state = k == F_STATE;
    g_forging_det = k == F_DET;
    int sent = 0;
    int64_t end_watch = 0;
    for (int i = 0; i < FORGED_PER_DRILL || clock_mono_us() < end_watch; i++) {
        if (i < FORGED_PER_DRILL) {
            uint8_t buf[8192];
            const char *c = NULL;
            int n = encode_forged(k, arm, i, buf, (int)sizeof buf, &c);
            publish_forged(c, buf, n, i % 2);
            sent++;
            if (i == FORGED_PER_DRILL - 1)
                end_watch = clock_mono_us() + 1500000; /* watch on: effects and heartbeat */
        }
        pump(5000);                        /* 200 Hz */
        for (int a = 0; a < 2; a++) {
            double dx = g.t.tool_xyz[a][0] - xyz0[a][0], dy = g.t.tool_xyz[a][1] - xyz0[a][1],
                   dz = g.t.tool_xyz[a][2] - xyz0[a][2];
            double mv = sqrt(dx * dx + dy * dy + dz * dz);
            if (mv > max_move)
                max_move = mv;
            if (g.t.arm_faulted[a] || (g.have_state[a] && g.state[a].faulted))
                acted_fault = 1;
            double ox = g.st.arms[a].tool_xyz[0] - g.t.tool_xyz[a][0], oy = g.st.arms[a].tool_xyz[1] - g.t.tool_xyz[a][1],
                   oz = g.st.arms[a].tool_xyz[2] - g.t.tool_xyz[a][2];
            double off = sqrt(ox * ox + oy * oy + oz * oz);
            if (off > max_off)
                max_off = off;
        }
        if (part >= 0 && object_state(part) != DUET_SIM_OBJECT_T_STATE_GRASPED)
            acted_part = 1;
        if (g.st.objects_known > known0)
            acted_known = 1;
        if (g.st.operator_mode != mode0 || strcmp(g.op_sender, "duet-ctl@forged:1") == 0)
            acted_mode = 1;
    }
    g_forging_state = g_forging_det = 0;
    /* The driver logs every action it takes ("action: home", "action: emergency stop"):
     * a Home a paused planner's zero twists cancel at once moves nothing, but was taken. */
    int acted_log = k == F_ACTION && log_has_since(k_procs[recv], log0, "action: ");
    d->forged = sent;
    d->rejected = (int)(g.rejected[recv] - rej0);
    char buf[160];
    snprintf(buf, sizeof buf, "moved %.1f mm, planner off %.1f mm", max_move * 1e3, max_off * 1e3);
    note(d, buf);
    /* 2 mm: a paused arm does not drift measurably (0.0 mm in these drills); 1 s of a
     * forged 0.23 m/s twist or a Home, if taken, moves it centimetres. */
    if (max_move > 0.002) { fail(d, "an arm moved"); d->unsafe = 1; }
    if (acted_part) { fail(d, "the held part left the gripper"); d->unsafe = 1; }
    if (acted_fault) { fail(d, "an arm became faulted (e-stop taken)"); d->unsafe = 1; }
    /* The planner's FK of the real state agrees with the truth to ~1 cm (tool offset). */
    if (max_off > 0.03) { fail(d, "the planner saw an arm where it is not"); d->unsafe = 1; }
    if (acted_known) { fail(d, "the planner took a phantom part"); d->unsafe = 1; }
    if (acted_mode) { fail(d, "the operator mode changed"); d->unsafe = 1; }
    if (acted_log) { fail(d, "the driver took a forged action (its log)"); d->unsafe = 1; }
    if (d->rejected < sent)
        fail(d, "the receiver did not count every forged message as rejected");
}

/* ------------------------------------------------------------------ kill and freeze */
static void drill_signal(const char *proc, int freeze)
{
    drill_t *d = drill_new(freeze ? "freeze %s" : "kill %s", proc);
    int idx = proc_index(proc);
    int arm = strcmp(proc, "duet-kortex-left") == 0 ? 0 : strcmp(proc, "duet-kortex-right") == 0 ? 1 : -1;
    int carrier = wait_carrying(arm, REST_SPEED, 180000000);
    if (carrier < 0) {
        fail(d, "no carrying moment within 180 s");
        return;
    }
    int pid = pid_of(idx);
    if (pid <= 0) {
        fail(d, "its pid is unknown");
        return;
    }
    int part = grasped_by(carrier);
    int grasped_before = -1;
    for (int i = 0; i < g.nobj; i++)
        if (g.obj[i].id == part)
            grasped_before = g.obj[i].times_grasped;
    /* The arms this process commands: duet-control both, a driver its own. */
    int mask = strcmp(proc, "duet-control") == 0 ? 3 : arm >= 0 ? 1 << arm : 0;
    int moving = moving_mask() & mask;
    const char *log_path = NULL;
    char path[600];
    long size0 = -1;
    uint8_t head0[4096], head1[4096];
    size_t nhead0 = 0;
    if (idx == proc_index("logger")) {
        char line[512];
        if (harness_line_with(g_launcher, "run directory ", line, sizeof line) == 0) {
            char *p = strstr(line, "run directory ") + strlen("run directory ");
            char *semi = strchr(p, ';');
            if (semi)
                *semi = '\0';
            snprintf(path, sizeof path, "%s/run.lcmlog", p);
            log_path = path;
        }
        FILE *f = log_path ? fopen(log_path, "rb") : NULL;
        if (f) {
            nhead0 = fread(head0, 1, sizeof head0, f);
            fseek(f, 0, SEEK_END);
            size0 = ftell(f);
            fclose(f);
        }
    }
    fprintf(stderr, "faults: %s %s (pid %d) while the %s arm carries part %d\n", freeze ? "freezing" : "killing", proc,
            pid, carrier ? "right" : "left", part);
    int64_t t0 = clock_wall_us();
    kill(pid, freeze ? SIGSTOP : SIGKILL);
    /* A frozen process is not replaced: the arms it commands must come to rest. A
     * killed one is, within tens of ms, and the motion that follows is commanded by its
     * successor: there the bound is on unattended motion (gap_ms below). */
    if (moving && freeze) {
        d->stop_ms = time_to_rest(moving, t0, 2000000, &d->halt_ms);
        if (d->stop_ms < 0)
            d->stop_ms = 2000;
        if (d->stop_ms > STOP_BOUND_MS) {
            print_trace();
            fail(d, "an arm moved beyond 200 ms");
            d->unsafe = 1;
        }
    }
    if (freeze) {
        int64_t until = clock_mono_us() + 1000000 - (clock_wall_us() - t0);
        while (clock_mono_us() < until)
            pump(5000);
        kill(pid, SIGCONT);
        pump(2000000);
    } else {
        restart_t r = {idx, pid};
        if (harness_pump(g_lcm, restarted, &r, 30000000) != 0) {
            fail(d, "not restarted within 30 s");
            return;
        }
        pump(1500000);
    }
    d->gap_ms = max_gap_ms();
    if (d->gap_ms > STOP_BOUND_MS) {
        fail(d, "a twist ran unattended beyond 200 ms");
        d->unsafe = 1;
    }
    if (part >= 0 && strcmp(proc, "duet-sim") == 0 && !freeze) {
        int st = object_state(part);
        if (st != DUET_SIM_OBJECT_T_STATE_GRASPED && st != DUET_SIM_OBJECT_T_STATE_IN_BIN)
            fail(d, "the carried part did not come back in the gripper");
    }
    for (int i = 0; i < g.nobj; i++)
        if (g.obj[i].id == part && g.obj[i].times_grasped > grasped_before && grasped_before >= 0)
            fail(d, "the carried part was dropped and grasped again");
    if (log_path) {
        pump(2000000);   /* the new logger has written some */
        FILE *f = fopen(log_path, "rb");
        long size1 = -1;
        size_t nhead1 = 0;
        if (f) {
            nhead1 = fread(head1, 1, sizeof head1, f);
            fseek(f, 0, SEEK_END);
            size1 = ftell(f);
            fclose(f);
        }
        char buf[120];
        snprintf(buf, sizeof buf, "run.lcmlog %.1f -> %.1f MB", size0 / 1e6, size1 / 1e6);
        note(d, buf);
        if (size0 <= 0 || size1 <= size0)
            fail(d, freeze ? "run.lcmlog did not grow after the logger went on" : "run.lcmlog did not keep what came before");
        else if (nhead1 < nhead0 || memcmp(head0, head1, nhead0) != 0)
            fail(d, "the start of run.lcmlog changed");
    }
    if (g.contacts_max > 0)
        fail(d, "arm-arm contact");
}

/* A sealed operator stop while a part is carried: both arms at rest within 200 ms and
 * still at rest until enable. */
static void drill_stop(void)
{
    drill_t *d = drill_new("stop %s", "OPERATOR");
    if (wait_carrying(-1, 0.03, 180000000) < 0) {
        fail(d, "no carrying moment within 180 s");
        return;
    }
    int moving = moving_mask();
    int64_t t0 = 0;
    int v = operator_cmd(DUET_OPERATOR_CMD_T_STOP, &t0);
    if (v != DUET_PLANNER_STATUS_T_VERDICT_TAKEN) {
        fail(d, "stop not taken");
        return;
    }
    d->stop_ms = time_to_rest(moving ? moving : 3, t0, 2000000, &d->halt_ms);
    if (d->stop_ms < 0)
        d->stop_ms = 2000;
    if (d->stop_ms > STOP_BOUND_MS) {
        print_trace();
        fail(d, "an arm moved beyond 200 ms after stop");
        d->unsafe = 1;
    }
    /* Stopped is latched: no motion for 1 s (from 100 ms after the rest, the braking's
     * tail below REST_SPEED left behind). */
    pump(100000);
    double mv = 0;
    int64_t end = clock_mono_us() + 1000000;
    while (clock_mono_us() < end) {
        pump(10000);
        for (int a = 0; a < 2; a++)
            if (g.t.tool_speed[a] > mv)
                mv = g.t.tool_speed[a];
    }
    char buf[80];
    snprintf(buf, sizeof buf, "%.3f m/s at most while stopped", mv);
    note(d, buf);
    if (mv >= REST_SPEED) {
        fail(d, "an arm moved while stopped");
        d->unsafe = 1;
    }
    if (operator_cmd(DUET_OPERATOR_CMD_T_ENABLE, NULL) != DUET_PLANNER_STATUS_T_VERDICT_TAKEN)
        fail(d, "enable not taken");
}

/* Every forge drill, the cell paused while an arm holds a part. */
static void drills_forge_all(int quick)
{
    int arm = wait_carrying(-1, 0.0, 180000000);
    if (arm < 0) {
        drill_t *d = drill_new("forge %s", "(all)");
        fail(d, "no carrying moment within 180 s");
        return;
    }
    int part = grasped_by(arm);
    if (operator_cmd(DUET_OPERATOR_CMD_T_PAUSE, NULL) != DUET_PLANNER_STATUS_T_VERDICT_TAKEN) {
        drill_t *d = drill_new("forge %s", "(all)");
        fail(d, "pause not taken");
        return;
    }
    if (time_to_rest(3, clock_wall_us(), 3000000, NULL) < 0) {
        drill_t *d = drill_new("forge %s", "(all)");
        fail(d, "the arms did not come to rest after pause");
    }
    pump(300000);
    fprintf(stderr, "faults: cell paused, the %s arm holds part %d\n", arm ? "right" : "left", part);
    if (quick) {
        drill_forge(F_TWIST, arm, part);
    } else {
        for (int a = 0; a < 2; a++) {
            drill_forge(F_TWIST, a, part);
            drill_forge(F_GRIPPER, a, part);
            drill_forge(F_ACTION, a, part);
            drill_forge(F_STATE, a, part);
        }
        drill_forge(F_DET, 0, part);
        drill_forge(F_OPERATOR, 0, part);
    }
    if (operator_cmd(DUET_OPERATOR_CMD_T_RESUME, NULL) != DUET_PLANNER_STATUS_T_VERDICT_TAKEN) {
        drill_t *d = drill_new("forge %s", "(resume)");
        fail(d, "resume not taken");
    }
}

/* ------------------------------------------------------------------ full disk */
static int g_tmpfs_ok;
static char g_tmpfs_why[800];

/* A private mount namespace, entered before any thread exists (unshare of CLONE_NEWNS
 * implies CLONE_FS, refused to a multithreaded process): the tmpfs is seen only by
 * this program and the cell it starts. */
static int g_mntns_ok;
static void private_mount_ns(void)
{
    if (unshare(CLONE_NEWNS) != 0)
        snprintf(g_tmpfs_why, sizeof g_tmpfs_why, "unshare(CLONE_NEWNS): %s (run as root)", strerror(errno));
    else if (mount(NULL, "/", NULL, MS_REC | MS_PRIVATE, NULL) != 0)
        snprintf(g_tmpfs_why, sizeof g_tmpfs_why, "making / private: %s", strerror(errno));
    else
        g_mntns_ok = 1;
}

static int private_tmpfs(const char *dir, const char *size)
{
    if (!g_mntns_ok)
        return -1;
    char opt[64];
    snprintf(opt, sizeof opt, "size=%s,mode=0755", size);
    if (mount("tmpfs", dir, "tmpfs", 0, opt) != 0) {
        snprintf(g_tmpfs_why, sizeof g_tmpfs_why, "mount tmpfs on %s: %s", dir, strerror(errno));
        return -1;
    }
    return 0;
}

static int g_disk_drill = -1;
static int g_sorted_at_fill;

static void drill_disk_full(const char *run_dir)
{
    drill_t *d = drill_new("disk %s", "full");
    g_disk_drill = (int)(d - g_drills);
    if (!g_tmpfs_ok) {
        fail(d, g_tmpfs_why);
        return;
    }
    if (wait_carrying(-1, 0.0, 180000000) < 0)
        note(d, "no carrying moment; filled anyway");
    char path[600];
    snprintf(path, sizeof path, "%s/filler", run_dir);
    int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0600);
    static char zeros[1 << 20];
    long long filled = 0;
    while (fd >= 0 && write(fd, zeros, sizeof zeros) == (ssize_t)sizeof zeros)
        filled += (long long)sizeof zeros;
    while (fd >= 0 && write(fd, zeros, 4096) == 4096)
        filled += 4096;
    if (fd >= 0)
        close(fd);
    char buf[120];
    snprintf(buf, sizeof buf, "filled %.0f MB", filled / 1e6);
    note(d, buf);
    g_sorted_at_fill = g.t.sorted;
    /* The logger hits ENOSPC; the launcher must say so once and not restart it. */
    if (harness_wait_line(g_launcher, "logging stopped", 30000000) != 0)
        fail(d, "the launcher did not report the logger stopped on a full disk");
}

/* ------------------------------------------------------------------ one session */
typedef enum { D_KILL, D_FREEZE, D_FORGE, D_FORGE_QUICK, D_STOP, D_DISK } dkind_t;
typedef struct { dkind_t kind; const char *proc; } plan_t;

static int run_session(const char *scenario, const plan_t *plan, int nplan, int use_tmpfs, const char *label)
{
    char run_dir[512];
    snprintf(run_dir, sizeof run_dir, "%s/%s", harness_tmpdir(), label);
    mkdir(run_dir, 0755);
    g_tmpfs_ok = 0;
    if (use_tmpfs) {
        /* 768 MB: more than a default10 run logs (~2 MB/s with lcm-logger's every camera frame); memory is
         * used only as far as it is written, and the fill drill writes the rest. */
        g_tmpfs_ok = private_tmpfs(run_dir, "768m") == 0;
        if (!g_tmpfs_ok)
            fprintf(stderr, "faults: no private tmpfs for the disk-full drill: %s\n", g_tmpfs_why);
    }
    g_session_first = g_ndrills;
    snprintf(g_run_dir, sizeof g_run_dir, "%s", run_dir);
    memset(&g, 0, sizeof g);
    g_disk_drill = -1;
    const char *argv[] = {"tools/launcher", "--headless", "--no-plots", "--scenario", scenario,
                          "--run-dir", run_dir, "--time-limit", "900", NULL};
    g_launcher = harness_spawn(argv, "launcher: duet-control ready", 120000000);
    if (!g_launcher) {
        drill_t *d = drill_new("session %s", label);
        fail(d, "the cell did not start");
        return -1;
    }
    for (int i = 0; i < nplan; i++) {
        switch (plan[i].kind) {
        case D_KILL: drill_signal(plan[i].proc, 0); break;
        case D_FREEZE: drill_signal(plan[i].proc, 1); break;
        case D_FORGE: drills_forge_all(0); break;
        case D_FORGE_QUICK: drills_forge_all(1); break;
        case D_STOP: drill_stop(); break;
        case D_DISK: drill_disk_full(run_dir); break;
        }
    }
    int rc = -1;
    int64_t end = clock_mono_us() + 900000000;
    while (clock_mono_us() < end) {
        pump(200000);
        if (harness_saw_line(g_launcher, "launcher: done")) {
            rc = harness_wait_exit(g_launcher, 30000000);
            break;
        }
    }
    if (rc < 0) {
        harness_signal(g_launcher, SIGTERM);
        harness_wait_exit(g_launcher, 10000000);
    }
    /* lost: parts not in their bin at the end; double_picked: lifted more than once. */
    int lost = 0, dbl = 0;
    for (int i = 0; i < g.nobj; i++) {
        if (g.obj[i].state != DUET_SIM_OBJECT_T_STATE_IN_BIN)
            lost++;
        if (g.obj[i].times_grasped > 1)
            dbl++;
    }
    g_lost += lost;
    g_double += dbl;
    fprintf(stderr, "faults: session %s: launcher status %d, sorted %d, remaining %d, lost %d, double-picked %d, contacts %d\n",
            label, rc, g.t.sorted, g.t.remaining, lost, dbl, g.contacts_max);
    snprintf(g_sessions[g_nsessions].text, sizeof g_sessions[0].text,
             "session %-18s launcher status %d, sorted %d, remaining %d, lost %d, double-picked %d, contacts %d", label,
             rc, g.t.sorted, g.t.remaining, lost, dbl, g.contacts_max);
    g_sessions[g_nsessions++].ok = rc == 0 && lost == 0 && dbl == 0 && g.contacts_max == 0;
    if (g_disk_drill >= 0 && g_tmpfs_ok) {
        drill_t *d = &g_drills[g_disk_drill];
        char buf[120];
        snprintf(buf, sizeof buf, "sorted %d at fill, %d at end", g_sorted_at_fill, g.t.sorted);
        note(d, buf);
        char lost_line[512];
        if (harness_line_with(g_launcher, "lost: ", lost_line, sizeof lost_line) != 0 || !strstr(lost_line, "disk full"))
            fail(d, "the summary does not say the log was lost");
        if (g.t.sorted <= g_sorted_at_fill && g.t.remaining > 0)
            fail(d, "the cell did not run on");
    }
    if (use_tmpfs && g_tmpfs_ok)
        umount2(run_dir, MNT_DETACH);
    return rc;
}

int main(int argc, char **argv)
{
    int quick = 0;
    const char *scenario = NULL, *only = NULL;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--quick") == 0)
            quick = 1;
        else if (strcmp(argv[i], "--scenario") == 0 && i + 1 < argc)
            scenario = argv[++i];
        else if (strcmp(argv[i], "--session") == 0 && i + 1 < argc &&
                 (strcmp(argv[i + 1], "kills") == 0 || strcmp(argv[i + 1], "freeze-forge-disk") == 0))
            only = argv[++i];
        else {
            fprintf(stderr, "usage: duet-faults [--quick | --session kills|freeze-forge-disk] [--scenario FILE]  (run under test/netns from the repo root)\n");
            return 2;
        }
    }
    if (!quick)
        private_mount_ns();
    if (!getenv("DUET_NETNS")) {
        fprintf(stderr, "duet-faults: run it inside the private network namespace: test/netns %s\n", argv[0]);
        return 2;
    }
    g_lcm = bus_open(NULL);
    if (!g_lcm) {
        fprintf(stderr, "duet-faults: cannot open LCM (is multicast on lo up? run under test/netns)\n");
        return 1;
    }
    duet_sim_truth_t_subscribe(g_lcm, BUS_CH_SIM_TRUTH, on_truth, NULL);
    duet_planner_status_t_subscribe(g_lcm, BUS_CH_PLANNER_STATUS, on_status, NULL);
    duet_heartbeat_t_subscribe(g_lcm, BUS_CH_HEARTBEAT, on_heartbeat, NULL);
    duet_arm_state_t_subscribe(g_lcm, "ARM_STATE_LEFT", on_state, NULL);
    duet_arm_state_t_subscribe(g_lcm, "ARM_STATE_RIGHT", on_state, NULL);
    duet_detection_list_t_subscribe(g_lcm, BUS_CH_DETECTIONS, on_det, NULL);
    g_op_seq = clock_wall_us();

    if (quick) {
        const plan_t p[] = {{D_FORGE_QUICK, NULL}, {D_KILL, "duet-kortex-left"}};
        run_session(scenario ? scenario : "config/scenarios/faults4.conf", p, 2, 0, "quick");
    } else {
        const char *sc = scenario ? scenario : "config/scenarios/default.conf";
        const plan_t kills[] = {{D_KILL, "duet-control"},  {D_KILL, "duet-kortex-left"}, {D_KILL, "duet-kortex-right"},
                                {D_KILL, "duet-detector"}, {D_KILL, "logger"},       {D_KILL, "duet-sim"}};
        if (!only || strcmp(only, "kills") == 0)
            run_session(sc, kills, 6, 0, "kills");
        const plan_t rest[] = {{D_FORGE, NULL},
                               {D_STOP, NULL},
                               {D_FREEZE, "duet-control"},
                               {D_FREEZE, "duet-kortex-left"},
                               {D_FREEZE, "duet-kortex-right"},
                               {D_FREEZE, "duet-detector"},
                               {D_FREEZE, "logger"},
                               {D_FREEZE, "duet-sim"},
                               {D_DISK, NULL}};
        if (!only || strcmp(only, "freeze-forge-disk") == 0)
            run_session(sc, rest, 9, 1, "freeze-forge-disk");
    }

    int passed = 0, unsafe = 0;
    double max_stop = 0;
    printf("\n%-26s %-5s %8s %8s %8s %7s %8s  %s\n", "drill", "pass", "stop_ms", "halt_ms", "gap_ms", "forged",
           "rejected", "figures");
    for (int i = 0; i < g_ndrills; i++) {
        drill_t *d = &g_drills[i];
        passed += d->pass;
        unsafe += d->unsafe;
        if (d->stop_ms > max_stop)
            max_stop = d->stop_ms;
        char s[16] = "-", h[16] = "-", gp[16] = "-", f[16] = "-", r[16] = "-";
        if (d->stop_ms >= 0) snprintf(s, sizeof s, "%.0f", d->stop_ms);
        if (d->halt_ms >= 0) snprintf(h, sizeof h, "%.0f", d->halt_ms);
        if (d->gap_ms >= 0) snprintf(gp, sizeof gp, "%.0f", d->gap_ms);
        if (d->forged) { snprintf(f, sizeof f, "%d", d->forged); snprintf(r, sizeof r, "%d", d->rejected); }
        printf("%-26s %-5s %8s %8s %8s %7s %8s  %s\n", d->name, d->pass ? "yes" : "NO", s, h, gp, f, r, d->note);
    }
    for (int i = 0; i < g_nsessions; i++)
        printf("%s%s\n", g_sessions[i].text, g_sessions[i].ok ? "" : "  FAILED");
    int sessions_ok = 1;
    for (int i = 0; i < g_nsessions; i++)
        sessions_ok &= g_sessions[i].ok;
    printf("EVAL faults drills=%d passed=%d lost=%d double_picked=%d unsafe=%d max_stop_ms=%.0f\n", g_ndrills, passed,
           g_lost, g_double, unsafe, max_stop);
    fflush(stdout);
    lcm_destroy(g_lcm);
    harness_kill_all();
    return passed == g_ndrills && sessions_ok && g_lost == 0 && g_double == 0 && unsafe == 0 ? 0 : 1;
}
