/* kortex_client: a non-blocking Kortex TCP client for one arm.
 *
 * It connects with a timeout, logs in with CreateSession (credentials given by the
 * caller, normally from kortex_credentials_load()), sends KeepAlive when it has sent
 * nothing for keepalive_s, matches responses to requests by message id, times out
 * RPCs, delivers notifications, and reconnects with exponential backoff
 * (reconnect_min_s doubling to reconnect_max_s, reset once a session has lasted
 * 2 s: an arm that drops every session at once is retried ever more slowly).
 * The link is declared down when the socket closes, a KeepAlive goes unanswered
 * for rpc_timeout_s, nothing arrives for 2 rpc_timeout_s + keepalive_s while
 * calls are in flight (a hung arm), or the session is lost while the socket stays
 * open: any answer INVALID_SESSION, or an error answer to KeepAlive. Then the
 * socket is closed and a new connection logs in again (a new session).
 * It logs one line per link state change (never the password).
 *
 * Nothing blocks: all I/O is non-blocking and driven by kortex_client_poll(), so a
 * slow or dead arm never stalls the caller's loop. Integrate with an external
 * poll(): kortex_client_pollfd() + kortex_client_timeout_ms(), then
 * kortex_client_poll(c, 0).
 *
 * Threading: single-threaded; callbacks run inside kortex_client_poll() or inside
 * the call that failed. A callback may issue new calls but must not destroy c.
 */
#ifndef DUET_KORTEX_CLIENT_H
#define DUET_KORTEX_CLIENT_H

#include <poll.h>
#include <stddef.h>
#include <stdint.h>

#include "kortex/kortex_codec.h"

/* Link states; same values as arm_state_t.LINK_*. */
enum { KORTEX_LINK_DISCONNECTED = 0, KORTEX_LINK_CONNECTING = 1, KORTEX_LINK_CONNECTED = 2 };

#define KORTEX_CLIENT_MAX_PENDING 32

typedef struct {
    char   name[32];           /* for log lines: "left", "right" */
    char   host[64];           /* numeric IPv4 address */
    int    port;
    char   username[KORTEX_NAME_LEN];
    char   password[KORTEX_NAME_LEN]; /* copied; wiped by destroy */
    double connect_timeout_s;  /* TCP connect + login */
    double rpc_timeout_s;      /* default per-call timeout */
    double keepalive_s;        /* KeepAlive after this long without sending (0.15); keep
                                * it well inside inactivity_timeout_s */
    double inactivity_timeout_s; /* sent as connection_inactivity_timeout (ms): the arm
                                * stops what this session started after that much
                                * silence (docs/kortex-protocol.md, Session) */
    double session_timeout_s;  /* sent as session_inactivity_timeout (ms): the arm closes
                                * the session after that much silence */
    double reconnect_min_s;    /* first retry delay; doubles */
    double reconnect_max_s;
} kortex_client_params_t;

/* Fills the protocol doc's defaults (port 10000, keepalive 0.15 s, inactivity 0.5 s,
 * backoff 10 ms .. 1 s, rpc 0.5 s, connect 1 s, session 60 s). */
void kortex_client_params_default(kortex_client_params_t *p);

/* Completion of one call. status: 0 (resp->payload valid during the call only),
 * KORTEX_E_REMOTE (err holds the arm's error: code, sub-code, text),
 * KORTEX_E_TIMEOUT, or KORTEX_E_CLOSED (the connection went down first).
 * resp is NULL unless status is 0; err is NULL unless KORTEX_E_REMOTE. */
typedef void (*kortex_client_done_fn)(void *user, uint32_t uid, int status,
                                      const kortex_frame_t *resp, const kortex_error_t *err);

typedef struct {
    void *user;
    /* Link state changed (reason: one line, static or short-lived). */
    void (*on_link)(void *user, int link, const char *reason);
    /* A notification frame (type 5); f->h.message_id holds the handle. */
    void (*on_notification)(void *user, const kortex_frame_t *f);
} kortex_client_callbacks_t;

typedef struct kortex_client kortex_client_t;

/* Copies p and cb; starts disconnected with the first attempt due at once.
 * NULL on bad parameters or out of memory. Owner: kortex_client_destroy(). */
kortex_client_t *kortex_client_create(const kortex_client_params_t *p,
                                      const kortex_client_callbacks_t *cb);
/* Sends CloseSession if connected (best effort, non-blocking), fails pending calls
 * with KORTEX_E_CLOSED, closes. NULL is fine. */
void kortex_client_destroy(kortex_client_t *c);

/* Fills *pfd for an external poll(); returns 1, or 0 when there is no socket. */
int kortex_client_pollfd(const kortex_client_t *c, struct pollfd *pfd);
/* Milliseconds until the client's next timer (keepalive, RPC timeout, reconnect);
 * >= 0, at most 1000. */
int kortex_client_timeout_ms(const kortex_client_t *c);
/* Waits up to timeout_ms on the socket (0: no wait), then does all due work.
 * Returns the number of frames received (>= 0). */
int kortex_client_poll(kortex_client_t *c, int timeout_ms);

int kortex_client_link(const kortex_client_t *c);   /* KORTEX_LINK_* */
uint16_t kortex_client_session(const kortex_client_t *c);
/* The last error frame received (any call, login included); code 0 when none. */
const kortex_error_t *kortex_client_last_error(const kortex_client_t *c);
/* 1 after the arm refused the credentials (INVALID_PASSWORD), until a login works. */
int kortex_client_auth_failed(const kortex_client_t *c);

/* Queues a request (uid = service << 16 | function) with payload; done (may be
 * NULL) is called exactly once, unless this returns < 0. timeout_s <= 0 uses
 * rpc_timeout_s. Returns the message id (>= 0), KORTEX_E_CLOSED (no session),
 * KORTEX_E_BUSY (too many in flight or output queue full), or KORTEX_E_ARG. */
int kortex_client_call(kortex_client_t *c, uint32_t uid, const uint8_t *payload, size_t len,
                       double timeout_s, kortex_client_done_fn done, void *user);
/* Calls in flight now. */
int kortex_client_pending(const kortex_client_t *c);
/* Calls of this uid in flight now. */
int kortex_client_pending_uid(const kortex_client_t *c, uint32_t uid);

typedef struct {
    int64_t connects;     /* sessions established */
    int64_t disconnects;  /* sessions lost */
    int64_t attempts;     /* TCP connect attempts */
    int64_t calls, timeouts, remote_errors, keepalives, notifications, rejected;
    int64_t session_losses; /* INVALID_SESSION or a refused KeepAlive on an open socket */
} kortex_client_stats_t;
void kortex_client_stats(const kortex_client_t *c, kortex_client_stats_t *out);

/* Reads "user:password" (first line; trailing CR/LF stripped) from path. The file
 * must be a regular file that only its owner can read or write (mode 0600 or
 * stricter); anything else is refused. The error message in err never contains
 * the file's contents. Returns 0, or -1 with err filled. */
int kortex_credentials_load(const char *path, char *user, size_t user_len,
                            char *password, size_t password_len, char *err, int err_len);

#endif
