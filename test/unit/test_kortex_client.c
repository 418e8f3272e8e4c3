/* kortex_client against kortex_server over loopback TCP, in one process: login with
 * good and bad passwords, twist and gripper values arriving intact, KeepAlive,
 * the inactivity stop, a ROBOT_IN_FAULT error frame surfaced, server restart and
 * reconnect, hostile input to the server (bad magic, oversized length, unknown
 * ids, no session, malformed payloads), and the credentials file rules. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include "kortex/kortex_client.h"
#include "kortex/kortex_server.h"
#include "harness/harness.h"
#include "harness/kraw.h"
#include "unit/test_kortex_arm.h"
#include "harness/test_main.h"

typedef struct {
    int calls, status;
    kortex_error_t err;
    uint32_t uid;
    kortex_feedback_t fb;
    int links[8], n_links;
} rec_t;

static void on_done(void *u, uint32_t uid, int status, const kortex_frame_t *resp,
                    const kortex_error_t *err)
{
    rec_t *r = u;
    r->calls++;
    r->status = status;
    r->uid = uid;
    if (err) r->err = *err;
    if (status == 0 && uid == KORTEX_UID_REFRESH_FEEDBACK)
        assert_int_equal(kortex_dec_feedback(resp->payload, resp->payload_len, &r->fb), 0);
}

static void on_link(void *u, int link, const char *reason)
{
    rec_t *r = u;
    (void)reason;
    if (r->n_links < 8) r->links[r->n_links++] = link;
}

/* Runs server and client for up to ms or until *flag is nonzero (if flag). */
static void pump(karm_t *a, kortex_client_t *c, int ms, const int *flag)
{
    int64_t end = karm_now_us() + (int64_t)ms * 1000;
    while (karm_now_us() < end) {
        karm_step(a, 1);
        if (c) kortex_client_poll(c, 1);
        if (flag && *flag) return;
    }
}

static int g_up;
static void wait_link(karm_t *a, kortex_client_t *c, int want, int ms)
{
    int64_t end = karm_now_us() + (int64_t)ms * 1000;
    while (karm_now_us() < end && kortex_client_link(c) != want) {
        karm_step(a, 1);
        kortex_client_poll(c, 1);
    }
    (void)g_up;
}

/* Default client parameters for user admin with password pw at 127.0.0.1:port. */
static void admin_params(kortex_client_params_t *p, int port, const char *pw)
{
    kortex_client_params_default(p);
    strcpy(p->host, "127.0.0.1");
    p->port = port;
    strcpy(p->username, "admin");
    strcpy(p->password, pw);
}

static kortex_client_t *make_client(int port, const char *pw, rec_t *r, double inactivity_s)
{
    kortex_client_params_t p;
    kortex_client_callbacks_t cb;
    admin_params(&p, port, pw);
    strcpy(p.name, "test");
    p.inactivity_timeout_s = inactivity_s;
    p.reconnect_max_s = 0.2;
    memset(&cb, 0, sizeof cb);
    cb.user = r;
    cb.on_link = on_link;
    return kortex_client_create(&p, &cb);
}

/* A fresh arm (admin:admin) and a client (make_client) given up to 1 s to connect;
 * *port (if port) gets the server's port. */
static kortex_client_t *start_connected(karm_t *a, rec_t *r, double inactivity_s, int *port)
{
    int pt;
    kortex_client_t *c;
    karm_init(a);
    memset(r, 0, sizeof *r);
    pt = karm_start(a, 0, "admin", "admin");
    c = make_client(pt, "admin", r, inactivity_s);
    wait_link(a, c, KORTEX_LINK_CONNECTED, 1000);
    if (port) *port = pt;
    return c;
}

/* Sends uid with payload pl[0..n) and pumps both ends up to 500 ms for its answer
 * (r->status, r->err); returns what kortex_client_call returned. */
static int call_wait(karm_t *a, kortex_client_t *c, rec_t *r, uint32_t uid, const uint8_t *pl, size_t n)
{
    int rc;
    r->calls = 0;
    rc = kortex_client_call(c, uid, pl, n, 0, on_done, r);
    pump(a, c, 500, &r->calls);
    return rc;
}

static void test_login_good_and_bad(void **state)
{
    karm_t a;
    rec_t r;
    kortex_client_t *c;
    kortex_server_stats_t st;
    int port;
    (void)state;
    karm_init(&a);
    memset(&r, 0, sizeof r);
    port = karm_start(&a, 0, "admin", "s3cret");
    assert_true(port > 0);

    c = make_client(port, "wrong", &r, 0.5);
    assert_non_null(c);
    pump(&a, c, 300, NULL);
    assert_int_not_equal(kortex_client_link(c), KORTEX_LINK_CONNECTED);
    assert_true(kortex_client_auth_failed(c));
    assert_int_equal(kortex_client_last_error(c)->sub_code, KORTEX_SUB_INVALID_PASSWORD);
    assert_non_null(strstr(kortex_client_last_error(c)->text, "INVALID_PASSWORD"));
    assert_int_equal(kortex_client_call(c, KORTEX_UID_STOP, NULL, 0, 0, NULL, NULL), KORTEX_E_CLOSED);
    kortex_server_stats(a.srv, &st);
    assert_true(st.logins_refused >= 1);
    assert_int_equal(st.logins_ok, 0);
    kortex_client_destroy(c);

    memset(&r, 0, sizeof r);
    c = make_client(port, "s3cret", &r, 0.5);
    wait_link(&a, c, KORTEX_LINK_CONNECTED, 1000);
    assert_int_equal(kortex_client_link(c), KORTEX_LINK_CONNECTED);
    assert_false(kortex_client_auth_failed(c));
    assert_true(kortex_client_session(c) != 0);
    assert_int_equal(r.links[0], KORTEX_LINK_CONNECTING);
    assert_int_equal(r.links[r.n_links - 1], KORTEX_LINK_CONNECTED);
    kortex_client_destroy(c);
    pump(&a, NULL, 50, NULL);
    kortex_server_stats(a.srv, &st);
    assert_int_equal(st.sessions, 0); /* CloseSession on destroy (or the socket closing) */
    karm_stop_server(&a);
}

static void test_twist_gripper_feedback_fault(void **state)
{
    karm_t a;
    rec_t r;
    kortex_client_t *c;
    uint8_t buf[KORTEX_MSG_MAX];
    kortex_twist_command_t tw;
    kortex_gripper_command_t g;
    int n, port;
    (void)state;
    c = start_connected(&a, &r, 0.5, &port);
    assert_int_equal(kortex_client_link(c), KORTEX_LINK_CONNECTED);

    memset(&tw, 0, sizeof tw);
    tw.reference_frame = KORTEX_REF_FRAME_BASE;
    tw.linear[0] = 0.05f; tw.linear[1] = -0.02f; tw.linear[2] = 0.01f;
    tw.angular[2] = 30.0f;
    n = kortex_enc_twist_command(&tw, buf, sizeof buf);
    assert_true(call_wait(&a, c, &r, KORTEX_UID_SEND_TWIST_COMMAND, buf, (size_t)n) >= 0);
    assert_int_equal(r.calls, 1);
    assert_int_equal(r.status, 0);
    assert_int_equal(a.n_twist, 1);
    assert_memory_equal(&a.last_twist, &tw, sizeof tw);
    assert_true(a.twist[0] == (double)0.05f);

    memset(&g, 0, sizeof g);
    g.mode = KORTEX_GRIPPER_POSITION;
    g.gripper.n = 1;
    g.gripper.finger[0].finger_identifier = 1;
    g.gripper.finger[0].value = 0.6f;
    n = kortex_enc_gripper_command(&g, buf, sizeof buf);
    call_wait(&a, c, &r, KORTEX_UID_SEND_GRIPPER_COMMAND, buf, (size_t)n);
    assert_int_equal(r.status, 0);
    assert_true(fabs(a.gripper - 0.6) < 1e-6);

    call_wait(&a, c, &r, KORTEX_UID_REFRESH_FEEDBACK, NULL, 0);
    assert_int_equal(r.status, 0);
    assert_int_equal(r.fb.n_actuators, 6);
    assert_true(r.fb.has_gripper && fabs(r.fb.gripper_position - 60.0) < 1e-3);
    assert_true(r.fb.actuator[0].position >= 0.f && r.fb.actuator[0].position < 360.f);

    /* The arm faults: the next twist is answered with an error frame. */
    a.fault = 1;
    n = kortex_enc_twist_command(&tw, buf, sizeof buf);
    call_wait(&a, c, &r, KORTEX_UID_SEND_TWIST_COMMAND, buf, (size_t)n);
    assert_int_equal(r.status, KORTEX_E_REMOTE);
    assert_int_equal(r.err.code, KORTEX_ERR_DEVICE);
    assert_int_equal(r.err.sub_code, KORTEX_SUB_ROBOT_IN_FAULT);
    assert_int_equal(kortex_client_last_error(c)->sub_code, KORTEX_SUB_ROBOT_IN_FAULT);
    assert_int_equal(kortex_client_link(c), KORTEX_LINK_CONNECTED); /* an error is not a link loss */

    /* Clear faults, Stop. */
    call_wait(&a, c, &r, KORTEX_UID_CLEAR_FAULTS, NULL, 0);
    assert_int_equal(r.status, 0);
    assert_int_equal(a.fault, 0);
    call_wait(&a, c, &r, KORTEX_UID_STOP, NULL, 0);
    assert_int_equal(a.n_stop, 1);

    /* A uid the server has no callback for: UNSUPPORTED_METHOD, not silence. */
    call_wait(&a, c, &r, KORTEX_UID_SEND_JOINT_SPEEDS_COMMAND, NULL, 0);
    assert_int_equal(r.status, KORTEX_E_REMOTE);
    assert_int_equal(r.err.sub_code, KORTEX_SUB_UNSUPPORTED_METHOD);
    kortex_client_destroy(c);
    karm_stop_server(&a);
}

static void test_keepalive_and_inactivity(void **state)
{
    karm_t a;
    rec_t r;
    kortex_client_t *c;
    kortex_server_stats_t st0, st1;
    uint8_t buf[KORTEX_MSG_MAX];
    kortex_twist_command_t tw;
    int n, port;
    int64_t t_last;
    (void)state;
    c = start_connected(&a, &r, 0.3, &port);
    kortex_server_stats(a.srv, &st0);
    pump(&a, c, 700, NULL);  /* idle: KeepAlive every 150 ms keeps the session alive */
    kortex_server_stats(a.srv, &st1);
    assert_true(st1.keepalives - st0.keepalives >= 3);
    assert_int_equal(a.n_inactivity, 0);

    /* The driver "dies" (stops polling) with a twist executing: the arm stops
     * itself after connection_inactivity_timeout (0.3 s). */
    memset(&tw, 0, sizeof tw);
    tw.linear[0] = 0.1f;
    n = kortex_enc_twist_command(&tw, buf, sizeof buf);
    kortex_client_call(c, KORTEX_UID_SEND_TWIST_COMMAND, buf, (size_t)n, 0, NULL, NULL);
    pump(&a, c, 20, NULL);
    assert_true(a.twist[0] > 0.0);
    t_last = a.last_request_us;
    pump(&a, NULL, 600, &a.n_inactivity);
    assert_int_equal(a.n_inactivity, 1);
    assert_true(a.twist[0] == 0.0);
    /* Fired 0.3 s after the last frame, within the poll granularity. */
    assert_true(a.inactivity_us - t_last >= 300000 && a.inactivity_us - t_last < 360000);
    kortex_client_destroy(c);
    karm_stop_server(&a);
}

static void test_server_restart_reconnects(void **state)
{
    karm_t a;
    rec_t r;
    kortex_client_t *c;
    kortex_client_stats_t cs;
    int port;
    int64_t t0;
    (void)state;
    c = start_connected(&a, &r, 0.5, &port);
    assert_int_equal(kortex_client_link(c), KORTEX_LINK_CONNECTED);

    karm_stop_server(&a);
    pump(&a, c, 100, NULL);
    assert_int_not_equal(kortex_client_link(c), KORTEX_LINK_CONNECTED);
    pump(&a, c, 300, NULL); /* a few failed attempts while the arm is away */
    assert_true(karm_start(&a, port, "admin", "admin") == port);
    t0 = karm_now_us();
    wait_link(&a, c, KORTEX_LINK_CONNECTED, 2000);
    assert_int_equal(kortex_client_link(c), KORTEX_LINK_CONNECTED);
    /* reconnect_max 0.2 s here: back within about one backoff period. */
    assert_true(karm_now_us() - t0 < 400000);
    kortex_client_stats(c, &cs);
    assert_int_equal(cs.connects, 2);
    assert_int_equal(cs.disconnects, 1);
    assert_true(cs.attempts >= 3);
    /* And it works again. */
    call_wait(&a, c, &r, KORTEX_UID_STOP, NULL, 0);
    assert_int_equal(r.status, 0);
    kortex_client_destroy(c);
    karm_stop_server(&a);
}

/* The arm hangs (accepts bytes, answers nothing): the client gives up on the link
 * after 2 rpc_timeout + keepalive of silence instead of trusting it forever. */
static void test_hung_arm(void **state)
{
    karm_t a;
    rec_t r;
    kortex_client_t *c;
    int port;
    int64_t t0, end;
    (void)state;
    c = start_connected(&a, &r, 0.5, &port);
    assert_int_equal(kortex_client_link(c), KORTEX_LINK_CONNECTED);
    t0 = karm_now_us();
    end = t0 + 3000000;
    while (kortex_client_link(c) == KORTEX_LINK_CONNECTED && karm_now_us() < end) {
        kortex_client_call(c, KORTEX_UID_REFRESH_FEEDBACK, NULL, 0, 0, NULL, NULL);
        kortex_client_poll(c, 20); /* the server is not polled: it hangs */
    }
    assert_int_not_equal(kortex_client_link(c), KORTEX_LINK_CONNECTED);
    /* 2 x 0.5 s + 0.15 s of silence, within a poll period. */
    assert_true(karm_now_us() - t0 >= 1100000 && karm_now_us() - t0 < 1400000);
    kortex_client_destroy(c);
    karm_stop_server(&a);
}

/* CreateSession carries the configured timeouts in ms (the arm's own stop of a
 * frozen client, and the session's end). */
static void test_session_timeouts_sent(void **state)
{
    karm_t a;
    rec_t r;
    kortex_client_params_t p;
    kortex_client_callbacks_t cb;
    kortex_client_t *c;
    int port;
    (void)state;
    karm_init(&a);
    memset(&r, 0, sizeof r);
    port = karm_start(&a, 0, "admin", "admin");
    admin_params(&p, port, "admin");
    p.inactivity_timeout_s = 0.15;
    p.session_timeout_s = 1.0;
    memset(&cb, 0, sizeof cb);
    c = kortex_client_create(&p, &cb);
    wait_link(&a, c, KORTEX_LINK_CONNECTED, 1000);
    assert_int_equal(kortex_client_link(c), KORTEX_LINK_CONNECTED);
    assert_int_equal(a.n_logins, 1);
    assert_int_equal(a.login_conn_timeout_ms, 150);
    assert_int_equal(a.login_session_timeout_ms, 1000);
    kortex_client_destroy(c);
    karm_stop_server(&a);
}

/* The session expires on the arm (session_inactivity_timeout) while the TCP connection
 * stays open; the arm answers INVALID_SESSION; the client logs in again. */
static void test_session_expiry_relogin(void **state)
{
    karm_t a;
    rec_t r;
    kortex_client_t *c;
    kortex_client_stats_t cs;
    kortex_client_params_t p;
    kortex_client_callbacks_t cb;
    uint16_t s1;
    int port, i;
    (void)state;
    karm_init(&a);
    memset(&r, 0, sizeof r);
    port = karm_start(&a, 0, "admin", "admin");
    admin_params(&p, port, "admin");
    /* The shortest session timeout the firmware honours (kortex_server.h clamps to 1 s). */
    p.session_timeout_s = 1.0;
    p.inactivity_timeout_s = 0.1;
    memset(&cb, 0, sizeof cb);
    cb.user = &r;
    cb.on_link = on_link;
    c = kortex_client_create(&p, &cb);
    wait_link(&a, c, KORTEX_LINK_CONNECTED, 1000);
    s1 = kortex_client_session(c);
    assert_true(s1 != 0);
    pump(&a, NULL, 1300, NULL); /* the client is stalled; the arm ends the session */
    for (i = 0; i < 500 && !(kortex_client_link(c) == KORTEX_LINK_CONNECTED && kortex_client_session(c) != s1); i++) {
        karm_step(&a, 1);
        kortex_client_poll(c, 1);
    }
    assert_int_equal(kortex_client_link(c), KORTEX_LINK_CONNECTED);
    assert_int_not_equal(kortex_client_session(c), s1);
    kortex_client_stats(c, &cs);
    assert_int_equal(cs.session_losses, 1);
    assert_int_equal(cs.connects, 2);
    assert_int_equal(a.n_logins, 2);
    call_wait(&a, c, &r, KORTEX_UID_STOP, NULL, 0);
    assert_int_equal(r.status, 0);
    kortex_client_destroy(c);
    karm_stop_server(&a);
}

/* An arm that answers INVALID_SESSION to everything but still accepts logins: the
 * client logs in again with a growing backoff (not in a tight loop), and is back at
 * once when the arm is. */
static void test_session_lost_backoff(void **state)
{
    karm_t a;
    rec_t r;
    kortex_client_t *c;
    kortex_client_stats_t cs;
    int port, logins0;
    int64_t t0;
    (void)state;
    c = start_connected(&a, &r, 0.5, &port); /* reconnect_max 0.2 s */
    a.session_lost = 1;
    logins0 = a.n_logins;
    t0 = karm_now_us();
    while (karm_now_us() - t0 < 1500000) {
        if (kortex_client_link(c) == KORTEX_LINK_CONNECTED && kortex_client_pending(c) == 0)
            kortex_client_call(c, KORTEX_UID_REFRESH_FEEDBACK, NULL, 0, 0, NULL, NULL);
        karm_step(&a, 1);
        kortex_client_poll(c, 1);
    }
    kortex_client_stats(c, &cs);
    printf("session refused for 1.5 s: %d logins, %lld session losses\n", a.n_logins - logins0,
           (long long)cs.session_losses);
    /* 10, 20, 40, 80, 160, then 200 ms apart: about 11; a tight loop would be hundreds. */
    assert_true(a.n_logins - logins0 >= 4 && a.n_logins - logins0 <= 14);
    assert_true(cs.session_losses >= 4);
    assert_true(a.n_session_errors >= 4);
    a.session_lost = 0;
    t0 = karm_now_us();
    while (karm_now_us() - t0 < 1000000 && !(kortex_client_link(c) == KORTEX_LINK_CONNECTED &&
                                            karm_now_us() - t0 > 300000)) {
        karm_step(&a, 1);
        kortex_client_poll(c, 1);
    }
    assert_int_equal(kortex_client_link(c), KORTEX_LINK_CONNECTED);
    call_wait(&a, c, &r, KORTEX_UID_REFRESH_FEEDBACK, NULL, 0);
    assert_int_equal(r.status, 0);
    kortex_client_destroy(c);
    karm_stop_server(&a);
}

/* Sends one request (message id 5) on the raw peer r and serves until a frame comes
 * back: kraw_poll's 1 (the frame in *f) or error, or 0 after 200 steps without one. */
static int raw_rpc(karm_t *a, kraw_t *r, uint16_t session, uint32_t uid, const uint8_t *pl, size_t n,
                   kortex_frame_t *f)
{
    int i;
    assert_int_equal(kraw_request(r, session, 5, uid, pl, (int)n), 0);
    for (i = 0; i < 200; i++) {
        int rc;
        karm_step(a, 2);
        rc = kraw_poll(r, f);
        if (rc != 0) return rc;
    }
    return 0;
}

static void test_hostile_input(void **state)
{
    karm_t a;
    kraw_t r;
    kortex_frame_t f;
    kortex_server_stats_t st;
    uint8_t pl[256];
    kortex_session_info_t si;
    uint16_t session;
    int fd, port, n, i;
    (void)state;
    karm_init(&a);
    port = karm_start(&a, 0, "admin", "admin");

    /* No session yet: INVALID_SESSION (answered, not ignored). */
    assert_int_equal(kraw_open(&r, port), 0);
    assert_int_equal(raw_rpc(&a, &r, 0, KORTEX_UID_STOP, NULL, 0, &f), 1);
    assert_int_equal(f.h.frame_type, KORTEX_FRAME_RESPONSE);
    assert_int_equal(f.h.error_code, KORTEX_ERR_PROTOCOL_CLIENT);
    assert_int_equal(f.h.sub_error, KORTEX_SUB_INVALID_SESSION);
    /* Malformed CreateSessionInfo. */
    assert_int_equal(raw_rpc(&a, &r, 0, KORTEX_UID_CREATE_SESSION, (const uint8_t *)"\x0A\x7F", 2, &f), 1);
    assert_int_equal(f.h.sub_error, KORTEX_SUB_FRAME_DECODING_ERR);
    /* Log in. */
    memset(&si, 0, sizeof si);
    strcpy(si.username, "admin");
    strcpy(si.password, "admin");
    si.connection_inactivity_timeout_ms = 5000;
    n = kortex_enc_session_info(&si, pl, sizeof pl);
    assert_int_equal(raw_rpc(&a, &r, 0, KORTEX_UID_CREATE_SESSION, pl, (size_t)n, &f), 1);
    assert_int_equal(f.h.error_code, 0);
    session = f.h.session_id;
    assert_true(session != 0);
    /* Wrong session id. */
    assert_int_equal(raw_rpc(&a, &r, (uint16_t)(session + 1), KORTEX_UID_STOP, NULL, 0, &f), 1);
    assert_int_equal(f.h.sub_error, KORTEX_SUB_INVALID_SESSION);
    /* Unknown function and unknown service. */
    assert_int_equal(raw_rpc(&a, &r, session, 0x20FFF, NULL, 0, &f), 1);
    assert_int_equal(f.h.sub_error, KORTEX_SUB_UNSUPPORTED_METHOD);
    assert_int_equal(raw_rpc(&a, &r, session, 0x7770001, NULL, 0, &f), 1);
    assert_int_equal(f.h.sub_error, KORTEX_SUB_UNSUPPORTED_SERVICE);
    /* Malformed TwistCommand payload. */
    assert_int_equal(raw_rpc(&a, &r, session, KORTEX_UID_SEND_TWIST_COMMAND, (const uint8_t *)"\x12\x09\x0D", 3, &f), 1);
    assert_int_equal(f.h.error_code, KORTEX_ERR_PROTOCOL_CLIENT);
    assert_int_equal(f.h.sub_error, KORTEX_SUB_FRAME_DECODING_ERR);
    assert_int_equal(a.n_twist, 0);
    /* Still serving on the same connection. */
    assert_int_equal(raw_rpc(&a, &r, session, KORTEX_UID_KEEP_ALIVE, NULL, 0, &f), 1);
    assert_int_equal(f.h.error_code, 0);
    kraw_close(&r);

    /* Bad magic: that connection is closed; the server goes on. */
    fd = harness_tcp_connect(port, 1);
    assert_true(fd >= 0);
    assert_int_equal(send(fd, "GET / HTTP/1.0\r\n\r\n", 18, 0), 18);
    for (i = 0; i < 50; i++) karm_step(&a, 2);
    assert_int_equal(read(fd, pl, sizeof pl), 0); /* EOF */
    close(fd);
    /* Length over 1 MiB: closed too. */
    fd = harness_tcp_connect(port, 1);
    assert_true(fd >= 0);
    memcpy(pl, kortex_magic, 8);
    pl[8] = 0x7F; pl[9] = 0; pl[10] = 0; pl[11] = 0;
    assert_int_equal(send(fd, pl, 12, 0), 12);
    for (i = 0; i < 50; i++) karm_step(&a, 2);
    assert_int_equal(read(fd, pl, sizeof pl), 0);
    close(fd);
    /* A truncated frame, then the peer goes: nothing dispatched, no crash. */
    fd = harness_tcp_connect(port, 1);
    assert_true(fd >= 0);
    n = kortex_enc_session_info(&si, pl + 100, 100);
    {
        kortex_header_t h = kortex_header_make(KORTEX_FRAME_REQUEST, 0, 1, KORTEX_UID_CREATE_SESSION);
        uint8_t fr[256];
        int m = kortex_frame_encode(&h, pl + 100, (size_t)n, fr, sizeof fr);
        assert_int_equal(send(fd, fr, (size_t)m - 5, 0), m - 5);
    }
    for (i = 0; i < 20; i++) karm_step(&a, 2);
    close(fd);
    for (i = 0; i < 20; i++) karm_step(&a, 2);

    kortex_server_stats(a.srv, &st);
    assert_true(st.rejected >= 4);
    assert_int_equal(st.sessions, 0);
    assert_int_equal(st.logins_ok, 1);
    karm_stop_server(&a);
}

static void write_file(const char *path, const char *text, mode_t mode)
{
    FILE *fp = fopen(path, "w");
    assert_non_null(fp);
    fputs(text, fp);
    fclose(fp);
    chmod(path, mode);
}

static void test_credentials_file(void **state)
{
    char dir[] = "/tmp/duet-kortex-cred-XXXXXX", path[128], u[64], p[64], err[256];
    (void)state;
    assert_non_null(mkdtemp(dir));
    snprintf(path, sizeof path, "%s/cred", dir);

    write_file(path, "admin:topsecret\n", 0600);
    assert_int_equal(kortex_credentials_load(path, u, sizeof u, p, sizeof p, err, sizeof err), 0);
    assert_string_equal(u, "admin");
    assert_string_equal(p, "topsecret");

    write_file(path, "admin:topsecret\r\n", 0644);
    assert_int_equal(kortex_credentials_load(path, u, sizeof u, p, sizeof p, err, sizeof err), -1);
    assert_non_null(strstr(err, "chmod 600"));
    assert_null(strstr(err, "topsecret"));
    assert_string_equal(p, "");

    write_file(path, "topsecret\n", 0600);
    assert_int_equal(kortex_credentials_load(path, u, sizeof u, p, sizeof p, err, sizeof err), -1);
    assert_null(strstr(err, "topsecret"));
    write_file(path, "admin:\n", 0600);
    assert_int_equal(kortex_credentials_load(path, u, sizeof u, p, sizeof p, err, sizeof err), -1);
    unlink(path);
    assert_int_equal(kortex_credentials_load(path, u, sizeof u, p, sizeof p, err, sizeof err), -1);
    rmdir(dir);
}

#define TESTS(X)                         \
    X(test_login_good_and_bad)           \
    X(test_twist_gripper_feedback_fault) \
    X(test_keepalive_and_inactivity)     \
    X(test_server_restart_reconnects)    \
    X(test_hung_arm)                     \
    X(test_session_timeouts_sent)        \
    X(test_session_expiry_relogin)       \
    X(test_session_lost_backoff)         \
    X(test_hostile_input)                \
    X(test_credentials_file)
DUET_TEST_MAIN(TESTS)
