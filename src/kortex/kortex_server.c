/* kortex_server: see kortex_server.h. One poll() loop over a listening socket and
 * up to KORTEX_SERVER_MAX_CONN connections; buffers are allocated at create. */
#include "kortex/kortex_server.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#define TX_CAP       (256 * 1024) /* queued output per connection before we give up on it */
#define SCRATCH_CAP  (64 * 1024)  /* one response payload */
#define MAX_SUBS     4            /* ActionTopic subscriptions per connection */
#define FRAMES_PER_POLL 256       /* per connection, so one client cannot starve others */
#define LOGIN_TIMEOUT_US 10000000 /* a connection that never logs in gives its slot back */

typedef struct {
    int              fd;          /* -1: free slot */
    kortex_stream_t *rx;
    uint8_t         *tx;
    size_t           tx_len;
    int              logged_in;
    uint16_t         session_id;
    uint32_t         conn_timeout_ms;
    uint32_t         session_timeout_ms;
    int64_t          last_rx_us;
    int              inactive_fired;
    uint32_t         subs[MAX_SUBS]; /* notification handles, 0 = unused */
} conn_t;

struct kortex_server {
    kortex_server_params_t    p;
    kortex_server_callbacks_t cb;
    int                       lfd;
    int                       port;
    conn_t                    c[KORTEX_SERVER_MAX_CONN];
    uint16_t                  next_session;
    uint32_t                  next_handle;
    uint8_t                  *scratch;
    kortex_action_list_t      actions;  /* large response structs, kept off the stack */
    kortex_feedback_t         feedback;
    kortex_server_stats_t     st;
};

static int64_t mono_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}

void kortex_server_params_default(kortex_server_params_t *p)
{
    memset(p, 0, sizeof *p);
    strcpy(p->bind_host, "127.0.0.1");
    p->port = KORTEX_PORT_TCP;
    p->max_conn = 4;
    p->default_connection_timeout_ms = 2000; /* Kinova's examples (protocol doc) */
}

static void copy_cstr(char *dst, size_t cap, const char *src)
{
    size_t n = strlen(src);
    if (n >= cap) n = cap - 1;
    memcpy(dst, src, n);
    dst[n] = '\0';
}

/* Constant-time comparison of two NUL-terminated strings of bounded length. */
static int ct_equal(const char *a, const char *b, size_t cap)
{
    size_t i;
    unsigned diff = 0;
    size_t la = strnlen(a, cap), lb = strnlen(b, cap);
    for (i = 0; i < cap; i++) {
        unsigned char ca = i < la ? (unsigned char)a[i] : 0;
        unsigned char cb = i < lb ? (unsigned char)b[i] : 0;
        diff |= (unsigned)(ca ^ cb);
    }
    return diff == 0 && la == lb;
}

static int set_nonblock(int fd)
{
    int fl = fcntl(fd, F_GETFL, 0);
    return fl < 0 ? -1 : fcntl(fd, F_SETFL, fl | O_NONBLOCK);
}

kortex_server_t *kortex_server_create(const kortex_server_params_t *params,
                                      const kortex_server_callbacks_t *cb,
                                      char *err, int err_len)
{
    kortex_server_t *s;
    struct sockaddr_in a;
    socklen_t alen = sizeof a;
    int one = 1, i;

    if (params == NULL || params->max_conn < 1 || params->max_conn > KORTEX_SERVER_MAX_CONN ||
        params->port < 0 || params->port > 65535) {
        snprintf(err, (size_t)err_len, "kortex server: bad parameters");
        return NULL;
    }
    s = calloc(1, sizeof *s);
    if (s == NULL) goto oom;
    s->p = *params;
    if (cb) s->cb = *cb;
    s->lfd = -1;
    s->next_session = 1;
    s->next_handle = 1;
    for (i = 0; i < KORTEX_SERVER_MAX_CONN; i++) s->c[i].fd = -1;
    s->scratch = malloc(SCRATCH_CAP);
    if (s->scratch == NULL) goto oom;
    for (i = 0; i < params->max_conn; i++) {
        s->c[i].rx = kortex_stream_create();
        s->c[i].tx = malloc(TX_CAP);
        if (s->c[i].rx == NULL || s->c[i].tx == NULL) goto oom;
    }
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons((uint16_t)params->port);
    if (inet_pton(AF_INET, params->bind_host, &a.sin_addr) != 1) {
        snprintf(err, (size_t)err_len, "kortex server: bad bind address '%s'", params->bind_host);
        goto fail;
    }
    s->lfd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (s->lfd < 0) {
        snprintf(err, (size_t)err_len, "kortex server: socket: %s", strerror(errno));
        goto fail;
    }
    setsockopt(s->lfd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    if (bind(s->lfd, (struct sockaddr *)&a, sizeof a) < 0 || listen(s->lfd, 8) < 0 ||
        set_nonblock(s->lfd) < 0) {
        snprintf(err, (size_t)err_len, "kortex server: bind %s:%d: %s", params->bind_host,
                 params->port, strerror(errno));
        goto fail;
    }
    getsockname(s->lfd, (struct sockaddr *)&a, &alen);
    s->port = ntohs(a.sin_port);
    return s;
oom:
    snprintf(err, (size_t)err_len, "kortex server: out of memory");
fail:
    kortex_server_destroy(s);
    return NULL;
}

static void close_session(kortex_server_t *s, int i)
{
    conn_t *c = &s->c[i];
    if (!c->logged_in) return;
    s->st.inactivity++;
    if (s->cb.on_inactivity) s->cb.on_inactivity(s->cb.user, i, c->session_id);
    if (s->cb.on_session) s->cb.on_session(s->cb.user, i, c->session_id, 0);
    c->logged_in = 0;
    c->inactive_fired = 0;
    memset(c->subs, 0, sizeof c->subs);
    s->st.sessions--;
}

static void close_conn(kortex_server_t *s, int i)
{
    conn_t *c = &s->c[i];
    if (c->fd < 0) return;
    close_session(s, i);
    close(c->fd);
    c->fd = -1;
    c->tx_len = 0;
    kortex_stream_reset(c->rx);
}

void kortex_server_drop(kortex_server_t *s, int conn)
{
    if (s && conn >= 0 && conn < s->p.max_conn) close_conn(s, conn);
}

void kortex_server_destroy(kortex_server_t *s)
{
    int i;
    if (s == NULL) return;
    for (i = 0; i < KORTEX_SERVER_MAX_CONN; i++) {
        close_conn(s, i);
        kortex_stream_destroy(s->c[i].rx);
        free(s->c[i].tx);
    }
    if (s->lfd >= 0) close(s->lfd);
    free(s->scratch);
    free(s);
}

int kortex_server_port(const kortex_server_t *s) { return s->port; }

void kortex_server_stats(const kortex_server_t *s, kortex_server_stats_t *out) { *out = s->st; }

/* Sends what is queued. A frame that is queued on an empty queue goes out in one
 * send(); the kernel buffer takes small frames whole. */
static void flush(kortex_server_t *s, int i)
{
    conn_t *c = &s->c[i];
    while (c->fd >= 0 && c->tx_len > 0) {
        ssize_t n = send(c->fd, c->tx, c->tx_len, MSG_NOSIGNAL);
        if (n > 0) {
            memmove(c->tx, c->tx + n, c->tx_len - (size_t)n);
            c->tx_len -= (size_t)n;
            continue;
        }
        if (n < 0 && errno == EINTR) continue;
        if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return;
        close_conn(s, i);
        return;
    }
}

static int queue_frame(kortex_server_t *s, int i, const kortex_header_t *h,
                       const uint8_t *payload, size_t plen)
{
    conn_t *c = &s->c[i];
    int n = kortex_frame_encode(h, payload, plen, c->tx + c->tx_len, TX_CAP - c->tx_len);
    if (n < 0) {
        /* The client does not read: it cannot be served without blocking. */
        s->st.rejected++;
        close_conn(s, i);
        return n;
    }
    c->tx_len += (size_t)n;
    flush(s, i);
    return 0;
}

static void send_error(kortex_server_t *s, int i, const kortex_header_t *req, uint16_t session,
                       const kortex_error_t *e)
{
    uint8_t buf[KORTEX_TEXT_LEN + 32];
    kortex_header_t h = kortex_header_make(KORTEX_FRAME_RESPONSE, session, req->message_id,
                                           kortex_header_uid(req));
    kortex_error_t ee = *e;
    int n;
    if (ee.code == KORTEX_ERR_NONE) ee.code = KORTEX_ERR_DEVICE;
    h.error_code = (uint8_t)(ee.code & 0xF);
    h.sub_error = (uint16_t)(ee.sub_code & 0xFFF);
    n = kortex_enc_error(&ee, buf, sizeof buf);
    s->st.errors_sent++;
    if (n >= 0) queue_frame(s, i, &h, buf, (size_t)n);
}

static void send_error_code(kortex_server_t *s, int i, const kortex_header_t *req,
                            uint16_t session, uint32_t code, uint32_t sub, const char *text)
{
    kortex_error_t e;
    memset(&e, 0, sizeof e);
    e.code = code;
    e.sub_code = sub;
    copy_cstr(e.text, sizeof e.text, text);
    send_error(s, i, req, session, &e);
}

static void send_response(kortex_server_t *s, int i, const kortex_header_t *req,
                          const uint8_t *payload, size_t plen)
{
    kortex_header_t h = kortex_header_make(KORTEX_FRAME_RESPONSE, s->c[i].session_id,
                                           req->message_id, kortex_header_uid(req));
    queue_frame(s, i, &h, payload, plen);
}

static void handle_login(kortex_server_t *s, int i, const kortex_frame_t *f)
{
    conn_t *c = &s->c[i];
    kortex_session_info_t info;
    int ok;

    if (kortex_dec_session_info(f->payload, f->payload_len, &info) < 0) {
        s->st.rejected++;
        send_error_code(s, i, &f->h, 0, KORTEX_ERR_PROTOCOL_CLIENT,
                        KORTEX_SUB_FRAME_DECODING_ERR, "CreateSessionInfo did not parse");
        return;
    }
    if (s->cb.on_login) {
        ok = s->cb.on_login(s->cb.user, i, &info) == 0;
    } else {
        ok = s->p.password[0] != '\0' && info.username[0] != '\0' &&
             (s->p.username[0] == '\0' || ct_equal(info.username, s->p.username, KORTEX_NAME_LEN));
        ok = ct_equal(info.password, s->p.password, KORTEX_NAME_LEN) && ok;
    }
    memset(info.password, 0, sizeof info.password);
    if (!ok) {
        s->st.logins_refused++;
        send_error_code(s, i, &f->h, 0, KORTEX_ERR_DEVICE, KORTEX_SUB_INVALID_PASSWORD,
                        "INVALID_PASSWORD: wrong username or password");
        return;
    }
    if (c->logged_in) close_session(s, i); /* a second CreateSession replaces the first */
    c->logged_in = 1;
    c->session_id = s->next_session;
    s->next_session = (uint16_t)(s->next_session == 0xFFFF ? 1 : s->next_session + 1);
    c->conn_timeout_ms = info.connection_inactivity_timeout_ms ? info.connection_inactivity_timeout_ms
                                                               : s->p.default_connection_timeout_ms;
    c->session_timeout_ms = info.session_inactivity_timeout_ms;
    c->inactive_fired = 0;
    s->st.logins_ok++;
    s->st.sessions++;
    if (s->cb.on_session) s->cb.on_session(s->cb.user, i, c->session_id, 1);
    send_response(s, i, &f->h, NULL, 0);
}

#define DECODE_OR_FAIL(fn, var)                                                        \
    if (fn(f->payload, f->payload_len, &var) < 0) { malformed = 1; break; }

static void dispatch(kortex_server_t *s, int i, const kortex_frame_t *f, int64_t now)
{
    conn_t *c = &s->c[i];
    kortex_server_req_t req;
    kortex_error_t err;
    const kortex_server_callbacks_t *cb = &s->cb;
    void *u = cb->user;
    uint32_t uid = kortex_header_uid(&f->h);
    uint8_t *out = s->scratch;
    int rc = 0, n = 0, malformed = 0, unsupported = 0;

    if (f->h.frame_type != KORTEX_FRAME_REQUEST) {
        s->st.rejected++; /* clients send requests only; nothing to answer */
        return;
    }
    s->st.requests++;
    if (uid == KORTEX_UID_CREATE_SESSION) {
        handle_login(s, i, f);
        return;
    }
    if (!c->logged_in || f->h.session_id != c->session_id) {
        send_error_code(s, i, &f->h, c->logged_in ? c->session_id : 0, KORTEX_ERR_PROTOCOL_CLIENT,
                        KORTEX_SUB_INVALID_SESSION, "INVALID_SESSION: no session; CreateSession first");
        return;
    }
    req.conn = i;
    req.session_id = c->session_id;
    req.message_id = f->h.message_id;
    req.uid = uid;
    req.rx_mono_us = now;
    if (cb->on_request) cb->on_request(u, &req, f->payload, f->payload_len);
    memset(&err, 0, sizeof err);

    switch (uid) {
    case KORTEX_UID_KEEP_ALIVE:
        s->st.keepalives++;
        break;
    case KORTEX_UID_CLOSE_SESSION:
        send_response(s, i, &f->h, NULL, 0);
        close_session(s, i);
        return;
    case KORTEX_UID_SEND_TWIST_COMMAND: {
        kortex_twist_command_t v;
        DECODE_OR_FAIL(kortex_dec_twist_command, v)
        if (!cb->send_twist) { unsupported = 1; break; }
        rc = cb->send_twist(u, &req, &v, &err);
        break;
    }
    case KORTEX_UID_SEND_JOINT_SPEEDS_COMMAND: {
        kortex_joint_speeds_t v;
        DECODE_OR_FAIL(kortex_dec_joint_speeds, v)
        if (!cb->send_joint_speeds) { unsupported = 1; break; }
        rc = cb->send_joint_speeds(u, &req, &v, &err);
        break;
    }
    case KORTEX_UID_SEND_GRIPPER_COMMAND: {
        kortex_gripper_command_t v;
        DECODE_OR_FAIL(kortex_dec_gripper_command, v)
        if (!cb->send_gripper) { unsupported = 1; break; }
        rc = cb->send_gripper(u, &req, &v, &err);
        break;
    }
    case KORTEX_UID_STOP:
    case KORTEX_UID_APPLY_EMERGENCY_STOP:
    case KORTEX_UID_CLEAR_FAULTS: {
        int (*fn)(void *, const kortex_server_req_t *, kortex_error_t *) =
            uid == KORTEX_UID_STOP ? cb->stop : uid == KORTEX_UID_APPLY_EMERGENCY_STOP ? cb->estop
                                                                                      : cb->clear_faults;
        if (kortex_dec_empty(f->payload, f->payload_len) < 0) { malformed = 1; break; }
        if (!fn) { unsupported = 1; break; }
        rc = fn(u, &req, &err);
        break;
    }
    case KORTEX_UID_GET_MEASURED_CARTESIAN_POSE: {
        kortex_pose_t v;
        memset(&v, 0, sizeof v);
        if (!cb->get_pose) { unsupported = 1; break; }
        rc = cb->get_pose(u, &req, &v, &err);
        if (rc == 0) n = kortex_enc_pose(&v, out, SCRATCH_CAP);
        break;
    }
    case KORTEX_UID_GET_MEASURED_JOINT_ANGLES: {
        kortex_joint_angles_t v;
        memset(&v, 0, sizeof v);
        if (!cb->get_joint_angles) { unsupported = 1; break; }
        rc = cb->get_joint_angles(u, &req, &v, &err);
        if (rc == 0) n = kortex_enc_joint_angles(&v, out, SCRATCH_CAP);
        break;
    }
    case KORTEX_UID_GET_MEASURED_GRIPPER_MOVEMENT: {
        kortex_gripper_request_t in;
        kortex_gripper_t v;
        DECODE_OR_FAIL(kortex_dec_gripper_request, in)
        memset(&v, 0, sizeof v);
        if (!cb->get_gripper) { unsupported = 1; break; }
        rc = cb->get_gripper(u, &req, &in, &v, &err);
        if (rc == 0) n = kortex_enc_gripper(&v, out, SCRATCH_CAP);
        break;
    }
    case KORTEX_UID_READ_ALL_ACTIONS: {
        uint32_t type;
        kortex_action_list_t *v = &s->actions;
        if (kortex_dec_u32_msg(KORTEX_MSG_REQUESTED_ACTION_TYPE, f->payload, f->payload_len, &type) < 0) {
            malformed = 1;
            break;
        }
        memset(v, 0, sizeof *v);
        if (!cb->read_all_actions) { unsupported = 1; break; }
        rc = cb->read_all_actions(u, &req, type, v, &err);
        if (rc == 0) n = kortex_enc_action_list(v, out, SCRATCH_CAP);
        break;
    }
    case KORTEX_UID_EXECUTE_ACTION_FROM_REFERENCE: {
        kortex_action_handle_t v;
        DECODE_OR_FAIL(kortex_dec_action_handle, v)
        if (!cb->execute_action) { unsupported = 1; break; }
        rc = cb->execute_action(u, &req, &v, &err);
        break;
    }
    case KORTEX_UID_ACTION_TOPIC: {
        int k;
        /* NotificationOptions: only checked to parse; every event is sent. */
        if (kortex_dec_empty(f->payload, f->payload_len) < 0) { malformed = 1; break; }
        for (k = 0; k < MAX_SUBS && c->subs[k] != 0; k++) {}
        if (k == MAX_SUBS) {
            rc = -1;
            err.code = KORTEX_ERR_DEVICE;
            err.sub_code = KORTEX_SUB_METHOD_FAILED;
            copy_cstr(err.text, sizeof err.text, "too many subscriptions");
            break;
        }
        c->subs[k] = s->next_handle;
        s->next_handle = s->next_handle >= 0xFFFF ? 1 : s->next_handle + 1; /* 16 bits on the wire */
        n = kortex_enc_u32_msg(KORTEX_MSG_NOTIFICATION_HANDLE, c->subs[k], out, SCRATCH_CAP);
        break;
    }
    case KORTEX_UID_UNSUBSCRIBE: {
        uint32_t h;
        int k;
        if (kortex_dec_u32_msg(KORTEX_MSG_NOTIFICATION_HANDLE, f->payload, f->payload_len, &h) < 0) {
            malformed = 1;
            break;
        }
        for (k = 0; k < MAX_SUBS; k++)
            if (c->subs[k] == h) c->subs[k] = 0;
        break;
    }
    case KORTEX_UID_SET_SERVOING_MODE: {
        uint32_t mode;
        if (kortex_dec_u32_msg(KORTEX_MSG_SERVOING_MODE, f->payload, f->payload_len, &mode) < 0) {
            malformed = 1;
            break;
        }
        if (!cb->set_servoing_mode) { unsupported = 1; break; }
        rc = cb->set_servoing_mode(u, &req, mode, &err);
        break;
    }
    case KORTEX_UID_GET_SERVOING_MODE: {
        uint32_t mode = 0;
        if (!cb->get_servoing_mode) { unsupported = 1; break; }
        rc = cb->get_servoing_mode(u, &req, &mode, &err);
        if (rc == 0) n = kortex_enc_u32_msg(KORTEX_MSG_SERVOING_MODE, mode, out, SCRATCH_CAP);
        break;
    }
    case KORTEX_UID_GET_ARM_STATE: {
        uint32_t st = 0;
        if (!cb->get_arm_state) { unsupported = 1; break; }
        rc = cb->get_arm_state(u, &req, &st, &err);
        if (rc == 0) n = kortex_enc_u32_msg(KORTEX_MSG_ARM_STATE, st, out, SCRATCH_CAP);
        break;
    }
    case KORTEX_UID_REFRESH_FEEDBACK: {
        kortex_feedback_t *v = &s->feedback;
        memset(v, 0, sizeof *v);
        if (!cb->refresh_feedback) { unsupported = 1; break; }
        rc = cb->refresh_feedback(u, &req, v, &err);
        if (rc == 0) n = kortex_enc_feedback(v, out, SCRATCH_CAP);
        break;
    }
    default: {
        size_t olen = 0;
        if (!cb->other) { unsupported = 1; break; }
        rc = cb->other(u, &req, f->payload, f->payload_len, out, SCRATCH_CAP, &olen, &err);
        n = olen <= SCRATCH_CAP ? (int)olen : KORTEX_E_NOSPACE;
        break;
    }
    }
    if (c->fd < 0) return; /* a callback dropped the connection */
    if (malformed) {
        s->st.rejected++;
        send_error_code(s, i, &f->h, c->session_id, KORTEX_ERR_PROTOCOL_CLIENT,
                        KORTEX_SUB_FRAME_DECODING_ERR, "payload did not parse");
    } else if (unsupported) {
        int known_svc = f->h.service_id >= KORTEX_SVC_SESSION && f->h.service_id <= KORTEX_SVC_BASE_CYCLIC;
        send_error_code(s, i, &f->h, c->session_id, KORTEX_ERR_PROTOCOL_CLIENT,
                        known_svc ? KORTEX_SUB_UNSUPPORTED_METHOD : KORTEX_SUB_UNSUPPORTED_SERVICE,
                        known_svc ? "UNSUPPORTED_METHOD" : "UNSUPPORTED_SERVICE");
    } else if (rc != 0) {
        send_error(s, i, &f->h, c->session_id, &err);
    } else if (n < 0) {
        send_error_code(s, i, &f->h, c->session_id, KORTEX_ERR_INTERNAL, KORTEX_SUB_METHOD_FAILED,
                        "response did not encode");
    } else {
        send_response(s, i, &f->h, out, (size_t)n);
    }
}

static int adopt(kortex_server_t *s, int fd, int64_t now)
{
    int i, one = 1;
    for (i = 0; i < s->p.max_conn && s->c[i].fd >= 0; i++) {}
    if (i == s->p.max_conn || set_nonblock(fd) < 0) {
        close(fd); /* full: refuse rather than queue */
        s->st.rejected++;
        return -1;
    }
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one); /* fails harmlessly on non-TCP */
    s->c[i].fd = fd;
    s->c[i].tx_len = 0;
    s->c[i].logged_in = 0;
    s->c[i].last_rx_us = now;
    kortex_stream_reset(s->c[i].rx);
    s->st.accepted++;
    return i;
}

int kortex_server_adopt(kortex_server_t *s, int fd)
{
    if (s == NULL || fd < 0) return -1;
    return adopt(s, fd, mono_us());
}

static void accept_all(kortex_server_t *s, int64_t now)
{
    int k;
    for (k = 0; k < 16; k++) {
        int fd = accept(s->lfd, NULL, NULL);
        if (fd < 0) return;
        adopt(s, fd, now);
    }
}

static int service_conn(kortex_server_t *s, int i)
{
    conn_t *c = &s->c[i];
    int handled = 0, k, r;
    kortex_frame_t f;
    int64_t now;

    r = kortex_stream_read_fd(c->rx, c->fd);
    if (r < 0) {
        /* Closed or failed: serve what already arrived is pointless, nobody reads. */
        close_conn(s, i);
        return 0;
    }
    now = mono_us();
    if (r > 0) {
        c->last_rx_us = now;
        c->inactive_fired = 0;
    }
    for (k = 0; k < FRAMES_PER_POLL && c->fd >= 0; k++) {
        int rc = kortex_stream_next(c->rx, &f);
        if (rc == 0) break;
        if (rc == KORTEX_E_MAGIC || rc == KORTEX_E_TOOLONG) {
            s->st.rejected++;
            close_conn(s, i);
            break;
        }
        if (rc < 0) {
            s->st.rejected++; /* one bad frame; its header is unknown so it cannot be answered */
            continue;
        }
        dispatch(s, i, &f, now);
        handled++;
    }
    return handled;
}

static void check_timers(kortex_server_t *s, int64_t now)
{
    int i;
    for (i = 0; i < s->p.max_conn; i++) {
        conn_t *c = &s->c[i];
        int64_t quiet;
        if (c->fd < 0) continue;
        quiet = now - c->last_rx_us;
        if (!c->logged_in) {
            if (quiet > LOGIN_TIMEOUT_US) {
                s->st.rejected++;
                close_conn(s, i);
            }
            continue;
        }
        if (c->session_timeout_ms && quiet > (int64_t)c->session_timeout_ms * 1000) {
            close_session(s, i);
            continue;
        }
        if (!c->inactive_fired && quiet > (int64_t)c->conn_timeout_ms * 1000) {
            c->inactive_fired = 1;
            s->st.inactivity++;
            if (s->cb.on_inactivity) s->cb.on_inactivity(s->cb.user, i, c->session_id);
        }
    }
}

int kortex_server_pollfds(const kortex_server_t *s, struct pollfd *fds, int max)
{
    int n = 0, i;
    if (n < max) {
        fds[n].fd = s->lfd;
        fds[n].events = POLLIN;
        fds[n].revents = 0;
        n++;
    }
    for (i = 0; i < s->p.max_conn && n < max; i++) {
        if (s->c[i].fd < 0) continue;
        fds[n].fd = s->c[i].fd;
        fds[n].events = (short)(POLLIN | (s->c[i].tx_len ? POLLOUT : 0));
        fds[n].revents = 0;
        n++;
    }
    return n;
}

int kortex_server_poll(kortex_server_t *s, int timeout_ms)
{
    struct pollfd fds[1 + KORTEX_SERVER_MAX_CONN];
    int idx[1 + KORTEX_SERVER_MAX_CONN];
    int n = 0, i, handled = 0, r;
    int64_t now = mono_us();

    if (timeout_ms < 0) timeout_ms = 0;
    /* Wake up in time for the next inactivity deadline. */
    for (i = 0; i < s->p.max_conn; i++) {
        conn_t *c = &s->c[i];
        if (c->fd >= 0 && c->logged_in && !c->inactive_fired) {
            int64_t left = (c->last_rx_us + (int64_t)c->conn_timeout_ms * 1000 - now) / 1000 + 1;
            if (left < timeout_ms) timeout_ms = left < 0 ? 0 : (int)left;
        }
    }
    fds[n].fd = s->lfd;
    fds[n].events = POLLIN;
    idx[n++] = -1;
    for (i = 0; i < s->p.max_conn; i++) {
        if (s->c[i].fd < 0) continue;
        fds[n].fd = s->c[i].fd;
        fds[n].events = (short)(POLLIN | (s->c[i].tx_len ? POLLOUT : 0));
        idx[n++] = i;
    }
    r = poll(fds, (nfds_t)n, timeout_ms);
    if (r < 0 && errno != EINTR) return KORTEX_E_IO;
    now = mono_us();
    if (r > 0) {
        if (fds[0].revents & (POLLERR | POLLNVAL)) return KORTEX_E_IO;
        for (i = 1; i < n; i++) {
            int ci = idx[i];
            if (s->c[ci].fd != fds[i].fd) continue;
            if (fds[i].revents & POLLOUT) flush(s, ci);
            if (s->c[ci].fd >= 0 && (fds[i].revents & (POLLIN | POLLHUP | POLLERR)))
                handled += service_conn(s, ci);
        }
        if (fds[0].revents & POLLIN) accept_all(s, now);
    }
    check_timers(s, mono_us());
    return handled;
}

int kortex_server_notify_action(kortex_server_t *s, uint32_t action_event,
                                const kortex_action_handle_t *handle)
{
    kortex_action_notification_t an;
    uint8_t buf[128];
    int i, k, n, count = 0;

    memset(&an, 0, sizeof an);
    an.action_event = action_event;
    if (handle) an.handle = *handle;
    n = kortex_enc_action_notification(&an, buf, sizeof buf);
    if (n < 0) return 0;
    for (i = 0; i < s->p.max_conn; i++) {
        conn_t *c = &s->c[i];
        if (c->fd < 0 || !c->logged_in) continue;
        for (k = 0; k < MAX_SUBS; k++) {
            kortex_header_t h;
            if (c->subs[k] == 0 || c->fd < 0) continue;
            /* Notification: service id in service_info (ActionTopic's), the handle in
             * the low 16 bits of message_info (protocol doc). */
            h = kortex_header_make(KORTEX_FRAME_NOTIFICATION, c->session_id, (uint16_t)c->subs[k],
                                   KORTEX_UID_ACTION_TOPIC);
            if (queue_frame(s, i, &h, buf, (size_t)n) == 0) count++;
        }
    }
    return count;
}
