/* lockstep: the planner core (control_t, the object duet-control runs) against the
 * simulated cell (simloop: the ODE world and both arms' firmware models), tick by tick
 * on sim time, without the bus, the Kortex link or the detector: deterministic and as
 * fast as the CPU allows. Shared by test/bench/bench_cell and test_control_restart.
 *
 * Arm states come straight from the firmware models (connected, fresh, the reported
 * twist); detections from the ground truth: every part on the table, in the left base
 * frame, every det_period_us, with seeded Gaussian position noise (sigma in x and y,
 * half of it in z; 0 = exact).
 *
 * A loaded or distant cell is late both ways: with state_delay_ticks the planner gets
 * each arm state that many control ticks after the firmware had it (feedback_utime says
 * when), with cmd_delay_ticks the firmware gets each tick's commands that many ticks
 * after the planner sent them (both 0 after lockstep_init; at most LOCKSTEP_MAX_DELAY).
 *
 * The caller owns the simloop (initialised) and the config; lockstep_t holds the
 * clocks, sequence numbers, noise state, the delay lines and the last tick's commands
 * (out).
 */
#ifndef DUET_TEST_LOCKSTEP_H
#define DUET_TEST_LOCKSTEP_H

#include <stdint.h>

#include "common/config.h"
#include "control/control.h"
#include "sim/simloop.h"

#define LOCKSTEP_MAX_DELAY 16

typedef struct {
    simloop_t           *sim;
    const duet_config_t *cfg;
    int64_t  period_us;          /* control period */
    int64_t  det_period_us;      /* detections period */
    double   det_sigma;          /* m */
    uint64_t rng;                /* xorshift state of the noise */
    int64_t  seq, det_seq, next_ctl, next_det;
    duet_detection_t dets[WORLD_MAX_OBJECTS];
    control_out_t    out;        /* the last tick's commands and status */
    int      state_delay_ticks, cmd_delay_ticks;   /* 0 .. LOCKSTEP_MAX_DELAY */
    /* The delay lines, by seq % (LOCKSTEP_MAX_DELAY + 1): each tick's arm states and
     * commands, per arm. */
    duet_arm_state_t state_line[LOCKSTEP_MAX_DELAY + 1][2];
    struct {
        duet_twist_cmd_t   twist;
        duet_gripper_cmd_t gripper;
        int                send_gripper;
    } cmd_line[LOCKSTEP_MAX_DELAY + 1][2];
} lockstep_t;

/* Clocks at 0; seed (any) starts the noise. */
void lockstep_init(lockstep_t *ls, simloop_t *sim, const duet_config_t *cfg, int64_t period_us,
                   int64_t det_period_us, double det_sigma, uint64_t seed);
/* The unit tests' cell: the scenario file at path in a simloop (camera off), then
 * lockstep_init at 100 Hz control, 30 Hz exact detections (no noise). Returns 0, or -1
 * with err (n bytes) saying why. */
int  lockstep_start(lockstep_t *ls, simloop_t *sim, const duet_config_t *cfg, const char *path, char *err, int n);
/* Arm `arm`'s state as its driver would publish it at utime (us). */
void lockstep_arm_state(const lockstep_t *ls, int arm, int64_t utime, duet_arm_state_t *m);
/* The ground-truth detections into ls->dets; returns how many. */
int  lockstep_detections(lockstep_t *ls);
/* At the control rate: the planner's inputs, its tick, and its twists and gripper
 * commands to the firmware models (c NULL: no planner; the arms get zero twists, as
 * the driver's deadman sends). Returns 1 when c ticked (ls->out holds its commands).
 * The physics step is the caller's (simloop_step), after it has looked at the tick. */
int  lockstep_tick(lockstep_t *ls, control_t *c);

#endif
