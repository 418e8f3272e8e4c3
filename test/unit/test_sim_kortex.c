/* sim Kortex endpoint, in one process over loopback TCP: the project's Kortex client
 * drives a simulated arm (simloop + sim_kortex) through login (good and bad
 * credentials), twist, joint angles, gripper, feedback, faults, Home with its
 * notifications and the connection inactivity stop. The same with the real
 * duet-kortex binary is test/integration/test_sim_kortex.c. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "common/clock.h"
#include "kortex/kortex_client.h"
#include "sim_kortex.h"
#include "simloop.h"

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
    assert_true(waited > 0.25 && waited < 1.0);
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

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_login),
        cmocka_unit_test(test_twist_and_feedback),
        cmocka_unit_test(test_gripper),
        cmocka_unit_test(test_fault_refuses),
        cmocka_unit_test(test_home),
        cmocka_unit_test(test_inactivity_stop),
        cmocka_unit_test(test_collision_faults),
    };
    return cmocka_run_group_tests_name("sim_kortex", tests, setup, teardown);
}
