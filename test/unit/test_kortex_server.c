/* kortex_server over loopback TCP, with raw clients (frames written by hand): the
 * firmware rules a Kortex client meets at the edges of the protocol.
 * - a connection beyond max_conn gets an error frame before the close, and its
 *   CreateSession is answered with the same error (not left to time out);
 * - a socket that never logs in is told so and closed after login_timeout_ms, and
 *   its slot serves the next client; the connection of a closed session stays open
 *   and can log in again;
 * - every frame whose header can be read gets an answer: a bad header version, a
 *   payload_info that disagrees with the payload, a non-request frame type; a
 *   RESPONSE from a client is dropped and the stream stays in sync;
 * - the dispatch table routes every Base/BaseCyclic uid it lists to its callback,
 *   and a uid without a callback gets UNSUPPORTED_METHOD. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "harness/harness.h"
#include "harness/kraw.h"
#include "unit/test_kortex_arm.h"
#include "harness/test_main.h"

static karm_t g_arm;

/* Bytes as given (a frame broken on purpose), in one send. */
static void raw_write(kraw_t *r, const uint8_t *p, size_t n)
{
    assert_int_equal(send(r->fd, p, n, MSG_NOSIGNAL), (ssize_t)n);
}

/* Serves until a frame arrives (1, *h and the Error payload if any in *e), the
 * server closes the socket (0), or timeout_ms pass (-1). */
static int raw_next(kraw_t *r, int timeout_ms, kortex_header_t *h, kortex_error_t *e)
{
    int64_t t0 = karm_now_us();
    memset(e, 0, sizeof *e);
    while (karm_now_us() - t0 < (int64_t)timeout_ms * 1000) {
        kortex_frame_t f;
        int rc = kraw_poll(r, &f);
        if (rc == 1) {
            *h = f.h;
            if (f.h.error_code) assert_int_equal(kortex_dec_error(f.payload, f.payload_len, e), 0);
            return 1;
        }
        if (rc == KORTEX_E_CLOSED) return 0;
        assert_int_equal(rc, 0);
        karm_step(&g_arm, 1);
    }
    return -1;
}

static uint16_t raw_login(kraw_t *r, uint16_t msg)
{
    kortex_session_info_t si = { "admin", "admin", 10000, 2000 };
    uint8_t pl[256];
    kortex_header_t h;
    kortex_error_t e;
    int n = kortex_enc_session_info(&si, pl, sizeof pl);
    assert_int_equal(kraw_request(r, 0, msg, KORTEX_UID_CREATE_SESSION, pl, n), 0);
    assert_int_equal(raw_next(r, 2000, &h, &e), 1);
    assert_int_equal(h.message_id, msg);
    assert_int_equal(h.error_code, 0);
    assert_true(h.session_id != 0);
    return h.session_id;
}

static int setup(void **state)
{
    (void)state;
    (void)karm_start; /* the header's 4-connection variant is not used here */
    karm_init(&g_arm);
    return karm_start_n(&g_arm, 0, "admin", "admin", 2) > 0 ? 0 : -1;
}

static int teardown(void **state)
{
    (void)state;
    karm_stop_server(&g_arm);
    return 0;
}

static void test_refused_connection_gets_an_error(void **state)
{
    kraw_t a, b, c;
    kortex_header_t h;
    kortex_error_t e;
    kortex_server_stats_t st;
    int port = kortex_server_port(g_arm.srv);
    (void)state;
    assert_int_equal(kraw_open(&a, port), 0);
    raw_login(&a, 1);
    assert_int_equal(kraw_open(&b, port), 0);
    raw_login(&b, 1);
    /* Third connection, max_conn 2: an error frame first, unasked... */
    assert_int_equal(kraw_open(&c, port), 0);
    assert_int_equal(raw_next(&c, 2000, &h, &e), 1);
    assert_int_equal(h.frame_type, KORTEX_FRAME_RESPONSE);
    assert_int_equal(h.error_code, KORTEX_ERR_PROTOCOL_SERVER);
    assert_int_equal(e.code, KORTEX_ERR_PROTOCOL_SERVER);
    assert_non_null(strstr(e.text, "all 2 connections"));
    /* ...then its CreateSession is answered (same message id), then the close. */
    {
        kortex_session_info_t si = { "admin", "admin", 10000, 2000 };
        uint8_t pl[256];
        int n = kortex_enc_session_info(&si, pl, sizeof pl);
        assert_int_equal(kraw_request(&c, 0, 7, KORTEX_UID_CREATE_SESSION, pl, n), 0);
    }
    assert_int_equal(raw_next(&c, 2000, &h, &e), 1);
    assert_int_equal(h.message_id, 7);
    assert_int_equal(kortex_header_uid(&h), KORTEX_UID_CREATE_SESSION);
    assert_int_equal(h.error_code, KORTEX_ERR_PROTOCOL_SERVER);
    assert_int_equal(raw_next(&c, 2000, &h, &e), 0);
    kortex_server_stats(g_arm.srv, &st);
    assert_int_equal(st.refused, 1);
    assert_int_equal(st.sessions, 2);
    kraw_close(&c);
    kraw_close(&a);
    kraw_close(&b);
    for (int i = 0; i < 5; i++) karm_step(&g_arm, 1);
}

static void test_socket_without_session_times_out(void **state)
{
    kraw_t a, b, c;
    kortex_header_t h;
    kortex_error_t e;
    int port = kortex_server_port(g_arm.srv);
    (void)state;
    assert_int_equal(kraw_open(&a, port), 0);
    uint16_t session = raw_login(&a, 1);
    /* b takes the last slot and never logs in. */
    assert_int_equal(kraw_open(&b, port), 0);
    int64_t t0 = karm_now_us();
    assert_int_equal(raw_next(&b, 3000, &h, &e), 1);
    double waited = (double)(karm_now_us() - t0) * 1e-6;
    fprintf(stderr, "no CreateSession: told after %.3f s\n", waited);
    assert_int_equal(h.error_code, KORTEX_ERR_PROTOCOL_CLIENT);
    assert_int_equal(h.sub_error, KORTEX_SUB_INVALID_SESSION);
    assert_true(waited > KORTEX_SERVER_LOGIN_TIMEOUT_MS * 1e-3 - 0.01);
    assert_true(waited < KORTEX_SERVER_LOGIN_TIMEOUT_MS * 1e-3 + 0.2);
    assert_int_equal(raw_next(&b, 1000, &h, &e), 0); /* closed */
    kraw_close(&b);
    /* Its slot serves the next client at once. */
    assert_int_equal(kraw_open(&c, port), 0);
    raw_login(&c, 1);
    /* a, logged in and quiet for longer than that, keeps its session (2 s timeout,
     * session 10 s): the login timeout applies only without a session. */
    assert_int_equal(kraw_request(&a, session, 2, KORTEX_UID_KEEP_ALIVE, NULL, 0), 0);
    assert_int_equal(raw_next(&a, 1000, &h, &e), 1);
    assert_int_equal(h.error_code, 0);
    kraw_close(&a);
    kraw_close(&c);
    for (int i = 0; i < 5; i++) karm_step(&g_arm, 1);
}

/* A Stop frame of the given type with a 2-byte payload (an unknown field: Stop's
 * Empty tolerates it), so every Header field is on the wire, for the tests to patch. */
static int encoded_request(uint8_t *fr, size_t cap, uint8_t type, uint16_t session, uint16_t msg)
{
    kortex_header_t h = kortex_header_make(type, session, msg, KORTEX_UID_STOP);
    return kortex_frame_encode(&h, (const uint8_t *)"\x08\x01", 2, fr, cap);
}

/* Sends frame fr (n bytes) and expects the answer to msg: a response with sub_error. */
static void answered_with(kraw_t *a, const uint8_t *fr, int n, uint16_t msg, uint32_t sub_error)
{
    kortex_header_t h;
    kortex_error_t e;
    raw_write(a, fr, (size_t)n);
    assert_int_equal(raw_next(a, 1000, &h, &e), 1);
    assert_int_equal(h.message_id, msg);
    assert_int_equal(h.frame_type, KORTEX_FRAME_RESPONSE);
    assert_int_equal(h.sub_error, sub_error);
}

static void test_every_readable_header_is_answered(void **state)
{
    kraw_t a;
    kortex_header_t h;
    kortex_error_t e;
    uint8_t fr[256];
    int n;
    (void)state;
    assert_int_equal(kraw_open(&a, kortex_server_port(g_arm.srv)), 0);
    uint16_t session = raw_login(&a, 1);
    /* Header version 2 (frame_info's top nibble, the fixed32's last byte at 12+2+4). */
    n = encoded_request(fr, sizeof fr, KORTEX_FRAME_REQUEST, session, 10);
    assert_int_equal(fr[12 + 2 + 4], 0x11);
    fr[12 + 2 + 4] = 0x21;
    answered_with(&a, fr, n, 10, KORTEX_SUB_INCOMPATIBLE_HEADER_VERSION);
    /* payload_info says 3 bytes, the payload has 2. */
    n = encoded_request(fr, sizeof fr, KORTEX_FRAME_REQUEST, session, 11);
    assert_int_equal(fr[12 + 2 + 15], 0x25);
    fr[12 + 2 + 16] = 3;
    answered_with(&a, fr, n, 11, KORTEX_SUB_FRAME_DECODING_ERR);
    /* Frame types a client does not send: answered UNSUPPORTED_FRAME_TYPE. */
    {
        static const uint8_t types[] = { KORTEX_FRAME_RAW, KORTEX_FRAME_NOTIFICATION, KORTEX_FRAME_PING,
                                         KORTEX_FRAME_PONG, 0, 15 };
        for (size_t k = 0; k < sizeof types; k++) {
            n = encoded_request(fr, sizeof fr, types[k], session, (uint16_t)(20 + k));
            answered_with(&a, fr, n, (uint16_t)(20 + k), KORTEX_SUB_UNSUPPORTED_FRAME_TYPE);
        }
    }
    /* A RESPONSE is dropped; the next request is answered in order. */
    n = encoded_request(fr, sizeof fr, KORTEX_FRAME_RESPONSE, session, 30);
    raw_write(&a, fr, (size_t)n);
    assert_int_equal(kraw_request(&a, session, 31, KORTEX_UID_KEEP_ALIVE, NULL, 0), 0);
    assert_int_equal(raw_next(&a, 1000, &h, &e), 1);
    assert_int_equal(h.message_id, 31);
    assert_int_equal(h.error_code, 0);
    /* A truncated fixed32 in the Frame has no readable header: nothing to answer,
     * the stream stays in sync (the next request is answered). */
    {
        uint8_t bad[] = { 0x07, 0x78, 0x45, 0x74, 0x52, 0x6F, 0x4B, 0x07, 0, 0, 0, 3, 0x0D, 0x01, 0x02 };
        raw_write(&a, bad, sizeof bad);
        assert_int_equal(kraw_request(&a, session, 32, KORTEX_UID_KEEP_ALIVE, NULL, 0), 0);
        assert_int_equal(raw_next(&a, 1000, &h, &e), 1);
        assert_int_equal(h.message_id, 32);
    }
    kraw_close(&a);
    for (int i = 0; i < 5; i++) karm_step(&g_arm, 1);
}

/* Each routed uid reaches its callback: an answer without error where the test arm
 * implements it, UNSUPPORTED_METHOD where it has no callback (joint speeds, arm
 * state, gripper movement). */
static void test_dispatch_table_routes(void **state)
{
    static const struct { uint32_t uid; uint32_t sub; } cases[] = {
        { KORTEX_UID_KEEP_ALIVE, 0 },
        { KORTEX_UID_STOP, 0 },
        { KORTEX_UID_GET_MEASURED_CARTESIAN_POSE, 0 },
        { KORTEX_UID_GET_MEASURED_JOINT_ANGLES, 0 },
        { KORTEX_UID_REFRESH_FEEDBACK, 0 },
        { KORTEX_UID_GET_SERVOING_MODE, 0 },
        { KORTEX_UID_ACTION_TOPIC, 0 },
        { KORTEX_UID_CLEAR_FAULTS, 0 },
        { KORTEX_UID_SEND_JOINT_SPEEDS_COMMAND, KORTEX_SUB_UNSUPPORTED_METHOD },
        { KORTEX_UID_GET_ARM_STATE, KORTEX_SUB_UNSUPPORTED_METHOD },
        { KORTEX_UID_GET_MEASURED_GRIPPER_MOVEMENT, KORTEX_SUB_UNSUPPORTED_METHOD },
        { KORTEX_UID_REFRESH, KORTEX_SUB_UNSUPPORTED_METHOD },
    };
    kraw_t a;
    kortex_header_t h;
    kortex_error_t e;
    (void)state;
    assert_int_equal(kraw_open(&a, kortex_server_port(g_arm.srv)), 0);
    uint16_t session = raw_login(&a, 1);
    int stops = g_arm.n_stop;
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        assert_int_equal(kraw_request(&a, session, (uint16_t)(100 + k), cases[k].uid, NULL, 0), 0);
        assert_int_equal(raw_next(&a, 1000, &h, &e), 1);
        assert_int_equal(h.message_id, 100 + k);
        assert_int_equal(kortex_header_uid(&h), cases[k].uid);
        assert_int_equal(h.sub_error, cases[k].sub);
        assert_int_equal(h.error_code, cases[k].sub ? KORTEX_ERR_PROTOCOL_CLIENT : 0);
    }
    assert_int_equal(g_arm.n_stop, stops + 1);
    /* CloseSession: answered, then the session is gone (INVALID_SESSION). */
    assert_int_equal(kraw_request(&a, session, 200, KORTEX_UID_CLOSE_SESSION, NULL, 0), 0);
    assert_int_equal(raw_next(&a, 1000, &h, &e), 1);
    assert_int_equal(h.error_code, 0);
    assert_int_equal(kraw_request(&a, session, 201, KORTEX_UID_KEEP_ALIVE, NULL, 0), 0);
    assert_int_equal(raw_next(&a, 1000, &h, &e), 1);
    assert_int_equal(h.sub_error, KORTEX_SUB_INVALID_SESSION);
    /* The connection stays open past the login timeout (as on the arm: the client
     * gets INVALID_SESSION, not a closed socket), and logs in again on it. */
    assert_int_equal(raw_next(&a, (int)KORTEX_SERVER_LOGIN_TIMEOUT_MS + 200, &h, &e), -1);
    assert_int_equal(kraw_request(&a, session, 202, KORTEX_UID_KEEP_ALIVE, NULL, 0), 0);
    assert_int_equal(raw_next(&a, 1000, &h, &e), 1);
    assert_int_equal(h.sub_error, KORTEX_SUB_INVALID_SESSION);
    assert_true(raw_login(&a, 203) != session);
    kraw_close(&a);
    for (int i = 0; i < 5; i++) karm_step(&g_arm, 1);
}

/* session_inactivity_timeout: a session quiet for that long closes on its own (its
 * motion stopped: on_inactivity), the connection stays and answers INVALID_SESSION. */
static void test_session_timeout_closes_the_session(void **state)
{
    kraw_t a;
    kortex_header_t h;
    kortex_error_t e;
    kortex_session_info_t si = { "admin", "admin", 1000, 5000 };
    uint8_t pl[256];
    (void)state;
    assert_int_equal(kraw_open(&a, kortex_server_port(g_arm.srv)), 0);
    int n = kortex_enc_session_info(&si, pl, sizeof pl);
    assert_int_equal(kraw_request(&a, 0, 1, KORTEX_UID_CREATE_SESSION, pl, n), 0);
    assert_int_equal(raw_next(&a, 1000, &h, &e), 1);
    assert_int_equal(h.error_code, 0);
    uint16_t session = h.session_id;
    int n0 = g_arm.n_inactivity;
    int64_t t0 = karm_now_us();
    assert_int_equal(raw_next(&a, 1300, &h, &e), -1); /* nothing sent to a quiet client */
    assert_int_equal(g_arm.n_inactivity, n0 + 1);
    assert_true(g_arm.inactivity_us - t0 >= 950000 && g_arm.inactivity_us - t0 < 1250000);
    assert_int_equal(kraw_request(&a, session, 2, KORTEX_UID_KEEP_ALIVE, NULL, 0), 0);
    assert_int_equal(raw_next(&a, 1000, &h, &e), 1);
    assert_int_equal(h.sub_error, KORTEX_SUB_INVALID_SESSION);
    kraw_close(&a);
}

#define TESTS(X)                               \
    X(test_refused_connection_gets_an_error)   \
    X(test_socket_without_session_times_out)   \
    X(test_every_readable_header_is_answered)  \
    X(test_dispatch_table_routes)              \
    X(test_session_timeout_closes_the_session)
DUET_TEST_MAIN_FIXTURES(TESTS, NULL, NULL, setup, teardown)
