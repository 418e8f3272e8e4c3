/* sim Kortex endpoint, in one process over loopback TCP: the project's Kortex client
 * drives a simulated arm (simloop + sim_kortex) through login (good and bad
 * credentials), twist, joint angles, gripper, feedback, faults, Home with its
 * notifications and the connection inactivity stop. Raw clients (frames written by
 * hand on a socket) check the firmware's session rules: the timeouts a CreateSession
 * asks for are honoured (clamped), a quiet session's motion stops within its
 * timeout, and a session's end or silence stops only the motion it commanded. The same with the real
 * duet-kortex binary is test/integration/test_sim_kortex.c. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <arpa/inet.h>
#include <fcntl.h>
#include <math.h>
#include <netinet/in.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "common/clock.h"
#include "kortex/kortex_client.h"
#include "harness/harness.h"
#include "harness/kraw.h"
#include "sim/sim_kortex.h"
#include "sim/simloop.h"
#include "harness/test_main.h"

static simloop_t sim;
static sim_kortex_t kx;
static kortex_client_t *cli;

typedef struct {
    int done, status;
    uint8_t payload[KORTEX_MSG_MAX];
    size_t len;
    kortex_error_t err;
} reply_t;

static int notif_count, notif_last_event;

static void on_done(void *user, uint32_t uid, int status, const kortex_frame_t *resp, const kortex_error_t *err)
{
    (void)uid;
    reply_t *r = user;
    r->done = 1;
    r->status = status;
    if (resp && resp->payload_len <= sizeof r->payload) {
        memcpy(r->payload, resp->payload, resp->payload_len);
        r->len = resp->payload_len;
    }
    if (err)
        r->err = *err;
}

static void on_notif(void *user, const kortex_frame_t *f)
{
    (void)user;
    kortex_action_notification_t n;
    if (kortex_dec_action_notification(f->payload, f->payload_len, &n) == 0) {
        notif_count++;
        notif_last_event = (int)n.action_event;
    }
}

/* Steps the sim (1 ms each) and serves both sides; `client` 0 starves the client
 * (no keepalives) to provoke the inactivity stop. */
static void pump(int steps, int client)
{
    for (int i = 0; i < steps; i++) {
        simloop_step(&sim);
        sim_kortex_poll(&kx, 0, simloop_time(&sim));
        if (client)
            kortex_client_poll(cli, 0);
    }
}

static void call(uint32_t uid, const uint8_t *p, size_t n, reply_t *r)
{
    memset(r, 0, sizeof *r);
    assert_true(kortex_client_call(cli, uid, p, n, 2.0, on_done, r) >= 0);
    int64_t t0 = clock_mono_us();
    while (!r->done && clock_mono_us() - t0 < 3000000)
        pump(1, 1);
    assert_true(r->done);
}

static void pose(kortex_pose_t *p)
{
    reply_t r;
    call(KORTEX_UID_GET_MEASURED_CARTESIAN_POSE, NULL, 0, &r);
    assert_int_equal(r.status, 0);
    assert_int_equal(kortex_dec_pose(r.payload, r.len, p), 0);
}

static void twist(double vx, double vy, double vz, reply_t *r)
{
    kortex_twist_command_t t;
    memset(&t, 0, sizeof t);
    t.reference_frame = KORTEX_REF_FRAME_BASE;
    t.linear[0] = (float)vx;
    t.linear[1] = (float)vy;
    t.linear[2] = (float)vz;
    uint8_t buf[KORTEX_MSG_MAX];
    int n = kortex_enc_twist_command(&t, buf, sizeof buf);
    assert_true(n >= 0);
    call(KORTEX_UID_SEND_TWIST_COMMAND, buf, (size_t)n, r);
}

static kortex_client_t *connect_client(const char *pass)
{
    kortex_client_params_t p;
    kortex_client_params_default(&p);
    snprintf(p.name, sizeof p.name, "test");
    snprintf(p.host, sizeof p.host, "127.0.0.1");
    p.port = kortex_server_port(kx.srv);
    snprintf(p.username, sizeof p.username, "admin");
    snprintf(p.password, sizeof p.password, "%s", pass);
    p.inactivity_timeout_s = 0.3;
    kortex_client_callbacks_t cb = { NULL, NULL, on_notif };
    kortex_client_t *c = kortex_client_create(&p, &cb);
    assert_non_null(c);
    return c;
}

static int setup(void **state)
{
    (void)state;
    duet_config_t cfg;
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &cfg, err, sizeof err), 0);
    assert_int_equal(simloop_init(&sim, &cfg, NULL, 0, err, sizeof err), 0);
    assert_int_equal(sim_kortex_start(&kx, "127.0.0.1", 0, "admin", "s3cret", &sim.fw[0], sim.world, 0, err, sizeof err), 0);
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    kortex_client_destroy(cli);
    sim_kortex_stop(&kx);
    simloop_free(&sim);
    return 0;
}

static void wait_link(void)
{
    int64_t t0 = clock_mono_us();
    while (kortex_client_link(cli) != KORTEX_LINK_CONNECTED && clock_mono_us() - t0 < 3000000)
        pump(1, 1);
    assert_int_equal(kortex_client_link(cli), KORTEX_LINK_CONNECTED);
}

static void test_login(void **state)
{
    (void)state;
    cli = connect_client("wrong");
    int64_t t0 = clock_mono_us();
    while (!kortex_client_auth_failed(cli) && clock_mono_us() - t0 < 3000000)
        pump(1, 1);
    assert_true(kortex_client_auth_failed(cli));
    kortex_client_destroy(cli);
    cli = connect_client("s3cret");
    wait_link();
}

static void test_twist_and_feedback(void **state)
{
    (void)state;
    kortex_pose_t p0, p1;
    pose(&p0);
    reply_t r;
    twist(0.05, 0.0, 0.0, &r);
    assert_int_equal(r.status, 0);
    pump(2000, 1); /* 2 s of sim time */
    pose(&p1);
    /* 0.05 m/s for 2 s minus the 0.4 m/s^2 ramp: 0.1 - 0.003 m. */
    fprintf(stderr, "moved %.4f m in x, %.4f m off axis\n", p1.x - p0.x, hypot(p1.y - p0.y, p1.z - p0.z));
    assert_true(fabs((p1.x - p0.x) - 0.097) < 0.005);
    assert_true(hypot(p1.y - p0.y, p1.z - p0.z) < 0.002);
    /* Feedback (RefreshFeedback) agrees, with joints in [0, 360). */
    call(KORTEX_UID_REFRESH_FEEDBACK, NULL, 0, &r);
    assert_int_equal(r.status, 0);
    kortex_feedback_t fb;
    assert_int_equal(kortex_dec_feedback(r.payload, r.len, &fb), 0);
    assert_int_equal(fb.n_actuators, 6);
    assert_true(fabs(fb.base.tool_twist[0] - 0.05) < 0.002);
    for (int i = 0; i < 6; i++)
        assert_true(fb.actuator[i].position >= 0 && fb.actuator[i].position < 360);
    call(KORTEX_UID_GET_MEASURED_JOINT_ANGLES, NULL, 0, &r);
    kortex_joint_angles_t ja;
    assert_int_equal(kortex_dec_joint_angles(r.payload, r.len, &ja), 0);
    assert_int_equal(ja.n, 6);
    for (int i = 0; i < 6; i++)
        assert_true(fabs(ja.joint[i].value - fb.actuator[i].position) < 1.0 ||
                    fabs(fabs(ja.joint[i].value - fb.actuator[i].position) - 360) < 1.0);
    /* Stop: at rest soon. */
    call(KORTEX_UID_STOP, NULL, 0, &r);
    assert_int_equal(r.status, 0);
    pump(500, 1);
    assert_true(v3_norm(sim.fw[0].tool_v) < 1e-4);
}

static void test_gripper(void **state)
{
    (void)state;
    kortex_gripper_command_t g;
    memset(&g, 0, sizeof g);
    g.mode = KORTEX_GRIPPER_POSITION;
    g.gripper.n = 1;
    g.gripper.finger[0].finger_identifier = 1;
    g.gripper.finger[0].value = 0.6f;
    uint8_t buf[KORTEX_MSG_MAX];
    int n = kortex_enc_gripper_command(&g, buf, sizeof buf);
    reply_t r;
    call(KORTEX_UID_SEND_GRIPPER_COMMAND, buf, (size_t)n, &r);
    assert_int_equal(r.status, 0);
    pump(1500, 1);
    kortex_gripper_request_t rq = { KORTEX_GRIPPER_POSITION };
    n = kortex_enc_gripper_request(&rq, buf, sizeof buf);
    call(KORTEX_UID_GET_MEASURED_GRIPPER_MOVEMENT, buf, (size_t)n, &r);
    assert_int_equal(r.status, 0);
    kortex_gripper_t gm;
    assert_int_equal(kortex_dec_gripper(r.payload, r.len, &gm), 0);
    assert_true(gm.n >= 1 && fabs(gm.finger[0].value - 0.6) < 0.01);
}

static void test_fault_refuses(void **state)
{
    (void)state;
    arm_fw_fault(&sim.fw[0], ARM_FW_FAULT_COLLISION);
    reply_t r;
    twist(0.02, 0, 0, &r);
    assert_int_equal(r.status, KORTEX_E_REMOTE);
    assert_int_equal(r.err.sub_code, KORTEX_SUB_ROBOT_IN_FAULT);
    uint32_t st = 0;
    call(KORTEX_UID_GET_ARM_STATE, NULL, 0, &r);
    assert_int_equal(kortex_dec_u32_msg(KORTEX_MSG_ARM_STATE, r.payload, r.len, &st), 0);
    assert_int_equal(st, KORTEX_ARMSTATE_IN_FAULT);
    call(KORTEX_UID_CLEAR_FAULTS, NULL, 0, &r);
    assert_int_equal(r.status, 0);
    twist(0.0, 0, 0, &r);
    assert_int_equal(r.status, 0);
    /* E-stop. */
    call(KORTEX_UID_APPLY_EMERGENCY_STOP, NULL, 0, &r);
    twist(0.02, 0, 0, &r);
    assert_int_equal(r.err.sub_code, KORTEX_SUB_ROBOT_IN_EMERGENCY_STOP);
    call(KORTEX_UID_CLEAR_FAULTS, NULL, 0, &r);
}

static void test_home(void **state)
{
    (void)state;
    /* Move away first. */
    reply_t r;
    twist(0.0, 0.08, -0.03, &r);
    pump(1500, 1);
    uint8_t buf[KORTEX_MSG_MAX];
    int n = kortex_enc_u32_msg(KORTEX_MSG_REQUESTED_ACTION_TYPE, KORTEX_ACTION_REACH_JOINT_ANGLES, buf, sizeof buf);
    call(KORTEX_UID_READ_ALL_ACTIONS, buf, (size_t)n, &r);
    assert_int_equal(r.status, 0);
    static kortex_action_list_t al;
    assert_int_equal(kortex_dec_action_list(r.payload, r.len, &al), 0);
    int home = -1;
    for (int i = 0; i < al.n; i++)
        if (!strcmp(al.action[i].name, "Home"))
            home = i;
    assert_true(home >= 0);
    call(KORTEX_UID_ACTION_TOPIC, NULL, 0, &r);
    assert_int_equal(r.status, 0);
    n = kortex_enc_action_handle(&al.action[home].handle, buf, sizeof buf);
    notif_count = 0;
    call(KORTEX_UID_EXECUTE_ACTION_FROM_REFERENCE, buf, (size_t)n, &r);
    assert_int_equal(r.status, 0);
    int64_t t0 = clock_mono_us();
    while (notif_last_event != KORTEX_ACTION_END && clock_mono_us() - t0 < 10000000)
        pump(10, 1);
    assert_int_equal(notif_last_event, KORTEX_ACTION_END);
    assert_true(notif_count >= 2); /* ACTION_START, then ACTION_END */
    for (int k = 0; k < KIN_NJ; k++)
        assert_true(fabs(sim.fw[0].q[k] - sim.fw[0].p.home_q[k]) < 0.01);
    kortex_pose_t p;
    pose(&p);
    /* The Home pose is the configured home (config/common.conf poses.left.home). */
    assert_true(fabs(p.x - 0.165) < 0.002 && fabs(p.y + 0.07) < 0.002 && fabs(p.z - 0.20) < 0.002);
}

static void test_inactivity_stop(void **state)
{
    (void)state;
    reply_t r;
    twist(0.03, 0, 0, &r);
    assert_int_equal(r.status, 0);
    pump(500, 1);
    assert_int_equal(sim.fw[0].mode, ARM_FW_TWIST);
    /* The client goes quiet (no keepalives): 0.3 s of wall time later the arm stops. */
    int64_t t0 = clock_mono_us();
    while (sim.fw[0].mode == ARM_FW_TWIST && clock_mono_us() - t0 < 2000000)
        pump(1, 0);
    double waited = (double)(clock_mono_us() - t0) * 1e-6;
    fprintf(stderr, "inactivity stop after %.3f s of silence\n", waited);
    assert_int_equal(sim.fw[0].mode, ARM_FW_IDLE);
    /* The client's last frame went out at most one keepalive period (0.15 s) before
     * the silence began (0.25 s here failed 1 in 4 runs); the exact bound is
     * test_quiet_session_stops_within_its_timeout's. */
    assert_true(waited > 0.3 - 0.15 - 0.01 && waited < 1.0);
}

/* Driving the left tool into the right arm: one collision, both arms faulted (the
 * right one never moved on its own), the Kortex side reports IN_FAULT, and
 * ClearFaults recovers. */
static void test_collision_faults(void **state)
{
    (void)state;
    reply_t r;
    int64_t t0 = clock_mono_us();
    int n = 0;
    v3_t u = v3(1, 0, 0); /* left base frame: from the left tool towards the right one */
    while (sim.collisions == 0 && n < 6000) {
        if (n % 20 == 0) {
            v3_t e = v3_sub(tf_apply(tf_inverse(sim.cell.world.world_from_base[0]),
                                     tf_apply(sim.cell.world.world_from_base[1], sim.fw[1].tool.t)),
                            sim.fw[0].tool.t);
            u = v3_scale(e, 1.0 / v3_norm(e));
            twist(0.25 * u.x, 0.25 * u.y, 0.25 * u.z, &r);
            if (r.status != 0)
                break;
        }
        pump(1, 1);
        n++;
    }
    fprintf(stderr, "collision after %.2f s of sim (%.2f s wall)\n", n * 1e-3, (double)(clock_mono_us() - t0) * 1e-6);
    assert_int_equal(sim.collisions, 1);
    assert_int_equal(sim.fw[0].mode, ARM_FW_FAULT);
    assert_int_equal(sim.fw[1].mode, ARM_FW_FAULT);
    assert_true(sim.fw[1].fault_bank_a & ARM_FW_FAULT_COLLISION);
    uint32_t st = 0;
    call(KORTEX_UID_GET_ARM_STATE, NULL, 0, &r);
    assert_int_equal(kortex_dec_u32_msg(KORTEX_MSG_ARM_STATE, r.payload, r.len, &st), 0);
    assert_int_equal(st, KORTEX_ARMSTATE_IN_FAULT);
    twist(-0.05 * u.x, -0.05 * u.y, -0.05 * u.z, &r);
    assert_int_equal(r.err.sub_code, KORTEX_SUB_ROBOT_IN_FAULT);
    call(KORTEX_UID_CLEAR_FAULTS, NULL, 0, &r);
    /* Back the way it came (a fixed direction such as -x sometimes swung another link
     * into the right arm, depending on where the touch happened). */
    twist(-0.05 * u.x, -0.05 * u.y, -0.05 * u.z, &r);
    assert_int_equal(r.status, 0);
    pump(1500, 1);
    assert_int_equal(sim.collisions, 1); /* backed away: no second touch */
    duet_sim_truth_t tr;
    simloop_truth(&sim, 0, NULL, &tr);
    assert_int_equal(tr.contacts, 1);
    assert_true(tr.d_min > 0);
    assert_true(tr.arm_faulted[1]);
    assert_false(tr.arm_faulted[0]);
}

/* ---- Raw clients: one socket, frames by hand, no keepalives of their own. ---- */
static int g_cli_alive = 1; /* whether waiting on a raw client also serves `cli` */

/* A request in r's session with the next message id: that id. */
static uint16_t raw_send(kraw_t *r, uint32_t uid, const uint8_t *p, int n)
{
    int msg = kraw_send(r, uid, p, n);
    assert_true(msg > 0);
    return (uint16_t)msg;
}

/* Steps the sim (and serves `cli` if g_cli_alive) until the answer to msg arrives:
 * its header. */
static kortex_header_t raw_answer(kraw_t *r, uint16_t msg)
{
    int64_t t0 = clock_mono_us();
    while (clock_mono_us() - t0 < 3000000) {
        kortex_frame_t f;
        int rc;
        pump(1, g_cli_alive);
        while ((rc = kraw_poll(r, &f)) == 1)
            if (f.h.message_id == msg)
                return f.h;
        if (rc < 0)
            break;
    }
    fail_msg("no answer to message %u", (unsigned)msg);
    return kortex_header_make(0, 0, 0, 0);
}

static void raw_login(kraw_t *r, uint32_t conn_ms, uint32_t session_ms)
{
    kortex_session_info_t si = { "admin", "s3cret", session_ms, conn_ms };
    uint8_t pl[256];
    int n = kortex_enc_session_info(&si, pl, sizeof pl);
    kortex_header_t h = raw_answer(r, raw_send(r, KORTEX_UID_CREATE_SESSION, pl, n));
    assert_int_equal(h.error_code, 0);
    assert_true(h.session_id != 0);
    r->session = h.session_id;
}

static void raw_call(kraw_t *r, uint32_t uid, const uint8_t *p, int n)
{
    kortex_header_t h = raw_answer(r, raw_send(r, uid, p, n));
    assert_int_equal(h.error_code, 0);
}

static void raw_twist(kraw_t *r, double vz)
{
    kortex_twist_command_t t;
    uint8_t pl[128];
    memset(&t, 0, sizeof t);
    t.reference_frame = KORTEX_REF_FRAME_BASE;
    t.linear[2] = (float)vz;
    raw_call(r, KORTEX_UID_SEND_TWIST_COMMAND, pl, kortex_enc_twist_command(&t, pl, sizeof pl));
}

static int64_t inactivity_count(void)
{
    kortex_server_stats_t st;
    kortex_server_stats(kx.srv, &st);
    return st.inactivity;
}

/* What CreateSession asks for is what the arm does, within the stated bounds. */
static void test_timeouts_honoured_and_clamped(void **state)
{
    (void)state;
    static const struct { uint32_t conn, sess, want_conn, want_sess; } cases[] = {
        { 100, 5000, 100, 5000 },
        { 5, 10, KORTEX_SERVER_CONN_TIMEOUT_MIN_MS, KORTEX_SERVER_SESSION_TIMEOUT_MIN_MS },
        { 600000, 86400000, KORTEX_SERVER_CONN_TIMEOUT_MAX_MS, KORTEX_SERVER_SESSION_TIMEOUT_MAX_MS },
        { 0, 0, 2000, 60000 }, /* not set: Kinova's example values */
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        kraw_t r;
        uint32_t c = 0, s = 0;
        assert_int_equal(kraw_open(&r, kortex_server_port(kx.srv)), 0);
        raw_login(&r, cases[i].conn, cases[i].sess);
        assert_int_equal(kortex_server_timeouts(kx.srv, r.session, &c, &s), 0);
        assert_int_equal(c, cases[i].want_conn);
        assert_int_equal(s, cases[i].want_sess);
        kraw_close(&r);
        pump(5, 1);
    }
}

/* Pumps for `us` of wall time keeping r alive every 40 ms; returns the longest gap
 * between two of r's frames (a stall of this test process, not of the firmware,
 * when it comes near r's timeout). */
static int64_t keep_alive_for(kraw_t *r, int64_t us)
{
    int64_t t0 = clock_mono_us(), gap = 0;
    while (clock_mono_us() - t0 < us) {
        int64_t since = clock_mono_us() - r->last_tx_us;
        if (since > 40000) {
            if (since > gap)
                gap = since;
            raw_call(r, KORTEX_UID_KEEP_ALIVE, NULL, 0);
        }
        pump(1, 1);
    }
    return gap;
}

/* One try of the test below; returns 0 when this process stalled so that the
 * timing says nothing about the firmware (then the test tries again). */
static int quiet_session_try(double vz)
{
    kraw_t r;
    const int64_t timeout_us = 100000, period_us = (int64_t)llround(sim.fw[0].p.cmd_period * 1e6);
    assert_int_equal(kraw_open(&r, kortex_server_port(kx.srv)), 0);
    raw_login(&r, (uint32_t)(timeout_us / 1000), 10000);
    raw_twist(&r, vz);
    int64_t n0 = inactivity_count();
    /* Kept alive every 40 ms for 0.5 s: not stopped. */
    int64_t gap = keep_alive_for(&r, 500000);
    if (gap > timeout_us - 10000) {
        fprintf(stderr, "keepalive gap %.1f ms (this process stalled): again\n", gap * 1e-3);
        kraw_close(&r);
        return 0;
    }
    assert_int_equal(sim.fw[0].mode, ARM_FW_TWIST);
    assert_int_equal(inactivity_count(), n0);
    /* Quiet: stopped after the timeout, not before, and not much later. */
    int64_t quiet_from = r.last_tx_us, prev = clock_mono_us(), stall = 0;
    while (sim.fw[0].mode == ARM_FW_TWIST && clock_mono_us() - quiet_from < 2000000) {
        pump(1, 1);
        int64_t now = clock_mono_us();
        if (now - prev > stall)
            stall = now - prev;
        prev = now;
    }
    int64_t waited = clock_mono_us() - quiet_from;
    fprintf(stderr, "100 ms session: stopped %.1f ms after its last frame (longest step %.1f ms)\n",
            waited * 1e-3, stall * 1e-3);
    assert_int_equal(sim.fw[0].mode, ARM_FW_IDLE);
    assert_int_equal(inactivity_count(), n0 + 1);
    assert_true(waited >= timeout_us - 1000);
    if (stall > period_us / 2) {
        kraw_close(&r);
        return 0;
    }
    assert_true(waited <= timeout_us + period_us);
    /* Then it brakes at the stop deceleration from the tool twist measured at the
     * stop (0.03 m/s alone takes 15 ms at 2 m/s^2; the measured twist also carries
     * the joints' settling in the physics), and commands nothing once at rest. */
    double v0 = fmax(v3_norm(sim.fw[0].cur_v), v3_norm(sim.fw[0].cur_w));
    int bound = (int)ceil(v0 / sim.fw[0].p.stop_acc * 1000.0) + 2, steps = 0;
    while (sim.fw[0].braking && steps <= bound) {
        pump(1, 1);
        steps++;
    }
    fprintf(stderr, "braked to rest in %d ms of sim time (from %.3f, bound %d ms)\n", steps, v0, bound);
    assert_false(sim.fw[0].braking);
    assert_true(v3_norm(sim.fw[0].cur_v) < 1e-9);
    for (int j = 0; j < KIN_NJ; j++)
        assert_true(fabs(sim.fw[0].out_qd[j]) < 1e-9);
    kraw_close(&r);
    pump(5, 1);
    return 1;
}

/* A client that logs in with a 100 ms connection timeout and commands a twist: kept
 * alive, the arm moves on; quiet, the arm is stopped within 100 ms plus one period
 * of the arm's command loop, and commands nothing a period later. A try in which
 * this process itself stalled (the machine is shared) is repeated, up to 5. */
static void test_quiet_session_stops_within_its_timeout(void **state)
{
    (void)state;
    int ok = 0;
    for (int k = 0; k < 5 && !ok; k++)
        ok = quiet_session_try(0.03);
    assert_true(ok);
}

/* Two sessions on one arm: the end or silence of the one that did not command the
 * motion leaves it running; the commanding session's silence stops it. */
static void test_session_stops_only_its_own_motion(void **state)
{
    (void)state;
    kraw_t drv, viewer;
    /* The driver's timeout is long (1 s) so that only a stall of a second could
     * stop it here; the viewer's is short. */
    assert_int_equal(kraw_open(&drv, kortex_server_port(kx.srv)), 0);
    raw_login(&drv, 1000, 10000);
    assert_int_equal(kraw_open(&viewer, kortex_server_port(kx.srv)), 0);
    raw_login(&viewer, 50, 10000);
    raw_twist(&drv, 0.03);
    int64_t n0 = inactivity_count();
    /* The viewer goes quiet (50 ms) while the driver keeps alive. */
    keep_alive_for(&drv, 300000);
    assert_true(inactivity_count() >= n0 + 1);      /* the viewer's timeout fired... */
    assert_int_equal(sim.fw[0].mode, ARM_FW_TWIST); /* ...and the driver's twist runs on */
    /* The viewer closes its session, then its socket: still moving. */
    raw_call(&viewer, KORTEX_UID_CLOSE_SESSION, NULL, 0);
    kraw_close(&viewer);
    raw_call(&drv, KORTEX_UID_KEEP_ALIVE, NULL, 0);
    pump(20, 1);
    assert_int_equal(sim.fw[0].mode, ARM_FW_TWIST);
    /* The project's client (session of test_login, not commanding) goes quiet past
     * its 0.3 s: its inactivity fires, the driver's motion goes on. */
    int64_t n1 = inactivity_count();
    g_cli_alive = 0;
    int64_t t0 = clock_mono_us();
    while (clock_mono_us() - t0 < 450000) {
        if (clock_mono_us() - drv.last_tx_us > 40000)
            raw_call(&drv, KORTEX_UID_KEEP_ALIVE, NULL, 0);
        pump(1, 0);
    }
    g_cli_alive = 1;
    assert_true(inactivity_count() > n1);
    assert_int_equal(sim.fw[0].mode, ARM_FW_TWIST);
    /* Now the driver's own session closes: its motion stops at once. */
    raw_call(&drv, KORTEX_UID_CLOSE_SESSION, NULL, 0);
    pump(2, 1);
    assert_int_equal(sim.fw[0].mode, ARM_FW_IDLE);
    kraw_close(&drv);
    wait_link();
}

/* In this order: test_collision_faults starts from test_inactivity_stop's pose; the
 * three after it move up only, away from the table and the other arm. */
#define TESTS(X)                                   \
    X(test_login)                                  \
    X(test_twist_and_feedback)                     \
    X(test_gripper)                                \
    X(test_fault_refuses)                          \
    X(test_home)                                   \
    X(test_inactivity_stop)                        \
    X(test_collision_faults)                       \
    X(test_timeouts_honoured_and_clamped)          \
    X(test_quiet_session_stops_within_its_timeout) \
    X(test_session_stops_only_its_own_motion)
DUET_TEST_MAIN_FIXTURES(TESTS, setup, teardown, NULL, NULL)
