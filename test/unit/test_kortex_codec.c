/* kortex_codec: the protocol doc's worked CreateSession frame byte for byte, header
 * bit fields, round trips of every message, stream reassembly, and rejection of bad
 * input (bad magic, oversized lengths, truncation, malformed protobuf). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "kortex/kortex_codec.h"
#include "harness/test_main.h"

/* Encodes *in as the message kortex_<msg>_t, decodes the bytes into *out (of the same
 * type) and checks that the encoder wrote something that fits a frame and the two
 * structs are equal byte for byte. */
#define ROUND_TRIP(msg, in, out)                                                    \
    do {                                                                            \
        uint8_t rt_buf_[KORTEX_MSG_MAX];                                            \
        int rt_n_ = kortex_enc_##msg((in), rt_buf_, sizeof rt_buf_);                \
        assert_true(rt_n_ > 0 && rt_n_ < KORTEX_MSG_MAX);                           \
        assert_int_equal(kortex_dec_##msg(rt_buf_, (size_t)rt_n_, (out)), 0);       \
        assert_memory_equal((in), (out), sizeof *(in));                             \
    } while (0)

/* kortex-protocol.md, "Worked example": CreateSession(admin, admin, 10000, 2000). */
static const char *const k_golden_hex =
    "07784574526F4B07" "0000002C"
    "0A14" "0D00000011" "1501000000" "1D01000110" "2514000000"
    "1214" "0A0561646D696E" "10904E" "1A0561646D696E" "20D00F";

static size_t from_hex(const char *hex, uint8_t *out)
{
    size_t n = 0;
    for (; hex[0] && hex[1]; hex += 2) {
        unsigned v;
        sscanf(hex, "%2x", &v);
        out[n++] = (uint8_t)v;
    }
    return n;
}

static void test_golden_create_session(void **state)
{
    uint8_t want[128], pl[128], got[128];
    size_t wn = from_hex(k_golden_hex, want);
    kortex_session_info_t si;
    kortex_header_t h;
    int n, m;
    (void)state;
    memset(&si, 0, sizeof si);
    strcpy(si.username, "admin");
    strcpy(si.password, "admin");
    si.session_inactivity_timeout_ms = 10000;
    si.connection_inactivity_timeout_ms = 2000;
    n = kortex_enc_session_info(&si, pl, sizeof pl);
    assert_int_equal(n, 20);
    h = kortex_header_make(KORTEX_FRAME_REQUEST, 0, 1, KORTEX_UID_CREATE_SESSION);
    m = kortex_frame_encode(&h, pl, (size_t)n, got, sizeof got);
    assert_int_equal(m, (int)wn);
    assert_memory_equal(got, want, wn);

    /* And back. */
    {
        uint32_t flen;
        kortex_frame_t f;
        kortex_session_info_t back;
        assert_int_equal(kortex_prefix_decode(want, &flen), 0);
        assert_int_equal(flen, 0x2C);
        assert_int_equal(kortex_frame_decode(want + 12, flen, &f), 0);
        assert_int_equal(f.h.version, 1);
        assert_int_equal(f.h.frame_type, KORTEX_FRAME_REQUEST);
        assert_int_equal(f.h.session_id, 0);
        assert_int_equal(f.h.message_id, 1);
        assert_int_equal(kortex_header_uid(&f.h), KORTEX_UID_CREATE_SESSION);
        assert_int_equal(f.payload_len, 20);
        assert_int_equal(kortex_dec_session_info(f.payload, f.payload_len, &back), 0);
        assert_string_equal(back.username, "admin");
        assert_string_equal(back.password, "admin");
        assert_int_equal(back.session_inactivity_timeout_ms, 10000);
        assert_int_equal(back.connection_inactivity_timeout_ms, 2000);
    }
    /* Too small an output buffer is refused, never overrun. */
    assert_int_equal(kortex_frame_encode(&h, pl, (size_t)n, got, wn - 1), KORTEX_E_NOSPACE);
}

static void test_header_bits(void **state)
{
    /* Table-driven: each field at its extremes lands in its own bits only. */
    static const struct { kortex_header_t h; uint32_t w[4]; } cases[] = {
        { { 1, 3, 0, 0, 0, 0x1234, 0xBEEF, 1, 2, 0x79, 5 },
          { 0x13000000u, 0x1234BEEFu, 0x10020079u, 5u } },
        { { 15, 15, 255, 15, 0xFFF, 0xFFFF, 0xFFFF, 15, 0xFFF, 0xFFFF, 0xFFFFFF },
          { 0xFFFFFFFFu, 0xFFFFFFFFu, 0xFFFFFFFFu, 0x00FFFFFFu } },
        { { 1, 3, 7, 3, 22, 9, 10, 1, 2, 0x88, 0 },
          { 0x13073016u, 0x0009000Au, 0x10020088u, 0u } },
    };
    size_t i;
    (void)state;
    for (i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        uint32_t w[4];
        kortex_header_t back;
        memset(&back, 0, sizeof back); /* padding, for the memory comparison */
        kortex_header_pack(&cases[i].h, w);
        assert_memory_equal(w, cases[i].w, sizeof w);
        kortex_header_unpack(w, &back);
        assert_memory_equal(&back, &cases[i].h, sizeof back);
    }
    /* Out-of-range values are masked, never spill into a neighbour. */
    {
        kortex_header_t h = kortex_header_make(KORTEX_FRAME_RESPONSE, 0, 0, 0x20079);
        uint32_t w[4];
        h.sub_error = 0xF016; /* 16 bits into a 12-bit field */
        kortex_header_pack(&h, w);
        assert_int_equal(w[0], 0x13000016u);
    }
}

/* Commands: twist, gripper, joint angles and speeds. */
static void test_message_round_trips(void **state)
{
    uint8_t buf[KORTEX_MSG_MAX];
    int i;
    (void)state;
    {
        kortex_twist_command_t a, b;
        memset(&a, 0, sizeof a);
        a.reference_frame = KORTEX_REF_FRAME_BASE;
        a.linear[0] = 0.1f; a.linear[1] = -0.2f; a.linear[2] = 0.3f;
        a.angular[0] = 10.f; a.angular[1] = -20.f; a.angular[2] = 45.f;
        ROUND_TRIP(twist_command, &a, &b);
    }
    {
        kortex_gripper_command_t a, b;
        memset(&a, 0, sizeof a);
        a.mode = KORTEX_GRIPPER_POSITION;
        a.gripper.n = 1;
        a.gripper.finger[0].finger_identifier = 1;
        a.gripper.finger[0].value = 0.75f;
        ROUND_TRIP(gripper_command, &a, &b);
    }
    {
        kortex_joint_angles_t a, b;
        memset(&a, 0, sizeof a);
        a.n = 6;
        for (i = 0; i < 6; i++) { a.joint[i].joint_identifier = (uint32_t)i; a.joint[i].value = 30.f * (float)i; }
        ROUND_TRIP(joint_angles, &a, &b);
        a.n = KORTEX_MAX_JOINTS + 1;
        assert_int_equal(kortex_enc_joint_angles(&a, buf, sizeof buf), KORTEX_E_ARG);
    }
    {
        kortex_joint_speeds_t a, b;
        memset(&a, 0, sizeof a);
        a.n = 6;
        for (i = 0; i < 6; i++) { a.joint[i].joint_identifier = (uint32_t)i; a.joint[i].value = -5.f * (float)(i + 1); }
        ROUND_TRIP(joint_speeds, &a, &b);
    }
}

/* Readings and events: pose, actions, notifications, errors. */
static void test_message_round_trips_readings(void **state)
{
    (void)state;
    {
        kortex_pose_t a = { 0.4f, 0.2f, 0.45f, 90.5f, -0.9f, 150.f }, b;
        ROUND_TRIP(pose, &a, &b);
    }
    {
        kortex_action_list_t *a = calloc(1, sizeof *a), *b = calloc(1, sizeof *b);
        a->n = 3;
        strcpy(a->action[0].name, "Home");
        a->action[0].handle.identifier = 2;
        a->action[0].handle.action_type = KORTEX_ACTION_REACH_JOINT_ANGLES;
        a->action[0].handle.permission = 7;
        strcpy(a->action[1].name, "Retract");
        strcpy(a->action[2].name, "Zero");
        ROUND_TRIP(action_list, a, b);
        free(a);
        free(b);
    }
    {
        kortex_action_notification_t a, b;
        memset(&a, 0, sizeof a);
        a.action_event = KORTEX_ACTION_END;
        a.handle.identifier = 2;
        ROUND_TRIP(action_notification, &a, &b);
    }
    {
        kortex_error_t a, b;
        memset(&a, 0, sizeof a);
        a.code = KORTEX_ERR_DEVICE;
        a.sub_code = KORTEX_SUB_ROBOT_IN_FAULT;
        strcpy(a.text, "robot in fault");
        ROUND_TRIP(error, &a, &b);
    }
}

/* Feedback (the largest message), one-u32 messages and Empty. */
static void test_message_round_trips_feedback(void **state)
{
    uint8_t buf[KORTEX_MSG_MAX];
    int n, i;
    (void)state;
    {
        kortex_feedback_t *a = calloc(1, sizeof *a), *b = calloc(1, sizeof *b);
        a->frame_id = 42;
        a->base.active_state = KORTEX_ARMSTATE_SERVOING_READY;
        for (i = 0; i < 6; i++) {
            a->base.tool_pose[i] = 0.1f * (float)(i + 1);
            a->base.tool_twist[i] = -0.2f * (float)(i + 1);
            a->base.commanded_tool_pose[i] = 0.3f * (float)i;
        }
        a->base.fault_bank_a = 0x80000001u;
        a->n_actuators = 6;
        for (i = 0; i < 6; i++) {
            a->actuator[i].position = 359.5f - (float)i;
            a->actuator[i].velocity = (float)i;
            a->actuator[i].fault_bank_a = (uint32_t)i;
            a->actuator[i].command_id = 0xFFFFFFFFu;
        }
        a->has_gripper = 1;
        a->gripper_position = 55.f;
        ROUND_TRIP(feedback, a, b);
        free(a);
        free(b);
    }
    {
        uint32_t v = 0;
        n = kortex_enc_u32_msg(KORTEX_MSG_NOTIFICATION_HANDLE, 77, buf, sizeof buf);
        assert_int_equal(kortex_dec_u32_msg(KORTEX_MSG_NOTIFICATION_HANDLE, buf, (size_t)n, &v), 0);
        assert_int_equal(v, 77);
        assert_int_equal(kortex_enc_u32_msg(99, 1, buf, sizeof buf), KORTEX_E_ARG);
    }
    /* Proto3: an empty payload is a valid message with every field zero. */
    {
        kortex_twist_command_t t;
        assert_int_equal(kortex_dec_twist_command(NULL, 0, &t), 0);
        assert_true(t.linear[0] == 0.f && t.reference_frame == 0);
        assert_int_equal(kortex_dec_empty(NULL, 0), 0);
    }
}

/* More fingers than KORTEX_MAX_FINGERS (4): a GripperCommand or Gripper carrying 5 is
 * refused (malformed), never copied past finger[]; exactly 4 decode; encoding 5 or a
 * negative count is refused. Wire bytes by hand (kortex.proto: Finger { uint32 id = 1;
 * float value = 2; }, Gripper { repeated Finger finger = 1; }, GripperCommand { mode = 1;
 * Gripper gripper = 2; duration = 3; }). */
static size_t gripper_wire(int n_fingers, int wrap_in_command, uint8_t *buf)
{
    uint8_t g[128];
    size_t k = 0, n = 0;
    for (int i = 0; i < n_fingers; i++) {
        g[k++] = 0x0A; g[k++] = 7;                  /* finger, 7 bytes */
        g[k++] = 0x08; g[k++] = (uint8_t)(i + 1);   /* finger_identifier */
        g[k++] = 0x15;                              /* value: float 0.5 */
        g[k++] = 0x00; g[k++] = 0x00; g[k++] = 0x00; g[k++] = 0x3F;
    }
    if (!wrap_in_command) {
        memcpy(buf, g, k);
        return k;
    }
    buf[n++] = 0x08; buf[n++] = 3;                  /* mode */
    buf[n++] = 0x12; buf[n++] = (uint8_t)k;         /* gripper */
    memcpy(buf + n, g, k);
    return n + k;
}

static void test_too_many_fingers(void **state)
{
    uint8_t buf[256];
    size_t n;
    (void)state;
    {
        kortex_gripper_command_t c;
        memset(&c, 0x5A, sizeof c);
        n = gripper_wire(KORTEX_MAX_FINGERS, 1, buf);
        assert_int_equal(kortex_dec_gripper_command(buf, n, &c), 0);
        assert_int_equal(c.gripper.n, KORTEX_MAX_FINGERS);
        assert_int_equal(c.mode, 3);
        assert_int_equal(c.gripper.finger[3].finger_identifier, 4);
        assert_true(c.gripper.finger[3].value == 0.5f);
        n = gripper_wire(KORTEX_MAX_FINGERS + 1, 1, buf);
        assert_int_equal(kortex_dec_gripper_command(buf, n, &c), KORTEX_E_MALFORMED);
    }
    {
        kortex_gripper_t g;
        n = gripper_wire(KORTEX_MAX_FINGERS, 0, buf);
        assert_int_equal(kortex_dec_gripper(buf, n, &g), 0);
        assert_int_equal(g.n, KORTEX_MAX_FINGERS);
        n = gripper_wire(KORTEX_MAX_FINGERS + 1, 0, buf);
        assert_int_equal(kortex_dec_gripper(buf, n, &g), KORTEX_E_MALFORMED);
    }
    {
        kortex_gripper_command_t c;
        memset(&c, 0, sizeof c);
        c.gripper.n = KORTEX_MAX_FINGERS + 1;
        assert_int_equal(kortex_enc_gripper_command(&c, buf, sizeof buf), KORTEX_E_ARG);
        c.gripper.n = -1;
        assert_int_equal(kortex_enc_gripper_command(&c, buf, sizeof buf), KORTEX_E_ARG);
        c.gripper.n = KORTEX_MAX_FINGERS;
        assert_true(kortex_enc_gripper_command(&c, buf, sizeof buf) > 0);
    }
}

static void test_malformed_payloads(void **state)
{
    /* Truncated varint, length beyond the end, bad wire type, field number 0. */
    static const struct { const char *hex; } bad[] = {
        { "08" }, { "0880" }, { "12FF01" }, { "120541" }, { "0F" }, { "00" },
        { "0A0212" }, { "12021201" }, { "FFFFFFFFFFFFFFFFFFFF01" },
    };
    size_t i;
    (void)state;
    for (i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        uint8_t b[64];
        size_t n = from_hex(bad[i].hex, b);
        kortex_twist_command_t t;
        kortex_feedback_t fb;
        kortex_gripper_command_t g;
        kortex_frame_t f;
        /* Every one is refused by every decoder (none of them is a valid prefix of
         * a message: the nested ones break inside a submessage or on a wire type
         * that does not match the field). */
        assert_int_equal(kortex_dec_twist_command(b, n, &t), KORTEX_E_MALFORMED);
        assert_int_equal(kortex_dec_feedback(b, n, &fb), KORTEX_E_MALFORMED);
        assert_int_equal(kortex_dec_gripper_command(b, n, &g), KORTEX_E_MALFORMED);
        assert_int_equal(kortex_frame_decode(b, n, &f), KORTEX_E_MALFORMED);
    }
    /* More repeated entries than the struct holds: rejected, not truncated silently. */
    {
        uint8_t buf[512];
        size_t n = 0;
        int k;
        kortex_joint_angles_t ja;
        for (k = 0; k < KORTEX_MAX_JOINTS + 2; k++) {
            buf[n++] = 0x0A; buf[n++] = 0x02; buf[n++] = 0x08; buf[n++] = (uint8_t)k;
        }
        assert_int_equal(kortex_dec_joint_angles(buf, n, &ja), KORTEX_E_MALFORMED);
    }
    /* A payload_info length that disagrees with the payload. */
    {
        uint8_t fr[128];
        kortex_header_t h = kortex_header_make(KORTEX_FRAME_REQUEST, 0, 1, KORTEX_UID_STOP);
        kortex_frame_t f;
        int n = kortex_frame_encode(&h, (const uint8_t *)"\x08\x01", 2, fr, sizeof fr);
        assert_true(n > 0);
        /* payload_info is the 4 bytes after the 0x25 key at offset 12+2+15. */
        assert_int_equal(fr[12 + 2 + 15], 0x25);
        fr[12 + 2 + 16] = 3;
        assert_int_equal(kortex_frame_decode(fr + 12, (size_t)n - 12, &f), KORTEX_E_MALFORMED);
        fr[12 + 2 + 16] = 0; /* unset: tolerated, the real length is reported */
        assert_int_equal(kortex_frame_decode(fr + 12, (size_t)n - 12, &f), 0);
        assert_int_equal(f.h.payload_len, 2);
        fr[12 + 2 + 16] = 2;
        assert_int_equal(kortex_frame_decode(fr + 12, (size_t)n - 12, &f), 0);
        /* Version 2 is refused. */
        fr[12 + 2 + 4] = 0x21;
        assert_int_equal(kortex_frame_decode(fr + 12, (size_t)n - 12, &f), KORTEX_E_VERSION);
    }
}

/* A fixed32 (wire type 5) or fixed64 (wire type 1) field cut short at the end of a
 * Frame: the hand-written Frame parser must refuse it, not step past the end. The
 * same bytes complete are an unknown field and accepted (proto3 skips them). */
static void test_truncated_fixed_fields(void **state)
{
    static const struct { const char *tail; int want; } cases[] = {
        { "1D", KORTEX_E_MALFORMED },                 /* field 3, fixed32, no bytes */
        { "1D010203", KORTEX_E_MALFORMED },           /* fixed32, 3 of 4 bytes */
        { "1D01020304", 0 },                          /* fixed32 complete */
        { "19", KORTEX_E_MALFORMED },                 /* field 3, fixed64, no bytes */
        { "1901020304050607", KORTEX_E_MALFORMED },   /* fixed64, 7 of 8 bytes */
        { "190102030405060708", 0 },                  /* fixed64 complete */
    };
    uint8_t fr[128];
    kortex_header_t h = kortex_header_make(KORTEX_FRAME_REQUEST, 5, 9, KORTEX_UID_STOP);
    int n = kortex_frame_encode(&h, NULL, 0, fr, sizeof fr);
    size_t i;
    (void)state;
    assert_true(n > KORTEX_PREFIX_LEN);
    for (i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        uint8_t b[160];
        size_t body = (size_t)n - KORTEX_PREFIX_LEN, m;
        kortex_frame_t f;
        memcpy(b, fr + KORTEX_PREFIX_LEN, body);
        m = from_hex(cases[i].tail, b + body);
        assert_int_equal(kortex_frame_decode(b, body + m, &f), cases[i].want);
        if (cases[i].want == 0) {
            assert_int_equal(f.h.session_id, 5);
            assert_int_equal(f.h.message_id, 9);
            assert_int_equal(kortex_header_uid(&f.h), KORTEX_UID_STOP);
            assert_int_equal(f.payload_len, 0);
        }
    }
    /* Inside the Header (parsed by protobuf-c): frame_info with 3 of its 4 bytes. */
    {
        uint8_t b[] = { 0x0A, 0x04, 0x0D, 0x00, 0x00, 0x11 };
        kortex_frame_t f;
        assert_int_equal(kortex_frame_decode(b, sizeof b, &f), KORTEX_E_MALFORMED);
    }
    /* And in a payload: Feedback.frame_id (fixed32) cut short. */
    {
        uint8_t b[] = { 0x0D, 0x01, 0x02 };
        kortex_feedback_t fb;
        assert_int_equal(kortex_dec_feedback(b, sizeof b, &fb), KORTEX_E_MALFORMED);
    }
}

static void test_stream(void **state)
{
    uint8_t one[128], many[4096];
    size_t wn = from_hex(k_golden_hex, one), total = 0;
    kortex_stream_t *s = kortex_stream_create();
    kortex_frame_t f;
    int i, got = 0;
    (void)state;
    assert_non_null(s);
    for (i = 0; i < 10; i++) { memcpy(many + total, one, wn); total += wn; }
    /* Byte by byte: a frame appears exactly when its last byte arrives. */
    for (i = 0; i < (int)total; i++) {
        int rc;
        assert_int_equal(kortex_stream_feed(s, many + i, 1), 1);
        while ((rc = kortex_stream_next(s, &f)) == 1) {
            got++;
            assert_int_equal(f.payload_len, 20);
            assert_int_equal((i + 1) % (int)wn, 0);
        }
        assert_int_equal(rc, 0);
    }
    assert_int_equal(got, 10);

    /* Bad magic: detected from the first wrong byte. */
    kortex_stream_reset(s);
    assert_int_equal(kortex_stream_feed(s, (const uint8_t *)"\x07\x78\x46", 3), 3);
    assert_int_equal(kortex_stream_next(s, &f), KORTEX_E_MAGIC);

    /* Length over 1 MiB: refused before any of it is buffered. */
    {
        uint8_t p[12];
        memcpy(p, kortex_magic, 8);
        p[8] = 0x00; p[9] = 0x10; p[10] = 0x00; p[11] = 0x01; /* 1 MiB + 1 */
        kortex_stream_reset(s);
        kortex_stream_feed(s, p, 12);
        assert_int_equal(kortex_stream_next(s, &f), KORTEX_E_TOOLONG);
        p[11] = 0x00; /* exactly 1 MiB: acceptable length, just incomplete */
        kortex_stream_reset(s);
        kortex_stream_feed(s, p, 12);
        assert_int_equal(kortex_stream_next(s, &f), 0);
    }
    /* A malformed frame between two good ones is dropped; the stream stays in sync. */
    {
        uint8_t junk[16];
        memcpy(junk, kortex_magic, 8);
        junk[8] = 0; junk[9] = 0; junk[10] = 0; junk[11] = 3;
        junk[12] = 0x0A; junk[13] = 0x05; junk[14] = 0x0D; /* header length past the end */
        kortex_stream_reset(s);
        kortex_stream_feed(s, one, wn);
        kortex_stream_feed(s, junk, 15);
        kortex_stream_feed(s, one, wn);
        assert_int_equal(kortex_stream_next(s, &f), 1);
        assert_int_equal(kortex_stream_next(s, &f), KORTEX_E_MALFORMED);
        assert_int_equal(kortex_stream_next(s, &f), 1);
        assert_int_equal(kortex_stream_next(s, &f), 0);
    }
    /* Truncated: a frame cut short never comes out. */
    kortex_stream_reset(s);
    kortex_stream_feed(s, one, wn - 1);
    assert_int_equal(kortex_stream_next(s, &f), 0);
    kortex_stream_destroy(s);
    kortex_stream_destroy(NULL);
}

static void test_names(void **state)
{
    (void)state;
    assert_string_equal(kortex_sub_code_name(KORTEX_SUB_INVALID_PASSWORD), "INVALID_PASSWORD");
    assert_string_equal(kortex_sub_code_name(KORTEX_SUB_ROBOT_IN_FAULT), "ROBOT_IN_FAULT");
    assert_string_equal(kortex_uid_name(KORTEX_UID_SEND_TWIST_COMMAND), "SendTwistCommand");
    assert_null(kortex_uid_name(0x7FFFFFFF));
}

#define TESTS(X)                         \
    X(test_golden_create_session)        \
    X(test_header_bits)                  \
    X(test_message_round_trips)          \
    X(test_message_round_trips_readings) \
    X(test_message_round_trips_feedback) \
    X(test_malformed_payloads)           \
    X(test_truncated_fixed_fields)       \
    X(test_too_many_fingers)             \
    X(test_stream)                       \
    X(test_names)
DUET_TEST_MAIN(TESTS)
