/* config_plan: the sections of the planning cores (src/plan), one per module: iapf.c
 * (the field, paper Eq. 12-17), pd.c (orientation, Eq. 18), grasp.c (grasp pose and
 * fingers), fsm.c (phases, tolerances, gripper timing), alloc.c (tracking and task
 * allocation), safety.c. The keys stay where the file has them (control.*, safety.*);
 * gains are the authors' published Python (paper.md section 3). Rows: config_schema.h. */
#include "common/config_schema.h"

#include <stdio.h>

static const cfg_key_t k_iapf[] = {
    K_ENUM("control.mode", control.mode, "iapf|apf"),
    K_DBL("control.k_att", control.k_att, 0.0, 1e8, ""),
    K_DBL("control.k_rep", control.k_rep, 0.0, 1e8, ""),
    K_DBL("control.k_home", control.k_home, 0.0, 1e9, ""),
    K_DBL("control.k_damp", control.k_damp, 0.0, 1e6, ""),
    K_DBL("control.eta", control.eta, 0.5, 8.0, ""),
    K_DBL("control.s", control.s, 1.0, 1e8, ""),
    K_DBL("control.charge_goal", control.charge_goal, 0.0, 100.0, ""),
    K_DBL("control.charge_obs", control.charge_obs, 0.0, 100.0, ""),
    K_DBL("control.damp_grip", control.damp_grip, 0.0, 100.0, ""),
    K_DBL("control.d_floor_m", control.d_floor, 0.001, 0.5, "m"),
    K_DBL("control.apf_d0_m", control.apf_d0, 0.01, 2.0, "m"),
    K_DBL("control.vel_lpf", control.vel_lpf, 0.0, 1.0, ""),
    K_ENUM("control.attraction", control.attraction, "paper|braking"),
    K_DBL("control.brake_accel_mps2", control.brake_accel, 0.01, 10.0, "m/s^2"),
    K_DBL("control.goal_gain", control.goal_gain, 0.1, 50.0, "1/s"),
    K_ENUM("control.repulsion", control.repulsion, "paper|horizontal"),
    K_ENUM("control.rest", control.rest, "paper|hold"),
    K_ENUM("control.wait_aim", control.wait_aim, "paper|equilibrium"),
    K_DBL("control.rest_speed_mps", control.rest_speed, 0.0, 0.1, "m/s"),
    K_DBL("control.rest_release_mps", control.rest_release, 0.0, 0.3, "m/s"),
};

/* The rate limit (limits.linear_accel) must be able to follow the braking floor. */
static int iapf_check(const duet_config_t *cfg, char *msg, size_t n, const char **key)
{
    if (cfg->control.brake_accel >= cfg->limits.linear_accel) {
        *key = "control.brake_accel_mps2";
        snprintf(msg, n, "control.brake_accel_mps2 must be below limits.linear_accel_mps2 (%g m/s^2)",
                 cfg->limits.linear_accel);
        return -1;
    }
    if (cfg->control.rest_release <= cfg->control.rest_speed) {
        *key = "control.rest_release_mps";
        snprintf(msg, n, "control.rest_release_mps must exceed control.rest_speed_mps (%g m/s): the hysteresis",
                 cfg->control.rest_speed);
        return -1;
    }
    return 0;
}
CFG_SECTION(config_section_iapf, "plan/iapf", k_iapf, iapf_check);

static const cfg_key_t k_pd[] = {
    K_DBL("control.kp_rot", control.kp_rot, 0.0, 100.0, "1/s"),
    K_DBL("control.kd_rot", control.kd_rot, 0.0, 10.0, "s"),
};
CFG_SECTION(config_section_pd, "plan/pd", k_pd, NULL);

static const cfg_key_t k_grasp[] = {
    K_DBL("control.grasp_yaw_offset_bolt_rad", control.grasp_yaw_offset[0], -7.0, 7.0, "rad"),
    K_DBL("control.grasp_yaw_offset_nut_rad", control.grasp_yaw_offset[1], -7.0, 7.0, "rad"),
    K_DBL("control.yaw_margin_rad", control.yaw_margin, 0.0, 1.0, "rad"),
    K_ENUM("control.wrist_turn", control.wrist_turn, "task|next"),
    K_DBL("control.grasp_z_offset_m", control.grasp_z_offset, -0.1, 0.1, "m"),
    K_DBL("control.grasp_z_min_m", control.grasp_z_min, 0.0, 0.2, "m"),
    K_DBL("control.gripper_stroke_m", control.gripper_stroke, 0.01, 0.3, "m"),
    K_DBL("control.pregrasp_margin_m", control.pregrasp_margin, 0.0, 0.2, "m"),
    K_DBL("control.finger_close_offset_rad", control.finger_close_offset, -7.0, 7.0, "rad"),
    K_DBL("control.finger_clearance_m", control.finger_clearance, 0.0, 0.2, "m"),
};
CFG_SECTION(config_section_grasp, "plan/grasp", k_grasp, NULL);

static const cfg_key_t k_fsm[] = {
    K_DBL("control.approach_height_m", control.approach_height, 0.01, 0.3, "m"),
    K_DBL("control.grasp_band_m", control.grasp_band, 0.0005, 0.05, "m"),
    K_DBL("control.lift_height_m", control.lift_height, 0.01, 0.4, "m"),
    K_DBL("control.reach_tol_m", control.reach_tol, 0.001, 0.2, "m"),
    K_DBL("control.reach_speed_mps", control.reach_speed, 0.001, 1.0, "m/s"),
    K_DBL("control.grasp_tol_m", control.grasp_tol, 0.001, 0.1, "m"),
    K_DBL("control.drop_tol_m", control.drop_tol, 0.001, 0.2, "m"),
    K_DBL("control.yaw_tol_rad", control.yaw_tol, 0.005, 1.0, "rad"),
    K_DBL("control.dwell_s", control.dwell, 0.0, 5.0, "s"),
    K_DBL("control.gripper_open_tol", control.gripper_open_tol, 0.0, 1.0, ""),
    K_DBL("control.gripper_empty", control.gripper_empty, 0.0, 1.0, ""),
    K_DBL("control.gripper_settle_s", control.gripper_settle, 0.0, 10.0, "s"),
    K_DBL("control.gripper_max_s", control.gripper_max, 0.01, 30.0, "s"),
    K_DBL("control.pick_timeout_s", control.pick_timeout, 1.0, 600.0, "s"),
    K_DBL("control.transition_reach_m", control.transition_reach, 0.0, 1.0, "m"),
    K_DBL("control.transition_clearance_m", control.transition_clearance, 0.0, 1.0, "m"),
    K_ENUM("control.fsm", control.fsm, "paper|scoped"),
    K_DBL("control.scope_margin_m", control.scope_margin, 0.0, 0.5, "m"),
    K_ENUM("control.scope_sweep", control.scope_sweep, "square|links"),
    K_ENUM("control.scope_clear", control.scope_clearance, "slow|stop"),
    K_ENUM("control.lift", control.lift, "auto|free|locked"),
    K_ENUM("control.descent", control.descent, "vertical|funnel"),
    K_DBL("control.funnel_radius_m", control.funnel_radius, 0.005, 0.5, "m"),
    K_DBL("control.funnel_clear_m", control.funnel_clear, 0.0, 0.2, "m"),
    K_DBL("control.funnel_core_m", control.funnel_core, 0.001, 0.05, "m"),
};

/* The funnel narrows from its top (approach height, funnel_radius) to its core. */
static int fsm_check(const duet_config_t *cfg, char *msg, size_t n, const char **key)
{
    if (cfg->control.funnel_clear >= cfg->control.approach_height) {
        *key = "control.funnel_clear_m";
        snprintf(msg, n, "control.funnel_clear_m must be below control.approach_height_m (%g m): the funnel's "
                 "top", cfg->control.approach_height);
        return -1;
    }
    if (cfg->control.funnel_core >= cfg->control.funnel_radius) {
        *key = "control.funnel_core_m";
        snprintf(msg, n, "control.funnel_core_m must be below control.funnel_radius_m (%g m)",
                 cfg->control.funnel_radius);
        return -1;
    }
    return 0;
}
CFG_SECTION(config_section_fsm, "plan/fsm", k_fsm, fsm_check);

static const cfg_key_t k_alloc[] = {
    K_ENUM("control.allocation", control.alloc_mode, "class|nearest"),
    K_ENUM("control.left_class", control.arm_class[0], "bolt|nut"),
    K_ENUM("control.right_class", control.arm_class[1], "bolt|nut"),
    K_DBL("control.assoc_radius_m", control.assoc_radius, 0.001, 0.5, "m"),
    K_INT("control.confirm_hits", control.confirm_hits, 1, 100, ""),
    K_DBL("control.vanish_timeout_s", control.vanish_timeout, 0.05, 60.0, "s"),
    K_DBL("control.forget_timeout_s", control.forget_timeout, 0.05, 600.0, "s"),
    K_DBL("control.retry_cooldown_s", control.retry_cooldown, 0.0, 60.0, "s"),
    K_INT("control.max_retries", control.max_retries, 0, 100, ""),
    K_VEC3("control.pick_min", control.pick_min, -2.0, 2.0, "m"),
    K_VEC3("control.pick_max", control.pick_max, -2.0, 2.0, "m"),
    K_DBL("control.reach_max_m", control.reach_max, 0.05, 1.5, "m"),
    K_DBL("control.reach_min_m", control.reach_min, 0.0, 0.5, "m"),
};
CFG_SECTION(config_section_alloc, "plan/alloc", k_alloc, NULL);

/* the safety layer (ISO/TS 15066-style protective separation) */
static const cfg_key_t k_safety[] = {
    K_DBL("safety.link_clearance_m", safety.link_clearance, 0.0, 1.0, "m"),
    K_DBL("safety.reaction_time_s", safety.reaction_time, 0.0, 2.0, "s"),
    K_DBL("safety.stopping_time_s", safety.stopping_time, 0.0, 5.0, "s"),
    K_DBL("safety.stopping_distance_m", safety.stopping_distance, 0.0, 1.0, "m"),
    K_DBL("safety.position_uncertainty_m", safety.position_uncertainty, 0.0, 0.5, "m"),
    K_DBL("safety.slow_margin_m", safety.slow_margin, 0.001, 1.0, "m"),
    K_DBL("safety.retreat_speed_mps", safety.retreat_speed, 0.0, 0.5, "m/s"),
    /* Safety-critical ages: beyond these an arm moves on a picture of the cell that is
     * too old to trust (0.5 s is 25 arm-state periods at 50 Hz, 5 s about 100 frames). */
    K_DBL("safety.state_max_age_s", safety.state_max_age, 0.001, 0.5, "s"),
    K_DBL("safety.det_max_age_s", safety.det_max_age, 0.01, 5.0, "s"),
    K_DBL("safety.clock_skew_s", safety.clock_skew, 0.0, 0.5, "s"),
    K_DBL("safety.workspace_horizon_s", safety.ws_horizon, 0.001, 10.0, "s"),
    K_DBL("safety.joint_margin_rad", safety.joint_margin, 0.001, 1.0, "rad"),
    K_DBL("safety.manip_slow", safety.manip_slow, 1e-9, 1.0, "m^3"),
    K_DBL("safety.manip_min_scale", safety.manip_min_scale, 0.0, 1.0, ""),
};
CFG_SECTION(config_section_safety, "plan/safety", k_safety, NULL);
