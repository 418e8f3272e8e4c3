/* auth: see auth.h. */
#include "common/auth.h"

#include <errno.h>
#include <fcntl.h>
#include <sodium.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static const uint8_t k_magic[4] = { 'D', 'U', 'A', '1' };
static const char *const k_verdicts[] = { "ok", "unsealed", "bad tag", "wrong sender", "replay" };
static const char *const k_senders[] = { "none", "duet-control", "duet-kortex-left", "duet-kortex-right",
                                         "duet-detector", "duet-ctl" };

const char *auth_verdict_name(auth_verdict_t v) { return v >= 0 && v < AUTH_REJ_NKINDS ? k_verdicts[v] : "?"; }
const char *auth_sender_name(auth_sender_t s) { return s >= 0 && s < AUTH_SENDER_COUNT ? k_senders[s] : "?"; }

static void put64(uint8_t *b, int64_t v)
{
    for (int i = 0; i < 8; i++)
        b[i] = (uint8_t)((uint64_t)v >> (56 - 8 * i));
}

static int64_t get64(const uint8_t *b)
{
    uint64_t v = 0;
    for (int i = 0; i < 8; i++)
        v = v << 8 | b[i];
    return (int64_t)v;
}

static int hexval(int c)
{
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
}

int auth_load_key(auth_t *a, const char *path, char *err, int err_len)
{
    int fd = open(path, O_RDONLY | O_CLOEXEC);
    struct stat st;
    if (fd < 0 || fstat(fd, &st) != 0) {
        snprintf(err, (size_t)err_len, "bus key %s: %s (create it: tools/install.sh does, or "
                 "'head -c 32 /dev/urandom | xxd -p -c 64 > FILE; chmod 600 FILE')", path, strerror(errno));
        if (fd >= 0)
            close(fd);
        return -1;
    }
    if (st.st_mode & (S_IRWXG | S_IRWXO)) {
        close(fd);
        snprintf(err, (size_t)err_len, "bus key %s: readable by others (mode %03o); run 'chmod 600 %s'", path,
                 (unsigned)(st.st_mode & 0777), path);
        return -1;
    }
    char text[160];
    ssize_t n = read(fd, text, sizeof text);
    close(fd);
    int ok = 0;
    if (n == AUTH_KEY_BYTES) {
        memcpy(a->key, text, AUTH_KEY_BYTES);
        ok = 1;
    } else if (n >= 2 * AUTH_KEY_BYTES) {
        ok = 1;
        for (int i = 0; i < AUTH_KEY_BYTES && ok; i++) {
            int hi = hexval(text[2 * i]), lo = hexval(text[2 * i + 1]);
            ok = hi >= 0 && lo >= 0;
            a->key[i] = (uint8_t)(hi << 4 | lo);
        }
        for (ssize_t i = 2 * AUTH_KEY_BYTES; i < n && ok; i++)
            ok = text[i] == '\n' || text[i] == '\r' || text[i] == ' ';
    }
    if (!ok) {
        snprintf(err, (size_t)err_len, "bus key %s: expected 32 bytes or 64 hex digits", path);
        return -1;
    }
    a->have_key = 1;
    return 0;
}

void auth_set_key(auth_t *a, const uint8_t key[AUTH_KEY_BYTES])
{
    memcpy(a->key, key, AUTH_KEY_BYTES);
    a->have_key = 1;
}

void auth_set_self(auth_t *a, auth_sender_t self, int64_t boot_us)
{
    a->self = (uint16_t)self;
    a->boot = boot_us;
    a->seq = 0;
}

/* The tag over channel, the encoding and the trailer's header. */
static void tag_of(const auth_t *a, const char *channel, const uint8_t *buf, int len, uint8_t tag[AUTH_TAG_BYTES])
{
    crypto_auth_hmacsha512256_state st;
    crypto_auth_hmacsha512256_init(&st, a->key, AUTH_KEY_BYTES);
    uint8_t clen = (uint8_t)strnlen(channel, 255);
    crypto_auth_hmacsha512256_update(&st, &clen, 1);
    crypto_auth_hmacsha512256_update(&st, (const uint8_t *)channel, clen);
    crypto_auth_hmacsha512256_update(&st, buf, (unsigned long long)len);
    crypto_auth_hmacsha512256_final(&st, tag);
}

int auth_seal(auth_t *a, const char *channel, uint8_t *buf, int len, int cap)
{
    if (!a->have_key || len < 0 || cap - len < AUTH_TRAILER_BYTES)
        return -1;
    uint8_t *t = buf + len;
    memcpy(t, k_magic, 4);
    t[4] = (uint8_t)(a->self >> 8);
    t[5] = (uint8_t)a->self;
    put64(t + 6, a->boot);
    put64(t + 14, ++a->seq);
    tag_of(a, channel, buf, len + AUTH_TRAILER_BYTES - AUTH_TAG_BYTES, t + 22);
    return len + AUTH_TRAILER_BYTES;
}

static auth_verdict_t refuse(auth_t *a, auth_verdict_t v)
{
    a->rejected[v]++;
    return v;
}

auth_verdict_t auth_open(auth_t *a, const char *channel, const uint8_t *buf, int len,
                         int *payload_len, auth_sender_t *sender)
{
    if (!a->have_key || len < AUTH_TRAILER_BYTES)
        return refuse(a, AUTH_REJ_UNSEALED);
    int n = len - AUTH_TRAILER_BYTES;
    const uint8_t *t = buf + n;
    if (memcmp(t, k_magic, 4) != 0)
        return refuse(a, AUTH_REJ_UNSEALED);
    uint8_t want[AUTH_TAG_BYTES];
    tag_of(a, channel, buf, len - AUTH_TAG_BYTES, want);
    if (sodium_memcmp(want, t + 22, AUTH_TAG_BYTES) != 0)
        return refuse(a, AUTH_REJ_TAG);
    int who = t[4] << 8 | t[5];
    if (who <= AUTH_SENDER_NONE || who >= AUTH_SENDER_COUNT || !auth_allowed(channel, (auth_sender_t)who))
        return refuse(a, AUTH_REJ_SENDER);
    int64_t boot = get64(t + 6), seq = get64(t + 14);
    if (a->peer[who].seen &&
        !(boot > a->peer[who].boot || (boot == a->peer[who].boot && seq > a->peer[who].seq)))
        return refuse(a, AUTH_REJ_REPLAY);
    a->peer[who].boot = boot;
    a->peer[who].seq = seq;
    a->peer[who].seen = 1;
    *payload_len = n;
    *sender = (auth_sender_t)who;
    return AUTH_OK;
}

int auth_allowed(const char *channel, auth_sender_t s)
{
    if (strcmp(channel, "ARM_STATE_LEFT") == 0)
        return s == AUTH_SENDER_KORTEX_LEFT;
    if (strcmp(channel, "ARM_STATE_RIGHT") == 0)
        return s == AUTH_SENDER_KORTEX_RIGHT;
    if (strncmp(channel, "ARM_TWIST_", 10) == 0 || strncmp(channel, "ARM_GRIPPER_", 12) == 0)
        return s == AUTH_SENDER_CONTROL;
    if (strncmp(channel, "ARM_ACTION_", 11) == 0)
        return s == AUTH_SENDER_CONTROL || s == AUTH_SENDER_OPERATOR;
    if (strcmp(channel, "DETECTIONS") == 0)
        return s == AUTH_SENDER_DETECTOR;
    if (strcmp(channel, "OPERATOR") == 0)
        return s == AUTH_SENDER_OPERATOR;
    return 0;
}
