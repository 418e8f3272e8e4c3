/* cell: see cell.h. */
#include "cell.h"

#include <stdio.h>
#include <string.h>

m3_t cell_tool_down(double yaw)
{
    /* paper.md section 4: the tool points down with Euler (0, -180, yaw) deg; Ry(-pi)
     * and Ry(pi) are the same rotation. */
    return m3_from_euler(v3(0, M3D_PI, yaw));
}

int cell_params_from_config(const duet_config_t *cfg, cell_params_t *out, char *err, int err_len)
{
    memset(out, 0, sizeof *out);
    world_params_t *w = &out->world;
    world_params_default(w);
    out->home_yaw = M3D_PI / 2; /* fingers across the table's y axis at home */
    for (int a = 0; a < WORLD_NARMS; a++) {
        w->world_from_base[a] = config_world_from_base(cfg, a);
        /* Bins sit under the drop poses (paper.md section 5), on the table. */
        w->bin_center[a] = tf_apply(w->world_from_base[a], cfg->arm[a].drop);
        arm_fw_params_t *fp = &out->fw[a];
        arm_fw_default_params(fp);
        /* The firmware's Cartesian limits are the cell's limits section. */
        if (cfg->limits.linear > 0)
            fp->lin_max = cfg->limits.linear;
        if (cfg->limits.angular > 0)
            fp->ang_max = cfg->limits.angular;
        fp->lin_acc = cfg->limits.linear_accel;
        fp->ang_acc = cfg->limits.angular_accel;
        /* Home = the configured home pose, tool down, found from the MoveIt home. */
        double q[KIN_NJ];
        memcpy(q, fp->home_q, sizeof q);
        tf_t goal = tf_make(cell_tool_down(out->home_yaw), cfg->arm[a].home);
        if (arm_fw_ik_pose(&goal, q, 3000) != 0) {
            snprintf(err, (size_t)err_len, "arm %d: home pose (%.3f, %.3f, %.3f) m is out of reach",
                     a, cfg->arm[a].home.x, cfg->arm[a].home.y, cfg->arm[a].home.z);
            return -1;
        }
        memcpy(fp->home_q, q, sizeof q);
        memcpy(w->q0[a], q, sizeof q);
    }
    /* The paper's allocation: nuts to the left arm, bolts to the right. */
    w->bin_class[0] = WORLD_CLASS_NUT;
    w->bin_class[1] = WORLD_CLASS_BOLT;
    w->table_z = cfg->cell.table_z;
    /* The bins' size is the config's (cell.bin_*): the planner's bin footprint too. */
    w->bin_size = cfg->cell.bin_size;
    w->bin_wall = cfg->cell.bin_wall;
    /* Table top: the tools' workspace box plus a margin (config limits). */
    w->table_min = v3(cfg->limits.workspace_min.x - 0.05, cfg->limits.workspace_min.y - 0.05, 0);
    w->table_max = v3(cfg->limits.workspace_max.x + 0.05, cfg->limits.workspace_max.y + 0.15, 0);
    w->physics_hz = cfg->sim.physics_hz > 0 ? cfg->sim.physics_hz : 1000.0;
    w->solver_iterations = cfg->sim.solver_iterations > 0 ? cfg->sim.solver_iterations : 20;
    if (cfg->sim.gripper_stroke > 0)
        w->gripper_stroke = cfg->sim.gripper_stroke;
    return 0;
}
