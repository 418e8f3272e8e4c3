/* kraw: a raw Kortex client for the tests of Kortex servers (the fake arm,
 * test/unit/test_kortex_arm.h; duet-sim's endpoint, sim/sim_kortex.h; the server core):
 * one non-blocking TCP socket to 127.0.0.1, request frames built by hand and written in
 * one send, answers reassembled by the production stream (kortex/kortex_codec.h). It
 * sends nothing of its own (no keepalives), so a test controls every byte and every
 * silence. No CMocka here (the benches and drills link the harness too): callers assert
 * on the return values. */
#ifndef DUET_HARNESS_KRAW_H
#define DUET_HARNESS_KRAW_H

#include <stdint.h>

#include "kortex/kortex_codec.h"

typedef struct {
    int fd;               /* non-blocking; -1 when closed */
    kortex_stream_t *rx;  /* the server's frames, reassembled (owned) */
    int eof;              /* the server closed or reset the connection */
    uint16_t session;     /* kraw_send's session id (0 until the test sets it) */
    uint16_t msg;         /* kraw_send's last message id */
    int64_t last_tx_us;   /* clock_mono_us() of the last request written */
} kraw_t;

/* Connects to 127.0.0.1:port, every field zero but fd and rx. Returns 0, or -1 (r then
 * needs no kraw_close). */
int kraw_open(kraw_t *r, int port);
/* Closes the socket and frees the stream. */
void kraw_close(kraw_t *r);
/* Writes one request frame with the header fields given and the n payload bytes at p
 * (none when n <= 0), in one send. Returns 0, or -1 (too big, or the send fell short). */
int kraw_request(kraw_t *r, uint16_t session, uint16_t msg, uint32_t uid, const uint8_t *p, int n);
/* kraw_request in r's own session with the next message id: returns that id (> 0),
 * or -1. */
int kraw_send(kraw_t *r, uint32_t uid, const uint8_t *p, int n);
/* Reads what the socket has, without waiting, and takes the next whole frame into *f
 * (its payload valid until the next call). Returns 1 (a frame), 0 (none yet),
 * KORTEX_E_CLOSED once the server closed the connection and no frame is left (r->eof),
 * or another KORTEX_E_* (a read error, a stream out of sync). */
int kraw_poll(kraw_t *r, kortex_frame_t *f);

#endif
