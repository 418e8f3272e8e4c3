/* kortex_server: the server side of the Kortex TCP protocol, to embed in a
 * simulator's (or a test's) own loop. It listens, accepts connections, reassembles
 * frames, validates sessions and credentials, decodes requests and dispatches them
 * to a callback table, sends responses, error frames and notifications, and
 * enforces the session's connection_inactivity_timeout.
 *
 * Threading: single-threaded. Everything, callbacks included, runs inside
 * kortex_server_poll(), on the caller's thread. Callbacks must not call
 * kortex_server_poll() or kortex_server_destroy(); they may call the notify
 * functions.
 *
 * Behaviour a Kortex client relies on (protocol doc, "Compatibility"):
 * - every request gets an answer: a response, or an error frame (type RESPONSE with
 *   error code/sub-code in frame_info and an Error payload);
 * - each frame is written with one send() call;
 * - the session id is in the high 16 bits of message_info of every response;
 * - before CreateSession succeeded, any other request gets
 *   PROTOCOL_CLIENT / INVALID_SESSION; a wrong user or password gets
 *   DEVICE / INVALID_PASSWORD ("INVALID_PASSWORD" in the error text).
 * - unknown service/function ids get PROTOCOL_CLIENT / UNSUPPORTED_METHOD; a payload
 *   that does not parse gets PROTOCOL_CLIENT / FRAME_DECODING_ERR; bad magic or an
 *   oversized length closes that connection (the stream is out of sync).
 * - a frame whose header could be read is answered even when it is refused: a
 *   wrong header version gets INCOMPATIBLE_HEADER_VERSION, a payload_info that
 *   disagrees with the payload FRAME_DECODING_ERR, a frame type other than REQUEST
 *   UNSUPPORTED_FRAME_TYPE (a RESPONSE is dropped: nobody waits for its answer).
 * - connection inactivity: when a session has sent nothing for its
 *   connection_inactivity_timeout, on_inactivity() is called once ("the robot stops
 *   any movements initiated from this session", Kinova's CreateSessionInfo
 *   reference); it is also called when a session's connection closes or the session
 *   is closed. It names the connection and session: the owner decides what that
 *   session had started. session_inactivity_timeout closes the session ("times out
 *   and closes on its own"). Both are clamped to the bounds in the parameters; 0
 *   (proto3's "not set") takes the default.
 * - a connection that has not logged in within login_timeout_ms of connecting gets
 *   INVALID_SESSION (message id 0) and is closed: its slot is freed. The connection
 *   of an ended session (CloseSession, session timeout) stays open as on the arm
 *   (requests get INVALID_SESSION, CreateSession works again) until it has been
 *   without a session for that session's timeout. A connection beyond max_conn gets
 *   an error frame (PROTOCOL_SERVER /
 *   METHOD_FAILED, "connection refused: all N connections ... in use"), and every
 *   request it sends in the next 0.5 s gets the same answer, then it is closed.
 *
 * Units on the callbacks are the wire's: m, m/s, deg, deg/s (see kortex_codec.h).
 */
#ifndef DUET_KORTEX_SERVER_H
#define DUET_KORTEX_SERVER_H

#include <poll.h>
#include <stddef.h>
#include <stdint.h>

#include "kortex/kortex_codec.h"

#define KORTEX_SERVER_MAX_CONN 8

typedef struct kortex_server kortex_server_t;

typedef struct {
    char     bind_host[64];  /* numeric IPv4 address, "127.0.0.1" by default */
    int      port;           /* TCP port; 0 picks a free one (kortex_server_port()) */
    int      max_conn;       /* 1..KORTEX_SERVER_MAX_CONN (default 4) */
    /* Accepted credentials, compared in constant time, unless on_login is set.
     * Empty username: any non-empty username with this password. */
    char     username[KORTEX_NAME_LEN];
    char     password[KORTEX_NAME_LEN];
    /* Used when a client asks for 0 ms (= "no timeout" on the wire is not allowed
     * here: a driverless arm must stop). ms. Default 2000 (Kinova's examples). */
    uint32_t default_connection_timeout_ms;
    uint32_t default_session_timeout_ms;   /* for 0, ms; default 60000 (Kinova's examples) */
    /* What a CreateSession asks for is clamped to these (ms; defaults below). */
    uint32_t connection_timeout_min_ms, connection_timeout_max_ms;
    uint32_t session_timeout_min_ms, session_timeout_max_ms;
    uint32_t login_timeout_ms;             /* a connection that never logged in is closed */
} kortex_server_params_t;

/* Bounds of the inactivity timeouts, ms. Kinova's public material documents none:
 * the CreateSessionInfo reference gives only the meaning and the unit, the examples
 * use 2000 / 60000 (Kinova support suggested 60000 for the connection in kortex
 * issue 95, ros_kortex defaults to 20000 / 35000). These are the simulator's:
 * - connection 20 ms .. 60 s: 20 ms is under one period of the arm's ~40 Hz
 *   high-level command loop (docs/kortex-protocol.md), finer than anything the arm
 *   could act on; 60 s is the largest value in Kinova's own material;
 * - session 1 s .. 1 h (the session only holds a slot; motion is the connection
 *   timeout's business);
 * - login 1 s: Kinova's clients send CreateSession as their first frame right after
 *   connecting (every example), so 1 s is generous on a LAN, and a socket that
 *   never logs in holds one of max_conn slots for at most that long. */
#define KORTEX_SERVER_CONN_TIMEOUT_MIN_MS    20u
#define KORTEX_SERVER_CONN_TIMEOUT_MAX_MS    60000u
#define KORTEX_SERVER_SESSION_TIMEOUT_MIN_MS 1000u
#define KORTEX_SERVER_SESSION_TIMEOUT_MAX_MS 3600000u
#define KORTEX_SERVER_LOGIN_TIMEOUT_MS       1000u

/* Fills defaults (127.0.0.1, port KORTEX_PORT_TCP, max_conn 4, no credentials:
 * set username/password before create or provide on_login). */
void kortex_server_params_default(kortex_server_params_t *p);

/* Who sent a request. conn is a slot index 0..KORTEX_SERVER_MAX_CONN-1, stable
 * for the life of a connection (and reused after). */
typedef struct {
    int      conn;
    uint16_t session_id;
    uint16_t message_id;
    uint32_t uid;            /* service_id << 16 | function_id */
    int64_t  rx_mono_us;     /* when the frame was parsed, CLOCK_MONOTONIC us */
} kortex_server_req_t;

/* Callback table. Every RPC callback returns 0 (success: the response is sent,
 * filled from *out where there is one) or a negative value (an error frame is sent
 * from *err, which arrives zeroed; code 0 is sent as KORTEX_ERR_DEVICE). A NULL callback
 * makes that RPC answer PROTOCOL_CLIENT / UNSUPPORTED_METHOD, except where noted.
 * `user` is kortex_server_callbacks_t.user. *out arrives zeroed. */
typedef struct {
    void *user;

    /* Optional: decides a login (return 0 accept, negative refuse -> INVALID_PASSWORD).
     * NULL: params username/password are compared. */
    int  (*on_login)(void *user, int conn, const kortex_session_info_t *info);
    /* Optional: a session opened (after login) or closed (CloseSession, socket
     * closed, session timeout). */
    void (*on_session)(void *user, int conn, uint16_t session_id, int opened);
    /* Optional but expected in a simulator: the session's connection went quiet for
     * its connection_inactivity_timeout, or the session ended: stop movement. */
    void (*on_inactivity)(void *user, int conn, uint16_t session_id);
    /* Optional: sees every well-formed request of a logged-in session before
     * dispatch (KeepAlive included), e.g. for latency measurement. */
    void (*on_request)(void *user, const kortex_server_req_t *req,
                       const uint8_t *payload, size_t len);

    /* Base. */
    int (*send_twist)(void *user, const kortex_server_req_t *req,
                      const kortex_twist_command_t *in, kortex_error_t *err);
    int (*send_joint_speeds)(void *user, const kortex_server_req_t *req,
                             const kortex_joint_speeds_t *in, kortex_error_t *err);
    int (*send_gripper)(void *user, const kortex_server_req_t *req,
                        const kortex_gripper_command_t *in, kortex_error_t *err);
    int (*stop)(void *user, const kortex_server_req_t *req, kortex_error_t *err);
    int (*estop)(void *user, const kortex_server_req_t *req, kortex_error_t *err);
    int (*clear_faults)(void *user, const kortex_server_req_t *req, kortex_error_t *err);
    int (*get_pose)(void *user, const kortex_server_req_t *req,
                    kortex_pose_t *out, kortex_error_t *err);
    int (*get_joint_angles)(void *user, const kortex_server_req_t *req,
                            kortex_joint_angles_t *out, kortex_error_t *err);
    int (*get_gripper)(void *user, const kortex_server_req_t *req,
                       const kortex_gripper_request_t *in, kortex_gripper_t *out,
                       kortex_error_t *err);
    int (*read_all_actions)(void *user, const kortex_server_req_t *req,
                            uint32_t action_type, kortex_action_list_t *out,
                            kortex_error_t *err);
    /* ExecuteActionFromReference. Report progress later with
     * kortex_server_notify_action() (ACTION_END / ACTION_ABORT). */
    int (*execute_action)(void *user, const kortex_server_req_t *req,
                          const kortex_action_handle_t *in, kortex_error_t *err);
    int (*set_servoing_mode)(void *user, const kortex_server_req_t *req,
                             uint32_t mode, kortex_error_t *err);
    int (*get_servoing_mode)(void *user, const kortex_server_req_t *req,
                             uint32_t *mode, kortex_error_t *err);
    int (*get_arm_state)(void *user, const kortex_server_req_t *req,
                         uint32_t *active_state, kortex_error_t *err);
    /* BaseCyclic RefreshFeedback (what duet-kortex polls at feedback_hz). */
    int (*refresh_feedback)(void *user, const kortex_server_req_t *req,
                            kortex_feedback_t *out, kortex_error_t *err);

    /* Optional fallback for any other uid of a logged-in session: write a response
     * payload of at most cap bytes into out and set *out_len. NULL: unsupported. */
    int (*other)(void *user, const kortex_server_req_t *req, const uint8_t *payload,
                 size_t len, uint8_t *out, size_t cap, size_t *out_len,
                 kortex_error_t *err);
} kortex_server_callbacks_t;
/* ActionTopic and Unsubscribe are handled by the server itself (a handle per
 * subscription; kortex_server_notify_action() sends to every subscriber).
 * Session CreateSession / CloseSession / KeepAlive are handled by the server. */

/* Listens on params->bind_host:port. cb is copied. Returns NULL on failure with a
 * one-line reason in err (e.g. "bind 127.0.0.1:10000: Address already in use"): the
 * one function here that returns a pointer; every int-returning one returns 0 (or a
 * count) or a negative KORTEX_E_*. The caller owns the result: kortex_server_destroy(). */
kortex_server_t *kortex_server_create(const kortex_server_params_t *params,
                                      const kortex_server_callbacks_t *cb,
                                      char *err, int err_len);
/* Closes every connection (on_session closed + on_inactivity for open sessions)
 * and the listening socket. NULL is fine. */
void kortex_server_destroy(kortex_server_t *s);

/* The bound port (useful with port 0). */
int kortex_server_port(const kortex_server_t *s);
/* The listening socket and every connection, for an external poll(): fills up to
 * max fds (POLLIN, plus POLLOUT where output is queued), returns the count. Then
 * call kortex_server_poll(s, 0). */
int kortex_server_pollfds(const kortex_server_t *s, struct pollfd *fds, int max);

/* Waits up to timeout_ms (0: just process what is ready; never longer) for
 * connections and frames, handles them, flushes output and checks inactivity
 * timers. Returns the number of requests handled (>= 0), or KORTEX_E_IO if the
 * listening socket failed. Never blocks on a slow client: output that does not fit
 * its queue closes that connection. */
int kortex_server_poll(kortex_server_t *s, int timeout_ms);

/* Sends an ActionNotification {event, handle} to every ActionTopic subscriber.
 * Returns the number of subscribers it was queued for. */
int kortex_server_notify_action(kortex_server_t *s, uint32_t action_event,
                                const kortex_action_handle_t *handle);

/* Serves an already connected stream socket (socket activation, socketpair tests,
 * fuzzing) as a new connection; the server owns fd from then on (closes it).
 * Returns the connection slot (>= 0), or KORTEX_E_BUSY (no free slot: refused as
 * above), KORTEX_E_IO or KORTEX_E_ARG (fd closed). */
int kortex_server_adopt(kortex_server_t *s, int fd);

/* The inactivity timeouts in force for an open session (after clamping), ms.
 * Returns 0, or KORTEX_E_ARG when no connection has that session open. */
int kortex_server_timeouts(const kortex_server_t *s, uint16_t session_id, uint32_t *connection_ms,
                           uint32_t *session_ms);

/* Closes one connection (as if the peer had gone): tests, fault injection. */
void kortex_server_drop(kortex_server_t *s, int conn);

/* Counters since create. */
typedef struct {
    int64_t accepted;       /* connections */
    int64_t requests;       /* requests dispatched (all uids) */
    int64_t keepalives;
    int64_t logins_ok, logins_refused;
    int64_t errors_sent;    /* error frames */
    int64_t rejected;       /* malformed/oversized/bad magic input */
    int64_t inactivity;     /* on_inactivity calls */
    int64_t refused;        /* connections beyond max_conn */
    int64_t login_timeouts; /* connections closed for not logging in in time */
    int     sessions;       /* sessions open now */
} kortex_server_stats_t;
void kortex_server_stats(const kortex_server_t *s, kortex_server_stats_t *out);

#endif
