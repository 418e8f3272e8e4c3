/* libFuzzer target for the Kortex codec: TCP stream reassembly (split points taken
 * from the input), the Frame/Header parser and every payload decoder, plus
 * re-encoding of whatever decoded (encoders must accept any decoded value).
 * Built with clang -fsanitize=fuzzer,address,undefined (src/kortex/module.mk).
 *
 * FUZZ_KORTEX_WRITE_SEEDS=DIR: at start-up, writes one valid frame per message
 * type into DIR as a seed corpus.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "kortex/kortex_codec.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerInitialize(int *argc, char ***argv);

static kortex_stream_t *g_stream;

static void decode_all(const uint8_t *p, size_t n)
{
    static uint8_t out[65536];
    union {
        kortex_error_t e; kortex_session_info_t si; kortex_twist_command_t tw;
        kortex_joint_speeds_t js; kortex_gripper_command_t gc; kortex_gripper_t g;
        kortex_gripper_request_t gr; kortex_pose_t po; kortex_joint_angles_t ja;
        kortex_action_handle_t ah; kortex_action_list_t al; kortex_action_notification_t an;
        kortex_feedback_t fb;
    } u;
    uint32_t v;
    int k;
    if (kortex_dec_error(p, n, &u.e) == 0) (void)kortex_enc_error(&u.e, out, sizeof out);
    if (kortex_dec_session_info(p, n, &u.si) == 0) (void)kortex_enc_session_info(&u.si, out, sizeof out);
    if (kortex_dec_twist_command(p, n, &u.tw) == 0) (void)kortex_enc_twist_command(&u.tw, out, sizeof out);
    if (kortex_dec_joint_speeds(p, n, &u.js) == 0) (void)kortex_enc_joint_speeds(&u.js, out, sizeof out);
    if (kortex_dec_gripper_command(p, n, &u.gc) == 0) (void)kortex_enc_gripper_command(&u.gc, out, sizeof out);
    if (kortex_dec_gripper(p, n, &u.g) == 0) (void)kortex_enc_gripper(&u.g, out, sizeof out);
    if (kortex_dec_gripper_request(p, n, &u.gr) == 0) (void)kortex_enc_gripper_request(&u.gr, out, sizeof out);
    if (kortex_dec_pose(p, n, &u.po) == 0) (void)kortex_enc_pose(&u.po, out, sizeof out);
    if (kortex_dec_joint_angles(p, n, &u.ja) == 0) (void)kortex_enc_joint_angles(&u.ja, out, sizeof out);
    if (kortex_dec_action_handle(p, n, &u.ah) == 0) (void)kortex_enc_action_handle(&u.ah, out, sizeof out);
    if (kortex_dec_action_list(p, n, &u.al) == 0) (void)kortex_enc_action_list(&u.al, out, sizeof out);
    if (kortex_dec_action_notification(p, n, &u.an) == 0)
        (void)kortex_enc_action_notification(&u.an, out, sizeof out);
    if (kortex_dec_feedback(p, n, &u.fb) == 0) (void)kortex_enc_feedback(&u.fb, out, sizeof out);
    for (k = KORTEX_MSG_SERVOING_MODE; k <= KORTEX_MSG_ARM_STATE; k++)
        if (kortex_dec_u32_msg(k, p, n, &v) == 0) (void)kortex_enc_u32_msg(k, v, out, sizeof out);
    (void)kortex_dec_empty(p, n);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    kortex_frame_t f;
    size_t pos = 0, chunk;
    int rc, guard = 0;

    /* 1. As a bare Frame and as a bare payload. */
    if (kortex_frame_decode(data, size, &f) == 0) decode_all(f.payload, f.payload_len);
    decode_all(data, size);

    /* 2. As a TCP byte stream, fed in chunks whose size the first byte picks. */
    if (size == 0) return 0;
    chunk = (size_t)(data[0] % 16) + 1;
    kortex_stream_reset(g_stream);
    pos = 1;
    while (pos <= size && guard++ < 100000) {
        size_t n = size - pos < chunk ? size - pos : chunk;
        if (kortex_stream_feed(g_stream, data + pos, n) < 0) break;
        pos += n;
        while ((rc = kortex_stream_next(g_stream, &f)) != 0) {
            if (rc == KORTEX_E_MAGIC || rc == KORTEX_E_TOOLONG) goto out;
            if (rc == 1) decode_all(f.payload, f.payload_len);
        }
        if (n == 0) break;
    }
out:
    return 0;
}

static void write_seed(const char *dir, const char *name, uint32_t uid, const uint8_t *p, int n)
{
    uint8_t fr[4096];
    char path[512];
    FILE *fp;
    kortex_header_t h = kortex_header_make(KORTEX_FRAME_REQUEST, 1, 7, uid);
    int m;
    if (n < 0) return;
    m = kortex_frame_encode(&h, p, (size_t)n, fr + 1, sizeof fr - 1);
    if (m < 0) return;
    fr[0] = 5; /* chunk size selector */
    snprintf(path, sizeof path, "%s/%s", dir, name);
    fp = fopen(path, "wb");
    if (fp == NULL) return;
    fwrite(fr, 1, (size_t)m + 1, fp);
    fclose(fp);
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    const char *dir = getenv("FUZZ_KORTEX_WRITE_SEEDS");
    (void)argc;
    (void)argv;
    g_stream = kortex_stream_create();
    if (g_stream == NULL) abort();
    if (dir && *dir) {
        static uint8_t b[KORTEX_MSG_MAX];
        static kortex_feedback_t fb;
        static kortex_action_list_t al;
        kortex_session_info_t si = { "admin", "admin", 10000, 2000 };
        kortex_twist_command_t tw = { 3, { 0.1f, 0.2f, 0.3f }, { 1.f, 2.f, 3.f }, 0 };
        kortex_gripper_command_t gc;
        kortex_joint_angles_t ja;
        kortex_error_t e = { 3, 22, "robot in fault" };
        int i;
        memset(&gc, 0, sizeof gc);
        gc.mode = 3; gc.gripper.n = 1; gc.gripper.finger[0].finger_identifier = 1; gc.gripper.finger[0].value = 0.5f;
        memset(&ja, 0, sizeof ja);
        ja.n = 6;
        for (i = 0; i < 6; i++) { ja.joint[i].joint_identifier = (uint32_t)i; ja.joint[i].value = 10.f * (float)i; }
        fb.frame_id = 9; fb.n_actuators = 6; fb.has_gripper = 1; fb.gripper_position = 40.f;
        fb.base.fault_bank_a = 1;
        for (i = 0; i < 6; i++) fb.actuator[i].position = 30.f * (float)i;
        al.n = 2; strcpy(al.action[0].name, "Home"); al.action[0].handle.identifier = 2;
        strcpy(al.action[1].name, "Retract");
        write_seed(dir, "session", KORTEX_UID_CREATE_SESSION, b, kortex_enc_session_info(&si, b, sizeof b));
        write_seed(dir, "twist", KORTEX_UID_SEND_TWIST_COMMAND, b, kortex_enc_twist_command(&tw, b, sizeof b));
        write_seed(dir, "gripper", KORTEX_UID_SEND_GRIPPER_COMMAND, b, kortex_enc_gripper_command(&gc, b, sizeof b));
        write_seed(dir, "joints", KORTEX_UID_GET_MEASURED_JOINT_ANGLES, b, kortex_enc_joint_angles(&ja, b, sizeof b));
        write_seed(dir, "feedback", KORTEX_UID_REFRESH_FEEDBACK, b, kortex_enc_feedback(&fb, b, sizeof b));
        write_seed(dir, "actions", KORTEX_UID_READ_ALL_ACTIONS, b, kortex_enc_action_list(&al, b, sizeof b));
        write_seed(dir, "error", KORTEX_UID_SEND_TWIST_COMMAND, b, kortex_enc_error(&e, b, sizeof b));
        write_seed(dir, "empty", KORTEX_UID_KEEP_ALIVE, b, 0);
    }
    return 0;
}
