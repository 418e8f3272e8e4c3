/* sim_kortex: one simulated arm's Kortex endpoint: the kortex server core
 * (src/kortex/kortex_server.h) on its own loopback port, its callbacks wired to the
 * firmware model (arm_fw) and the gripper of the world. Wire units (m, m/s, deg,
 * deg/s) are converted here; the model works in rad.
 *
 * Behaviour (kortex-protocol.md): twists in BASE, TOOL or MIXED frames (MIXED: linear
 * in base, angular in tool); joint speeds; gripper POSITION (0 open .. 1 closed) and
 * SPEED (-1..1, positive opens) modes; Stop, ApplyEmergencyStop, ClearFaults; Home
 * through ReadAllActions / ExecuteActionFromReference / ActionTopic notifications
 * (ACTION_START, then ACTION_END or ACTION_ABORT); GetMeasuredJointAngles (deg wrapped
 * to [0, 360)), GetMeasuredCartesianPose, GetMeasuredGripperMovement, GetArmState,
 * BaseCyclic RefreshFeedback; Get/SetServoingMode (high-level commands need
 * SINGLE_LEVEL_SERVOING, as on the arm); the connection inactivity stop, of the
 * session that commanded the motion only (a viewer's session ending or going quiet
 * does not stop what a driver commanded). A refused
 * command gets the firmware's error (ROBOT_IN_FAULT, ROBOT_IN_EMERGENCY_STOP,
 * WRONG_SERVOING_MODE, INVALID_PARAM).
 * Timing: the server's timers (inactivity) run on the monotonic wall clock, like the
 * client's keepalives; everything the arm does runs on sim time.
 */
#ifndef DUET_SIM_KORTEX_H
#define DUET_SIM_KORTEX_H

#include <stdint.h>

#include "arm_fw.h"
#include "world.h"
#include "kortex/kortex_server.h"

#define SIM_KORTEX_HOME_ID 2 /* identifier of the "Home" action */

typedef struct {
    kortex_server_t *srv;
    arm_fw_t *fw;
    world_t  *world;
    int       arm;
    uint32_t  servoing_mode;     /* KORTEX_SERVOING_* */
    uint32_t  frame_id;
    int64_t   last_twist_sim_us; /* sim time of the last accepted twist, -1 never */
    int64_t   last_cmd_sim_us;   /* any accepted motion/gripper command */
    int64_t   last_motion_sim_us;/* sim time of the last non-zero twist, -1 never */
    int64_t   halt_sim_us;       /* first zero twist, Stop or inactivity stop after it, -1 none */
    int64_t   max_gap_us;        /* longest time a non-zero twist ran without a newer command
                                    or a halt (us of sim time): what a deadman must bound */
    int       moving_cmd;        /* the last command was a non-zero twist */
    /* The session whose command the arm is executing (twist, joint speeds, Home):
     * its connection inactivity timeout or its end stops the arm; another
     * session's does not ("stops any movements initiated from this session"). */
    int       owner_conn;        /* -1: no motion commanded since the last halt */
    uint16_t  owner_session;
    int64_t   twists, refused;
    double    sim_time;          /* s, kept current by the owner */
} sim_kortex_t;

/* Starts serving arm `arm` on host:port with the accepted credentials. Returns 0, or
 * a negative KORTEX_E_* with a reason in err (e.g. the port is taken). */
int  sim_kortex_start(sim_kortex_t *k, const char *host, int port, const char *user,
                      const char *password, arm_fw_t *fw, world_t *world, int arm,
                      char *err, int err_len);
void sim_kortex_stop(sim_kortex_t *k);
/* Handles what is ready (timeout_ms 0: never waits) and forwards the arm's action
 * events as notifications. Returns requests handled or a negative KORTEX_E_*. */
int  sim_kortex_poll(sim_kortex_t *k, int timeout_ms, double sim_time);

#endif
