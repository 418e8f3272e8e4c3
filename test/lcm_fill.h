/* lcm_fill: fills every duet LCM type with deterministic pseudo-random values, for
 * round-trip tests (unit) and bus exchange tests (integration). Header-only; the
 * filled messages point into static storage (strings, variable arrays). */
#ifndef DUET_TEST_LCM_FILL_H
#define DUET_TEST_LCM_FILL_H

#include <stdint.h>
#include <string.h>

#include "duet_arm_action_t.h"
#include "duet_arm_plan_t.h"
#include "duet_arm_state_t.h"
#include "duet_detection_list_t.h"
#include "duet_detection_t.h"
#include "duet_gripper_cmd_t.h"
#include "duet_heartbeat_t.h"
#include "duet_image_t.h"
#include "duet_operator_cmd_t.h"
#include "duet_planner_status_t.h"
#include "duet_sim_object_t.h"
#include "duet_sim_truth_t.h"
#include "duet_twist_cmd_t.h"

static uint64_t fill_state = 88172645463325252ull;
static uint64_t fill_u64(void)
{
    fill_state ^= fill_state << 13; fill_state ^= fill_state >> 7; fill_state ^= fill_state << 17;
    return fill_state;
}
static double fill_d(void) { return (double)(int64_t)fill_u64() / 9.2e18 * 10.0; }
static float fill_f(void) { return (float)fill_d(); }
static int8_t fill_i8(void) { return (int8_t)fill_u64(); }
static int32_t fill_i32(void) { return (int32_t)fill_u64(); }
static int64_t fill_i64(void) { return (int64_t)fill_u64(); }
static void fill_darr(double *a, int n) { for (int i = 0; i < n; i++) a[i] = fill_d(); }
static char fill_strbuf[8][64];
static char *fill_str(int slot)
{
    int n = (int)(fill_u64() % 40);
    for (int i = 0; i < n; i++) fill_strbuf[slot][i] = (char)('a' + fill_u64() % 26);
    fill_strbuf[slot][n] = '\0';
    return fill_strbuf[slot];
}

static void fill_heartbeat(duet_heartbeat_t *m)
{
    m->utime = fill_i64(); m->process = fill_str(0); m->pid = fill_i32(); m->state = fill_i8();
    m->message = fill_str(1); m->uptime_us = fill_i64(); m->rx_messages = fill_i64(); m->rx_rejected = fill_i64();
}
static void fill_arm_state(duet_arm_state_t *m)
{
    m->utime = fill_i64(); m->feedback_utime = fill_i64(); m->seq = fill_i64(); m->arm = fill_i8();
    m->link = fill_i8(); m->fresh = (int8_t)(fill_u64() & 1);
    fill_darr(m->q, 6); fill_darr(m->qd, 6); fill_darr(m->tool_xyz, 3); fill_darr(m->tool_euler, 3);
    m->has_twist = 1; fill_darr(m->tool_twist, 6); m->gripper = fill_d(); m->arm_mode = fill_i32();
    m->fault_bank_a = fill_i64(); m->fault_bank_b = fill_i64(); m->faulted = 1; m->fault_text = fill_str(2);
}
static void fill_twist(duet_twist_cmd_t *m)
{
    m->utime = fill_i64(); m->seq = fill_i64(); m->arm = fill_i8(); fill_darr(m->linear, 3); fill_darr(m->angular, 3);
}
static void fill_gripper(duet_gripper_cmd_t *m)
{
    m->utime = fill_i64(); m->seq = fill_i64(); m->arm = fill_i8(); m->position = fill_d();
}
static void fill_action(duet_arm_action_t *m) { m->utime = fill_i64(); m->arm = fill_i8(); m->action = fill_i8(); }
static void fill_operator(duet_operator_cmd_t *m)
{
    m->utime = fill_i64(); m->seq = fill_i64(); m->sender = fill_str(7); m->command = fill_i8(); m->speed = fill_d();
}
static uint8_t fill_bytes[2][4096];
static void fill_image(duet_image_t *m)
{
    m->utime = fill_i64(); m->seq = fill_i64(); m->width = fill_i32(); m->height = fill_i32();
    m->fx = fill_d(); m->fy = fill_d(); m->cx = fill_d(); m->cy = fill_d();
    m->color_encoding = fill_i8(); m->color_size = (int32_t)(fill_u64() % 4096);
    for (int i = 0; i < m->color_size; i++) fill_bytes[0][i] = (uint8_t)fill_u64();
    m->color = fill_bytes[0];
    m->depth_encoding = fill_i8(); m->depth_scale = fill_d(); m->depth_size = (int32_t)(fill_u64() % 4096);
    for (int i = 0; i < m->depth_size; i++) fill_bytes[1][i] = (uint8_t)fill_u64();
    m->depth = fill_bytes[1];
}
static void fill_detection(duet_detection_t *m)
{
    m->cls = fill_i8(); m->score = fill_f(); m->px_cx = fill_d(); m->px_cy = fill_d(); m->px_w = fill_d();
    m->px_h = fill_d(); m->px_angle = fill_d(); fill_darr(m->xyz_cam, 3); fill_darr(m->xyz_base_left, 3);
    m->yaw = fill_d(); m->size = fill_d(); m->depth_m = fill_f();
}
static duet_detection_t fill_dets[8];
static void fill_detection_list(duet_detection_list_t *m)
{
    m->utime = fill_i64(); m->frame_utime = fill_i64(); m->frame_seq = fill_i64(); m->latency_ms = fill_f();
    m->num = (int32_t)(fill_u64() % 8);
    for (int i = 0; i < m->num; i++) fill_detection(&fill_dets[i]);
    m->detections = fill_dets;
}
static void fill_arm_plan(duet_arm_plan_t *m, int slot)
{
    m->state = fill_i8(); m->lock = 1; m->object_id = fill_i32(); m->safety = fill_i8();
    m->safety_reason = fill_str(3 + slot); m->speed_scale = fill_d();
    fill_darr(m->tool_xyz, 3); fill_darr(m->goal_xyz, 3); m->pos_err = fill_d(); m->yaw_err = fill_d();
    fill_darr(m->f_att, 3); fill_darr(m->f_rep, 3); fill_darr(m->f_home, 3); fill_darr(m->f_damp, 3);
    fill_darr(m->f_total, 3); fill_darr(m->v_cmd, 3); fill_darr(m->w_cmd, 3); m->gripper_cmd = fill_d();
}
static void fill_planner_status(duet_planner_status_t *m)
{
    m->utime = fill_i64(); m->tick = fill_i64(); m->mode = fill_i8();
    fill_arm_plan(&m->arms[0], 0); fill_arm_plan(&m->arms[1], 1);
    m->d_min = fill_d(); m->d_stop = fill_d(); m->d_slow = fill_d(); m->closest_left = fill_i8();
    m->closest_right = fill_i8(); fill_darr(m->closest_xyz_left, 3); fill_darr(m->closest_xyz_right, 3);
    for (int i = 0; i < 7; i++) fill_darr(m->dist[i], 7);
    m->tick_us = fill_f(); m->objects_sorted = fill_i32(); m->objects_known = fill_i32();
    m->operator_mode = fill_i8(); m->speed_scale = fill_d(); m->operator_seq = fill_i64();
    m->operator_sender = fill_str(6); m->operator_verdict = fill_i8();
}
static void fill_sim_object(duet_sim_object_t *m)
{
    m->id = fill_i32(); m->cls = fill_i8(); m->state = fill_i8(); fill_darr(m->xyz, 3); m->yaw = fill_d();
    m->size = fill_d(); m->times_grasped = fill_i32();
}
static duet_sim_object_t fill_objs[16];
static void fill_sim_truth(duet_sim_truth_t *m)
{
    /* Zero first: fields added later stay defined (and round-trip) without edits here. */
    memset(m, 0, sizeof *m);
    m->utime = fill_i64(); m->sim_time_us = fill_i64(); m->d_min = fill_d(); m->contacts = fill_i32();
    m->sorted = fill_i32(); m->remaining = fill_i32(); m->arm_faulted[0] = 1; m->arm_faulted[1] = 0;
    fill_darr(m->tool_xyz[0], 3); fill_darr(m->tool_xyz[1], 3); fill_darr(m->tool_speed, 2);
    m->last_cmd_sim_us[0] = fill_i64(); m->last_cmd_sim_us[1] = fill_i64();
    m->stopped_sim_us[0] = fill_i64(); m->stopped_sim_us[1] = fill_i64();
    m->num_objects = (int32_t)(fill_u64() % 16);
    for (int i = 0; i < m->num_objects; i++) fill_sim_object(&fill_objs[i]);
    m->objects = fill_objs;
}

#endif
