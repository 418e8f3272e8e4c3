/* bench_auth: the cost of sealing and opening a bus message (src/common/auth.h) against
 * encoding the same message, the work every publish already does (the baseline, in
 * the same run). One ARM_STATE (the largest safety message at 50 Hz per arm).
 * Ends with: BENCH bus mac_us=... seal_us=... open_us=... encode_us=... ratio_encode=... */
#include <stdio.h>
#include <string.h>

#include "common/auth.h"
#include "common/clock.h"
#include "duet_arm_state_t.h"

#define N 200000

int main(void)
{
    duet_arm_state_t s;
    memset(&s, 0, sizeof s);
    s.fault_text = (char *)"";
    for (int i = 0; i < 6; i++)
        s.q[i] = 0.1 * i;
    static uint8_t buf[1024];
    auth_t tx = {0}, rx = {0};
    const uint8_t key[AUTH_KEY_BYTES] = {7};
    auth_set_key(&tx, key);
    auth_set_key(&rx, key);
    auth_set_self(&tx, AUTH_SENDER_KORTEX_LEFT, 1);
    int len = 0;
    int64_t t0 = clock_mono_us();
    for (int i = 0; i < N; i++) {
        s.seq = i;
        len = duet_arm_state_t_encode(buf, 0, (int)sizeof buf - AUTH_TRAILER_BYTES, &s);
    }
    int64_t t1 = clock_mono_us();
    int n = 0;
    for (int i = 0; i < N; i++)
        n = auth_seal(&tx, "ARM_STATE_LEFT", buf, len, (int)sizeof buf);
    int64_t t2 = clock_mono_us();
    /* Open what was sealed last, as a new receiver each time (the replay check passes). */
    int ok = 0, pl;
    auth_sender_t who;
    for (int i = 0; i < N; i++) {
        rx.peer[AUTH_SENDER_KORTEX_LEFT].seen = 0;
        ok += auth_open(&rx, "ARM_STATE_LEFT", buf, n, &pl, &who) == AUTH_OK;
    }
    int64_t t3 = clock_mono_us();
    double enc = (double)(t1 - t0) / N, seal = (double)(t2 - t1) / N, open = (double)(t3 - t2) / N;
    printf("message %d bytes sealed to %d; %d of %d opened\n", len, n, ok, N);
    printf("BENCH bus mac_us=%.3f seal_us=%.3f open_us=%.3f encode_us=%.3f ratio_encode=%.2f\n", seal + open, seal,
           open, enc, (seal + open) / (enc > 0 ? enc : 1e-9));
    return ok == N ? 0 : 1;
}
