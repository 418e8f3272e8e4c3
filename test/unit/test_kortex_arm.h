/* A minimal kinematic arm behind kortex_server, for the Kortex tests and the
 * benchmark (the simulator has the real model). Header-only, static functions.
 *
 * Tool pose integrates the commanded BASE-frame twist (m/s; Euler angles driven
 * directly by the angular rates, deg/s: good enough for small tests); each joint
 * integrates a fixed mix of the twist components so joint feedback moves too.
 * Joint angles are reported wrapped to [0, 360) deg like the real actuators.
 * A twist keeps executing until Stop, a fault or inactivity, as on the arm.
 * fault = 1 makes motion commands answer DEVICE / ROBOT_IN_FAULT.
 * Scripted misbehaviour, for the driver's recovery tests:
 *   session_lost = 1: every Base/BaseCyclic request is answered PROTOCOL_CLIENT /
 *     INVALID_SESSION while the TCP connection stays open (an arm that dropped the
 *     session; CreateSession still works, so a client that logs in again loops);
 *   feedback_error = 1: RefreshFeedback is answered INTERNAL / METHOD_FAILED;
 *   home_delay_ms > 0: Home's ACTION_END comes that long after Execute, and another
 *     action's ACTION_END (the "Retract" handle) comes at once, before it.
 * Every CreateSession's timeouts are recorded (login_conn_timeout_ms, ...).
 */
#ifndef TEST_KORTEX_ARM_H
#define TEST_KORTEX_ARM_H

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "kortex/kortex_server.h"

typedef struct {
    kortex_server_t *srv;
    double  q_deg[6];
    double  pose[6];          /* x y z m, theta deg */
    double  twist[6];         /* executing twist: m/s, deg/s */
    double  gripper;          /* 0 open .. 1 closed */
    int     fault;
    int     estop;
    int64_t last_step_us;
    /* what arrived */
    int     n_twist, n_stop, n_gripper, n_inactivity, n_home, n_sessions, n_requests;
    uint32_t servoing_mode;   /* starts SINGLE_LEVEL; twists need it */
    kortex_twist_command_t   last_twist;
    kortex_gripper_command_t last_gripper;
    int64_t last_twist_us, last_stop_us, last_request_us, inactivity_us;
    int     home_due;         /* notify ACTION_END on the next step */
    kortex_action_handle_t home_handle;
    /* scripted misbehaviour (see the top) */
    int     session_lost, feedback_error, home_delay_ms;
    int64_t home_at_us;       /* when the delayed ACTION_END goes */
    int     n_session_errors, n_feedback_errors;
    /* logins */
    char    user[KORTEX_NAME_LEN], password[KORTEX_NAME_LEN];
    int     n_logins;
    uint32_t login_conn_timeout_ms, login_session_timeout_ms;
} karm_t;

static int64_t karm_now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}

static void karm_zero(karm_t *a) { memset(a->twist, 0, sizeof a->twist); }

/* session_lost: the answer of an arm that no longer knows the session. */
static int karm_session_error(karm_t *a, kortex_error_t *err)
{
    if (!a->session_lost) return 0;
    a->n_session_errors++;
    err->code = KORTEX_ERR_PROTOCOL_CLIENT;
    err->sub_code = KORTEX_SUB_INVALID_SESSION;
    strcpy(err->text, "INVALID_SESSION: session expired");
    return -1;
}

static int karm_fault_error(karm_t *a, kortex_error_t *err)
{
    if (!a->fault && !a->estop) return 0;
    err->code = KORTEX_ERR_DEVICE;
    err->sub_code = a->estop ? KORTEX_SUB_ROBOT_IN_EMERGENCY_STOP : KORTEX_SUB_ROBOT_IN_FAULT;
    strcpy(err->text, a->estop ? "robot in emergency stop" : "robot in fault");
    return -1;
}

static int karm_twist(void *u, const kortex_server_req_t *r, const kortex_twist_command_t *in,
                      kortex_error_t *err)
{
    karm_t *a = u;
    int i;
    if (karm_session_error(a, err)) return -1;
    a->n_twist++;
    a->last_twist = *in;
    a->last_twist_us = r->rx_mono_us;
    if (karm_fault_error(a, err)) return -1;
    if (a->servoing_mode != KORTEX_SERVOING_SINGLE_LEVEL) {
        err->code = KORTEX_ERR_DEVICE;
        err->sub_code = KORTEX_SUB_WRONG_SERVOING_MODE;
        strcpy(err->text, "twist needs single-level servoing");
        return -1;
    }
    for (i = 0; i < 3; i++) {
        a->twist[i] = in->linear[i];
        a->twist[3 + i] = in->angular[i];
    }
    return 0;
}

static int karm_stop(void *u, const kortex_server_req_t *r, kortex_error_t *err)
{
    karm_t *a = u;
    if (karm_session_error(a, err)) return -1;
    a->n_stop++;
    a->last_stop_us = r->rx_mono_us;
    karm_zero(a);
    return 0;
}

static int karm_estop(void *u, const kortex_server_req_t *r, kortex_error_t *err)
{
    karm_t *a = u;
    (void)r;
    (void)err;
    a->estop = 1;
    karm_zero(a);
    return 0;
}

static int karm_clear(void *u, const kortex_server_req_t *r, kortex_error_t *err)
{
    karm_t *a = u;
    (void)r;
    (void)err;
    a->fault = 0;
    a->estop = 0;
    return 0;
}

static int karm_gripper(void *u, const kortex_server_req_t *r, const kortex_gripper_command_t *in,
                        kortex_error_t *err)
{
    karm_t *a = u;
    (void)r;
    if (karm_session_error(a, err)) return -1;
    a->n_gripper++;
    a->last_gripper = *in;
    if (karm_fault_error(a, err)) return -1;
    if (in->mode == KORTEX_GRIPPER_POSITION && in->gripper.n > 0) {
        double v = in->gripper.finger[0].value;
        a->gripper = v < 0 ? 0 : v > 1 ? 1 : v;
    }
    return 0;
}

static int karm_set_servo(void *u, const kortex_server_req_t *r, uint32_t mode, kortex_error_t *err)
{
    karm_t *a = u;
    (void)r;
    if (karm_session_error(a, err)) return -1;
    if (mode != KORTEX_SERVOING_SINGLE_LEVEL && mode != KORTEX_SERVOING_LOW_LEVEL) {
        err->code = KORTEX_ERR_DEVICE;
        err->sub_code = KORTEX_SUB_INVALID_PARAM;
        strcpy(err->text, "unsupported servoing mode");
        return -1;
    }
    a->servoing_mode = mode;
    return 0;
}

static int karm_get_servo(void *u, const kortex_server_req_t *r, uint32_t *mode, kortex_error_t *err)
{
    (void)r;
    (void)err;
    *mode = ((karm_t *)u)->servoing_mode;
    return 0;
}

static double karm_wrap360(double d)
{
    d = fmod(d, 360.0);
    return d < 0 ? d + 360.0 : d;
}

static int karm_joints(void *u, const kortex_server_req_t *r, kortex_joint_angles_t *out,
                       kortex_error_t *err)
{
    karm_t *a = u;
    int i;
    (void)r;
    (void)err;
    out->n = 6;
    for (i = 0; i < 6; i++) {
        out->joint[i].joint_identifier = (uint32_t)i;
        out->joint[i].value = (float)karm_wrap360(a->q_deg[i]);
    }
    return 0;
}

static int karm_pose(void *u, const kortex_server_req_t *r, kortex_pose_t *out, kortex_error_t *err)
{
    karm_t *a = u;
    (void)r;
    (void)err;
    out->x = (float)a->pose[0]; out->y = (float)a->pose[1]; out->z = (float)a->pose[2];
    out->theta_x = (float)a->pose[3]; out->theta_y = (float)a->pose[4]; out->theta_z = (float)a->pose[5];
    return 0;
}

static int karm_feedback(void *u, const kortex_server_req_t *r, kortex_feedback_t *out,
                         kortex_error_t *err)
{
    karm_t *a = u;
    int i;
    (void)r;
    if (karm_session_error(a, err)) return -1;
    if (a->feedback_error) {
        a->n_feedback_errors++;
        err->code = KORTEX_ERR_INTERNAL;
        err->sub_code = KORTEX_SUB_METHOD_FAILED;
        strcpy(err->text, "feedback unavailable");
        return -1;
    }
    out->base.active_state = a->fault || a->estop ? KORTEX_ARMSTATE_IN_FAULT : KORTEX_ARMSTATE_SERVOING_READY;
    for (i = 0; i < 6; i++) {
        out->base.tool_pose[i] = (float)a->pose[i];
        out->base.tool_twist[i] = (float)a->twist[i];
    }
    out->base.fault_bank_a = a->fault ? 1u : 0u;
    out->n_actuators = 6;
    for (i = 0; i < 6; i++) {
        out->actuator[i].position = (float)karm_wrap360(a->q_deg[i]);
        out->actuator[i].velocity = (float)(a->twist[3 + i % 3] + 57.3 * a->twist[i % 3]);
    }
    out->has_gripper = 1;
    out->gripper_position = (float)(100.0 * a->gripper);
    return 0;
}

static int karm_actions(void *u, const kortex_server_req_t *r, uint32_t type,
                        kortex_action_list_t *out, kortex_error_t *err)
{
    (void)u;
    (void)r;
    (void)err;
    if (type != KORTEX_ACTION_REACH_JOINT_ANGLES) return 0;
    out->n = 2;
    strcpy(out->action[0].name, "Retract");
    out->action[0].handle.identifier = 1;
    out->action[0].handle.action_type = type;
    strcpy(out->action[1].name, "Home");
    out->action[1].handle.identifier = 2;
    out->action[1].handle.action_type = type;
    return 0;
}

static int karm_execute(void *u, const kortex_server_req_t *r, const kortex_action_handle_t *in,
                        kortex_error_t *err)
{
    karm_t *a = u;
    (void)r;
    if (karm_session_error(a, err)) return -1;
    if (karm_fault_error(a, err)) return -1;
    if (in->identifier != 2) {
        err->code = KORTEX_ERR_DEVICE;
        err->sub_code = KORTEX_SUB_INVALID_PARAM;
        strcpy(err->text, "no such action");
        return -1;
    }
    a->n_home++;
    a->home_due = 1;
    a->home_handle = *in;
    a->home_at_us = karm_now_us() + (int64_t)a->home_delay_ms * 1000;
    return 0;
}

static int karm_login(void *u, int conn, const kortex_session_info_t *info)
{
    karm_t *a = u;
    (void)conn;
    a->n_logins++;
    a->login_conn_timeout_ms = info->connection_inactivity_timeout_ms;
    a->login_session_timeout_ms = info->session_inactivity_timeout_ms;
    return strcmp(info->username, a->user) == 0 && strcmp(info->password, a->password) == 0 ? 0 : -1;
}

static void karm_inactivity(void *u, int conn, uint16_t session)
{
    karm_t *a = u;
    (void)conn;
    (void)session;
    a->n_inactivity++;
    a->inactivity_us = karm_now_us();
    karm_zero(a);
}

static void karm_session(void *u, int conn, uint16_t session, int opened)
{
    karm_t *a = u;
    (void)conn;
    (void)session;
    if (opened) a->n_sessions++;
}

static void karm_request(void *u, const kortex_server_req_t *r, const uint8_t *p, size_t n)
{
    karm_t *a = u;
    (void)p;
    (void)n;
    a->n_requests++;
    a->last_request_us = r->rx_mono_us;
}

/* Starts the arm's server on 127.0.0.1:port (0: any) accepting user:password,
 * with up to max_conn connections. */
static int karm_start_n(karm_t *a, int port, const char *user, const char *password, int max_conn)
{
    kortex_server_params_t p;
    kortex_server_callbacks_t cb;
    char err[160];
    kortex_server_params_default(&p);
    p.port = port;
    p.max_conn = max_conn;
    strcpy(p.username, user);
    strcpy(p.password, password);
    snprintf(a->user, sizeof a->user, "%s", user);
    snprintf(a->password, sizeof a->password, "%s", password);
    memset(&cb, 0, sizeof cb);
    cb.user = a;
    cb.on_login = karm_login;
    cb.on_inactivity = karm_inactivity;
    cb.on_session = karm_session;
    cb.on_request = karm_request;
    cb.send_twist = karm_twist;
    cb.stop = karm_stop;
    cb.estop = karm_estop;
    cb.clear_faults = karm_clear;
    cb.send_gripper = karm_gripper;
    cb.get_joint_angles = karm_joints;
    cb.get_pose = karm_pose;
    cb.refresh_feedback = karm_feedback;
    cb.read_all_actions = karm_actions;
    cb.execute_action = karm_execute;
    cb.set_servoing_mode = karm_set_servo;
    cb.get_servoing_mode = karm_get_servo;
    a->srv = kortex_server_create(&p, &cb, err, sizeof err);
    a->last_step_us = karm_now_us();
    return a->srv ? kortex_server_port(a->srv) : -1;
}

static int karm_start(karm_t *a, int port, const char *user, const char *password)
{
    return karm_start_n(a, port, user, password, 4);
}

static void karm_init(karm_t *a)
{
    memset(a, 0, sizeof *a);
    /* Start near a plausible pose; joint 1 just below 360 so wrapping shows. */
    a->q_deg[0] = 350.0; a->q_deg[1] = 20.0; a->q_deg[2] = 75.0;
    a->q_deg[3] = 0.0;   a->q_deg[4] = 300.0; a->q_deg[5] = 10.0;
    a->pose[0] = 0.30; a->pose[1] = 0.0; a->pose[2] = 0.30;
    a->pose[3] = 180.0; a->pose[4] = 0.0; a->pose[5] = 90.0;
    a->servoing_mode = KORTEX_SERVOING_SINGLE_LEVEL;
}

/* Serves for up to timeout_ms and advances the model. */
static void karm_step(karm_t *a, int timeout_ms)
{
    int64_t now;
    double dt;
    int i;
    if (a->srv) kortex_server_poll(a->srv, timeout_ms);
    now = karm_now_us();
    dt = (double)(now - a->last_step_us) / 1e6;
    a->last_step_us = now;
    for (i = 0; i < 6; i++) a->pose[i] += a->twist[i] * dt;
    for (i = 0; i < 6; i++) a->q_deg[i] += (a->twist[3 + i % 3] + 57.3 * a->twist[i % 3]) * dt;
    if (a->home_due == 1 && a->srv && a->home_delay_ms > 0) {
        kortex_action_handle_t other = a->home_handle;
        other.identifier = 1; /* "Retract": someone else's action ending */
        kortex_server_notify_action(a->srv, KORTEX_ACTION_END, &other);
        a->home_due = 2;
    }
    if (a->home_due && a->srv && now >= a->home_at_us) {
        a->home_due = 0;
        a->pose[0] = 0.44; a->pose[1] = 0.19; a->pose[2] = 0.45;
        kortex_server_notify_action(a->srv, KORTEX_ACTION_END, &a->home_handle);
    }
}

static void karm_stop_server(karm_t *a)
{
    kortex_server_destroy(a->srv);
    a->srv = NULL;
}

#endif
