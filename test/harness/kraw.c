/* kraw: see kraw.h. */
#include "harness/kraw.h"

#include <errno.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "common/clock.h"
#include "harness/harness.h"

int kraw_open(kraw_t *r, int port)
{
    memset(r, 0, sizeof *r);
    r->fd = harness_tcp_connect(port, 1);
    if (r->fd < 0)
        return -1;
    r->rx = kortex_stream_create();
    if (r->rx == NULL) {
        close(r->fd);
        r->fd = -1;
        return -1;
    }
    return 0;
}

void kraw_close(kraw_t *r)
{
    if (r->fd >= 0)
        close(r->fd);
    kortex_stream_destroy(r->rx);
    r->fd = -1;
    r->rx = NULL;
}

int kraw_request(kraw_t *r, uint16_t session, uint16_t msg, uint32_t uid, const uint8_t *p, int n)
{
    uint8_t fr[KORTEX_MSG_MAX + 64];
    kortex_header_t h = kortex_header_make(KORTEX_FRAME_REQUEST, session, msg, uid);
    int m = kortex_frame_encode(&h, p, n > 0 ? (size_t)n : 0, fr, sizeof fr);
    if (m <= 0 || send(r->fd, fr, (size_t)m, MSG_NOSIGNAL) != (ssize_t)m)
        return -1;
    r->last_tx_us = clock_mono_us();
    return 0;
}

int kraw_send(kraw_t *r, uint32_t uid, const uint8_t *p, int n)
{
    r->msg++;
    return kraw_request(r, r->session, r->msg, uid, p, n) == 0 ? r->msg : -1;
}

int kraw_poll(kraw_t *r, kortex_frame_t *f)
{
    if (!r->eof) {
        int rc = kortex_stream_read_fd(r->rx, r->fd);
        if (rc == KORTEX_E_CLOSED || (rc == KORTEX_E_IO && errno == ECONNRESET))
            r->eof = 1;
        else if (rc < 0)
            return rc;
    }
    int rc = kortex_stream_next(r->rx, f);
    if (rc != 0)
        return rc;
    return r->eof ? KORTEX_E_CLOSED : 0;
}
