/* libFuzzer target for the Kortex server core: the input is a byte stream from a
 * client (over a socketpair adopted by a fresh server each run), optionally after a
 * valid CreateSession so that logged-in dispatch is reached (session id 1 on a
 * fresh server). Every callback is the minimal arm of test/unit/test_kortex_arm.h.
 * Checks: no crash, no leak, no undefined behaviour, every frame answered or the
 * connection closed.
 *
 * Input: byte 0 bit 0 = log in first, bit 1 = send an action notification after;
 * the rest is written to the server as is.
 * FUZZ_KORTEX_WRITE_SEEDS=DIR writes a few logged-in request streams as seeds.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "kortex/kortex_server.h"
#include "unit/test_kortex_arm.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerInitialize(int *argc, char ***argv);

static uint8_t g_login[256];
static int g_login_len;

static int frame(uint8_t *out, size_t cap, uint16_t session, uint16_t msg, uint32_t uid,
                 const uint8_t *p, int n)
{
    kortex_header_t h = kortex_header_make(KORTEX_FRAME_REQUEST, session, msg, uid);
    return kortex_frame_encode(&h, p, n > 0 ? (size_t)n : 0, out, cap);
}

static void drain(int fd)
{
    uint8_t junk[4096];
    while (read(fd, junk, sizeof junk) > 0) {}
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    karm_t a;
    int sv[2], k;
    if (size < 1) return 0;
    karm_init(&a);
    if (karm_start_n(&a, 0, "admin", "admin", 1) < 0) abort();
    if (socketpair(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK, 0, sv) < 0) abort();
    if (kortex_server_adopt(a.srv, sv[0]) < 0) abort();
    if (data[0] & 1) (void)!write(sv[1], g_login, (size_t)g_login_len);
    if (size > 1) (void)!write(sv[1], data + 1, size - 1);
    for (k = 0; k < 4; k++) {
        karm_step(&a, 0);
        drain(sv[1]);
    }
    if (data[0] & 2) {
        kortex_action_handle_t h = { 2, KORTEX_ACTION_REACH_JOINT_ANGLES, 0 };
        kortex_server_notify_action(a.srv, KORTEX_ACTION_END, &h);
        drain(sv[1]);
    }
    close(sv[1]);
    karm_step(&a, 0);
    karm_stop_server(&a);
    return 0;
}

static void write_seed(const char *dir, const char *name, const uint8_t *p, size_t n)
{
    char path[512];
    FILE *fp;
    snprintf(path, sizeof path, "%s/%s", dir, name);
    fp = fopen(path, "wb");
    if (fp == NULL) return;
    fwrite(p, 1, n, fp);
    fclose(fp);
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    const char *dir = getenv("FUZZ_KORTEX_WRITE_SEEDS");
    kortex_session_info_t si = { "admin", "admin", 10000, 2000 };
    uint8_t pl[KORTEX_MSG_MAX];
    int n;
    (void)argc;
    (void)argv;
    (void)karm_start; /* the header's 4-connection variant is not used here */
    n = kortex_enc_session_info(&si, pl, sizeof pl);
    g_login_len = frame(g_login, sizeof g_login, 0, 1, KORTEX_UID_CREATE_SESSION, pl, n);
    if (g_login_len < 0) abort();
    if (dir && *dir) {
        static const uint32_t uids[] = {
            KORTEX_UID_SEND_TWIST_COMMAND, KORTEX_UID_SEND_GRIPPER_COMMAND, KORTEX_UID_REFRESH_FEEDBACK,
            KORTEX_UID_READ_ALL_ACTIONS, KORTEX_UID_ACTION_TOPIC, KORTEX_UID_EXECUTE_ACTION_FROM_REFERENCE,
            KORTEX_UID_STOP, KORTEX_UID_GET_MEASURED_JOINT_ANGLES, KORTEX_UID_KEEP_ALIVE,
            KORTEX_UID_CLOSE_SESSION, KORTEX_UID_UNSUBSCRIBE, KORTEX_UID_CLEAR_FAULTS,
        };
        uint8_t buf[8192];
        size_t i, len;
        for (i = 0; i < sizeof uids / sizeof uids[0]; i++) {
            kortex_twist_command_t tw = { 3, { 0.1f, 0.f, 0.f }, { 0.f, 0.f, 5.f }, 0 };
            kortex_action_handle_t ah = { 2, 7, 0 };
            char name[32];
            int m = 0;
            if (uids[i] == KORTEX_UID_SEND_TWIST_COMMAND) m = kortex_enc_twist_command(&tw, pl, sizeof pl);
            if (uids[i] == KORTEX_UID_EXECUTE_ACTION_FROM_REFERENCE) m = kortex_enc_action_handle(&ah, pl, sizeof pl);
            if (uids[i] == KORTEX_UID_READ_ALL_ACTIONS) m = kortex_enc_u32_msg(KORTEX_MSG_REQUESTED_ACTION_TYPE, 7, pl, sizeof pl);
            if (uids[i] == KORTEX_UID_UNSUBSCRIBE) m = kortex_enc_u32_msg(KORTEX_MSG_NOTIFICATION_HANDLE, 1, pl, sizeof pl);
            buf[0] = 3; /* log in first, notify after */
            len = 1;
            n = frame(buf + len, sizeof buf - len, 1, 2, uids[i], pl, m);
            if (n > 0) len += (size_t)n;
            n = frame(buf + len, sizeof buf - len, 1, 3, KORTEX_UID_KEEP_ALIVE, NULL, 0);
            if (n > 0) len += (size_t)n;
            snprintf(name, sizeof name, "srv-%05x", (unsigned)uids[i]);
            write_seed(dir, name, buf, len);
        }
        /* Frames the server answers although it refuses them: a PING (not a request)
         * and a header of version 2 (frame_info's top nibble). */
        {
            kortex_header_t h = kortex_header_make(KORTEX_FRAME_PING, 1, 4, KORTEX_UID_STOP);
            buf[0] = 1;
            n = kortex_frame_encode(&h, (const uint8_t *)"\x08\x01", 2, buf + 1, sizeof buf - 1);
            if (n > 0) write_seed(dir, "srv-ping", buf, (size_t)n + 1);
            h.frame_type = KORTEX_FRAME_REQUEST;
            n = kortex_frame_encode(&h, (const uint8_t *)"\x08\x01", 2, buf + 1, sizeof buf - 1);
            if (n > 1 + 12 + 2 + 4 && buf[1 + 12 + 2 + 4] == 0x11) {
                buf[1 + 12 + 2 + 4] = 0x21;
                write_seed(dir, "srv-version2", buf, (size_t)n + 1);
            }
        }
    }
    return 0;
}
