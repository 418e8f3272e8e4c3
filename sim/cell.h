/* cell: the simulated cell's parameters derived from the duet configuration: arm
 * placement, table, bins under the drop poses, the arms' initial and Home joint
 * angles (IK of the configured home poses, tool pointing down), firmware limits.
 * Start-up code only (it runs an iterative IK); no I/O.
 */
#ifndef DUET_SIM_CELL_H
#define DUET_SIM_CELL_H

#include "common/config.h"
#include "arm_fw.h"
#include "world.h"

typedef struct {
    world_params_t  world;
    arm_fw_params_t fw[WORLD_NARMS];
    double          home_yaw;   /* rad, tool yaw of the Home pose (Euler z, own base) */
} cell_params_t;

/* Fills *out from cfg. Returns 0, or -1 with a one-line reason in err (a home pose
 * the arm cannot reach). */
int cell_params_from_config(const duet_config_t *cfg, cell_params_t *out, char *err, int err_len);

/* The tool-down orientation used for home poses: Euler (0, 180 deg, yaw). */
m3_t cell_tool_down(double yaw);

#endif
