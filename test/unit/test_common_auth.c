/* auth: sealed messages open only with the cell's key, from the channel's allowed
 * sender, once; a restarted sender is taken at once; key files that others can read
 * are refused. The tag is checked against libsodium's one-shot HMAC-SHA-512-256 over
 * the bytes auth.h names (a second computation of the same definition). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <sodium.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

#include "common/auth.h"
#include "harness/harness.h"
#include "harness/test_main.h"

static const uint8_t KEY[AUTH_KEY_BYTES] = "0123456789abcdef0123456789abcde";

static int sealed(auth_t *tx, const char *ch, uint8_t *buf, const char *text)
{
    int n = (int)strlen(text);
    memcpy(buf, text, (size_t)n);
    return auth_seal(tx, ch, buf, n, 256);
}

static void test_round_trip_and_tag(void **st)
{
    (void)st;
    auth_t tx = {0}, rx = {0};
    auth_set_key(&tx, KEY);
    auth_set_key(&rx, KEY);
    auth_set_self(&tx, AUTH_SENDER_CONTROL, 1000);
    uint8_t buf[256];
    int n = sealed(&tx, "ARM_TWIST_LEFT", buf, "twist bytes");
    assert_int_equal(n, 11 + AUTH_TRAILER_BYTES);
    /* The tag is HMAC-SHA-512-256 over len(channel) | channel | encoding | header. */
    uint8_t msg[300], tag[32];
    msg[0] = 14;
    memcpy(msg + 1, "ARM_TWIST_LEFT", 14);
    memcpy(msg + 15, buf, (size_t)(n - 32));
    crypto_auth_hmacsha512256(tag, msg, (unsigned long long)(15 + n - 32), KEY);
    assert_memory_equal(tag, buf + n - 32, 32);
    int len = 0;
    auth_sender_t who = AUTH_SENDER_NONE;
    assert_int_equal(auth_open(&rx, "ARM_TWIST_LEFT", buf, n, &len, &who), AUTH_OK);
    assert_int_equal(len, 11);
    assert_int_equal(who, AUTH_SENDER_CONTROL);
}

static void test_refusals(void **st)
{
    (void)st;
    auth_t tx = {0}, rx = {0}, other = {0};
    auth_set_key(&tx, KEY);
    auth_set_key(&rx, KEY);
    uint8_t k2[AUTH_KEY_BYTES] = {1};
    auth_set_key(&other, k2);
    auth_set_self(&tx, AUTH_SENDER_CONTROL, 1000);
    auth_set_self(&other, AUTH_SENDER_CONTROL, 1000);
    uint8_t buf[256], copy[256];
    int len;
    auth_sender_t who;
    /* Plain, truncated, wrong key, altered byte, other channel, wrong sender. */
    assert_int_equal(auth_open(&rx, "ARM_TWIST_LEFT", (const uint8_t *)"plain", 5, &len, &who), AUTH_REJ_UNSEALED);
    int n = sealed(&tx, "ARM_TWIST_LEFT", buf, "twist");
    assert_int_equal(auth_open(&rx, "ARM_TWIST_LEFT", buf, n - 1, &len, &who), AUTH_REJ_UNSEALED);
    int m = sealed(&other, "ARM_TWIST_LEFT", copy, "twist");
    assert_int_equal(auth_open(&rx, "ARM_TWIST_LEFT", copy, m, &len, &who), AUTH_REJ_TAG);
    memcpy(copy, buf, (size_t)n);
    copy[2] ^= 1;
    assert_int_equal(auth_open(&rx, "ARM_TWIST_LEFT", copy, n, &len, &who), AUTH_REJ_TAG);
    assert_int_equal(auth_open(&rx, "ARM_TWIST_RIGHT", buf, n, &len, &who), AUTH_REJ_TAG);
    int s = sealed(&tx, "ARM_STATE_LEFT", copy, "state");   /* the planner is no driver */
    assert_int_equal(auth_open(&rx, "ARM_STATE_LEFT", copy, s, &len, &who), AUTH_REJ_SENDER);
    /* Taken once; the same bytes again, or an older message, are replays. */
    assert_int_equal(auth_open(&rx, "ARM_TWIST_LEFT", buf, n, &len, &who), AUTH_OK);
    assert_int_equal(auth_open(&rx, "ARM_TWIST_LEFT", buf, n, &len, &who), AUTH_REJ_REPLAY);
    int n2 = sealed(&tx, "ARM_TWIST_LEFT", copy, "twist 2");
    assert_int_equal(auth_open(&rx, "ARM_TWIST_LEFT", copy, n2, &len, &who), AUTH_OK);
    assert_int_equal(auth_open(&rx, "ARM_TWIST_LEFT", buf, n, &len, &who), AUTH_REJ_REPLAY);
    /* A restarted sender (later boot, seq from 1 again) is taken at once; a message of
     * its previous life is then a replay. */
    auth_t restarted = {0};
    auth_set_key(&restarted, KEY);
    auth_set_self(&restarted, AUTH_SENDER_CONTROL, 2000);
    uint8_t fresh[256];
    int f = sealed(&restarted, "ARM_TWIST_LEFT", fresh, "after restart");
    assert_int_equal(auth_open(&rx, "ARM_TWIST_LEFT", fresh, f, &len, &who), AUTH_OK);
    int old = sealed(&tx, "ARM_TWIST_LEFT", copy, "old life");
    assert_int_equal(auth_open(&rx, "ARM_TWIST_LEFT", copy, old, &len, &who), AUTH_REJ_REPLAY);
    assert_int_equal(rx.rejected[AUTH_REJ_REPLAY], 3);
    assert_int_equal(rx.rejected[AUTH_REJ_TAG], 3);
    assert_int_equal(rx.rejected[AUTH_REJ_SENDER], 1);
    assert_int_equal(rx.rejected[AUTH_REJ_UNSEALED], 2);
    /* No room for the trailer, no key. */
    auth_t none = {0};
    assert_int_equal(auth_seal(&none, "OPERATOR", buf, 4, 256), -1);
    assert_int_equal(auth_seal(&tx, "OPERATOR", buf, 4, 4 + AUTH_TRAILER_BYTES - 1), -1);
}

static void test_channel_senders(void **st)
{
    (void)st;
    assert_true(auth_allowed("ARM_STATE_LEFT", AUTH_SENDER_KORTEX_LEFT));
    assert_false(auth_allowed("ARM_STATE_LEFT", AUTH_SENDER_KORTEX_RIGHT));
    assert_true(auth_allowed("ARM_TWIST_RIGHT", AUTH_SENDER_CONTROL));
    assert_false(auth_allowed("ARM_TWIST_RIGHT", AUTH_SENDER_OPERATOR));
    assert_true(auth_allowed("ARM_ACTION_LEFT", AUTH_SENDER_OPERATOR));
    assert_true(auth_allowed("DETECTIONS", AUTH_SENDER_DETECTOR));
    assert_false(auth_allowed("DETECTIONS", AUTH_SENDER_CONTROL));
    assert_true(auth_allowed("OPERATOR", AUTH_SENDER_OPERATOR));
    assert_false(auth_allowed("OPERATOR", AUTH_SENDER_CONTROL));
    assert_false(auth_allowed("CAMERA", AUTH_SENDER_DETECTOR));
}

static void test_key_files(void **st)
{
    (void)st;
    char path[512], err[256];
    auth_t a = {0};
    snprintf(path, sizeof path, "%s/bus.key", harness_tmpdir());
    assert_int_equal(auth_load_key(&a, path, err, sizeof err), -1);
    assert_non_null(strstr(err, "No such file"));
    assert_int_equal(harness_write_file(path, "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f\n", 0644), 0);
    assert_int_equal(auth_load_key(&a, path, err, sizeof err), -1);
    assert_non_null(strstr(err, "chmod 600"));
    chmod(path, 0600);
    assert_int_equal(auth_load_key(&a, path, err, sizeof err), 0);
    assert_int_equal(a.key[0], 0x00);
    assert_int_equal(a.key[31], 0x1f);
    assert_int_equal(harness_write_file(path, "too short\n", 0600), 0);
    assert_int_equal(auth_load_key(&a, path, err, sizeof err), -1);
    assert_non_null(strstr(err, "64 hex digits"));
}

#define TESTS(X)               \
    X(test_round_trip_and_tag) \
    X(test_refusals)           \
    X(test_channel_senders)    \
    X(test_key_files)
DUET_TEST_MAIN(TESTS)
