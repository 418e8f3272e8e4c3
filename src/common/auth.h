/* auth: who sent a safety-relevant bus message, and that nobody else did.
 *
 * A sealed message is its LCM encoding followed by a trailer:
 *
 *   "DUA1" | sender (uint16) | boot (int64) | seq (int64) | tag (32 bytes)   big-endian
 *
 * sender is a fixed identity (AUTH_SENDER_*), boot the sender's start time (wall clock,
 * us: a restarted sender has a later one), seq counts the sender's sealed messages, and
 * tag is crypto_auth (HMAC-SHA-512-256, libsodium) under the cell's key over the
 * channel name, the encoding and the trailer before the tag. LCM decoders read their
 * fields and ignore what follows, so lcm-spy, lcm-logger and the Python tools read
 * sealed messages as before.
 *
 * A receiver accepts a message only with a valid tag, from the sender its channel
 * allows (auth_allowed), and newer than the last it took from that sender: the same
 * boot and a larger seq, or a later boot (a restart is taken at once). Replays,
 * duplicates, forgeries and messages from the wrong sender are refused and counted.
 *
 * The key is 32 bytes in a file only its owner can read (64 hex digits, or raw).
 * Pure but for auth_load_key (a file read); no allocation. auth_t is the caller's. */
#ifndef DUET_COMMON_AUTH_H
#define DUET_COMMON_AUTH_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define AUTH_KEY_BYTES 32
#define AUTH_TAG_BYTES 32
#define AUTH_TRAILER_BYTES (4 + 2 + 8 + 8 + AUTH_TAG_BYTES)

typedef enum {
    AUTH_SENDER_NONE = 0,
    AUTH_SENDER_CONTROL = 1,      /* duet-control: twists, gripper, actions */
    AUTH_SENDER_KORTEX_LEFT = 2,  /* duet-kortex --arm left: ARM_STATE_LEFT */
    AUTH_SENDER_KORTEX_RIGHT = 3,
    AUTH_SENDER_DETECTOR = 4,     /* duet-detector: DETECTIONS */
    AUTH_SENDER_OPERATOR = 5,     /* duet-ctl: OPERATOR, ARM_ACTION_* */
    AUTH_SENDER_COUNT = 6
} auth_sender_t;

typedef enum {
    AUTH_OK = 0,
    AUTH_REJ_UNSEALED,    /* no trailer */
    AUTH_REJ_TAG,         /* wrong key or altered bytes */
    AUTH_REJ_SENDER,      /* this sender may not publish on this channel */
    AUTH_REJ_REPLAY,      /* not newer than the last message taken from this sender */
    AUTH_REJ_NKINDS
} auth_verdict_t;

typedef struct {
    uint8_t key[AUTH_KEY_BYTES];
    int have_key;
    uint16_t self;            /* our identity when sealing */
    int64_t boot, seq;        /* ours */
    struct { int64_t boot, seq; int seen; } peer[AUTH_SENDER_COUNT];
    int64_t rejected[AUTH_REJ_NKINDS];
} auth_t;

/* Reads the key. Returns 0, or -1 with a one-line reason and fix in err (missing,
 * readable by others, wrong length). */
int auth_load_key(auth_t *a, const char *path, char *err, int err_len);
/* Uses key bytes directly (tests, benchmarks). */
void auth_set_key(auth_t *a, const uint8_t key[AUTH_KEY_BYTES]);
/* Our identity and boot (wall clock us at start). */
void auth_set_self(auth_t *a, auth_sender_t self, int64_t boot_us);

/* Appends the trailer to buf[0..len) (cap bytes in all). Returns the sealed length, or
 * -1 when it does not fit or no key is loaded. */
int auth_seal(auth_t *a, const char *channel, uint8_t *buf, int len, int cap);
/* Checks a received message; on AUTH_OK *payload_len is the encoding's length and
 * *sender who sent it. Counts every refusal in a->rejected. */
auth_verdict_t auth_open(auth_t *a, const char *channel, const uint8_t *buf, int len,
                         int *payload_len, auth_sender_t *sender);

/* 1 if sender may publish on channel (each safety channel has its publishers). */
int auth_allowed(const char *channel, auth_sender_t sender);
const char *auth_verdict_name(auth_verdict_t v);
const char *auth_sender_name(auth_sender_t s);

#ifdef __cplusplus
}
#endif

#endif
