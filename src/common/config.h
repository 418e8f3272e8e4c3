/* config: the cell's configuration, loaded from a libconfig file and validated.
 *
 * config/cell.conf (real cell) and config/sim.conf (simulated cell) each @include
 * config/common.conf (arm placement, camera, gains, limits, drop poses, rates).
 * Every key is declared once, in one row of its owner's section, with its type, unit
 * and valid range. The loader rejects unknown keys, missing keys, wrong types and
 * out-of-range values with "file:line: key: problem (expected ...)".
 *
 * Who owns what: each module's keys are one section (config_schema.h: a table of rows
 * and the module's cross-key check), in a file of src/common named after the owner:
 * config_cell.c (bus, log, cell, camera, poses, limits), config_kortex.c (arms, kortex:
 * src/driver), config_plan.c (iapf, pd, grasp, fsm, alloc, safety: src/plan, one
 * section per module), config_control.c (control, operator), config_sim.c (sim),
 * config_detector.c (detector: vision/), config_calibrate.c (calibrate: duet-calibrate,
 * vision/calib*; calibration.* is the cell section's). A new key is a row in its
 * owner's section.
 * Why there and not in the modules: every process validates the whole file (the
 * unknown-key check must know every key, and a typo in any section is caught by
 * whichever process starts first), so every process links every section; common/ is
 * the one library below all of them. A table in src/plan or vision/ would make common
 * depend on plan and vision (a cycle) or have each of nine mains assemble the same
 * list (and duet-kortex link the C++ detector). This struct stays one type, the
 * sections' common target, for the same reason; its groups follow the sections.
 *
 * Frames: "world" is the left-arm base frame (paper.md section 5). Poses in the file
 * are [x, y, z] in m and [rx, ry, rz] in degrees, R = Rz(rz) Ry(ry) Rx(rx).
 * Everything in this struct is in SI units (m, rad, s) unless a name says otherwise.
 */
#ifndef DUET_CONFIG_H
#define DUET_CONFIG_H

#include <stdio.h>

#include "core/math3d.h"

#define CONFIG_STR 256

enum { CONFIG_MODE_IAPF = 0, CONFIG_MODE_APF = 1 };
enum { CONFIG_ALLOC_CLASS = 0, CONFIG_ALLOC_NEAREST = 1 };
/* control.fsm: the paper's lock (every task phase serialised) or the scoped lock. */
enum { CONFIG_FSM_PAPER = 0, CONFIG_FSM_SCOPED = 1 };
/* control.scope_sweep: the scoped lock's arm body: a square about the base, or the links. */
enum { CONFIG_SWEEP_SQUARE = 0, CONFIG_SWEEP_LINKS = 1 };
/* control.scope_clear: sweeps apart by d_slow or by d_stop at the largest closing speed. */
enum { CONFIG_CLEAR_SLOW = 0, CONFIG_CLEAR_STOP = 1 };
/* control.attraction: the paper's force law alone, or with a braking floor near the goal. */
enum { CONFIG_ATTRACTION_PAPER = 0, CONFIG_ATTRACTION_BRAKING = 1 };
/* control.repulsion: along the links' closest-point direction, or its horizontal part. */
enum { CONFIG_REPULSION_PAPER = 0, CONFIG_REPULSION_HORIZONTAL = 1 };
/* control.rest: an arm without a task phase of its own follows the field always, or
 * holds still near its equilibrium (hysteresis, src/plan/iapf.h). */
enum { CONFIG_REST_PAPER = 0, CONFIG_REST_HOLD = 1 };
/* control.wait_aim: a waiting iAPF arm attracted to its transition point, or beyond it so
 * that its equilibrium with home lies there (src/plan/iapf.h, iapf_aim). */
enum { CONFIG_AIM_PAPER = 0, CONFIG_AIM_EQUILIBRIUM = 1 };
/* control.lift: where the scoped lock's arm lifts a grasped part: holding the lock (in
 * GRIP), without it (in PLACE, the other arm may take the lock), or "auto": without it
 * under iAPF only (src/plan/fsm.h). */
enum { CONFIG_LIFT_AUTO = 0, CONFIG_LIFT_FREE = 1, CONFIG_LIFT_LOCKED = 2 };
/* control.wrist_turn: the wrist of an arm that carries a part holds its yaw ("task", the
 * paper's: it turns for a grasp only once the next part is claimed), or turns already to
 * the grasp yaw of the part it will claim next ("next", src/control/control.c). */
enum { CONFIG_WRIST_TASK = 0, CONFIG_WRIST_NEXT = 1 };
/* control.descent: GRIP stops at the approach point and descends straight down
 * ("vertical", the paper's), or begins within funnel_radius_m of the part and descends
 * as it closes in, inside a funnel ("funnel", src/plan/iapf.h). */
enum { CONFIG_DESCENT_VERTICAL = 0, CONFIG_DESCENT_FUNNEL = 1 };
enum { CONFIG_SOURCE_LCM = 0, CONFIG_SOURCE_IMAGES = 1, CONFIG_SOURCE_VIDEO = 2, CONFIG_SOURCE_V4L2 = 3 };

typedef struct {
    char   host[64];          /* arms.<arm>.host: Kortex address of this arm */
    int    port;              /* arms.<arm>.port: Kortex TCP port (10000 on a real arm) */
    v3_t   home;              /* poses.<arm>.home: m, tool home position, own base frame */
    v3_t   drop;              /* poses.<arm>.drop: m, tool drop (bin) position, own base frame */
} config_arm_t;

typedef struct {
    char source_path[CONFIG_STR];  /* the file that was loaded */

    struct { char url[CONFIG_STR]; } lcm;
    struct { char key_file[CONFIG_STR]; } bus;   /* bus.key_file: the cell's message key */
    struct { int level; } log;                 /* log_level_t */

    struct {
        tf_t   world_from_left;    /* left base in world (identity: world = left base) */
        tf_t   left_from_right;    /* right base in left base (paper T_lr) */
        tf_t   right_from_camera;  /* camera in right base (paper T_rc) */
        double table_z;            /* m, table surface height in world */
        double bin_size;           /* m, inner width of each square bin (edges along world x, y) */
        double bin_wall;           /* m, wall thickness: the footprint is bin_size + 2 bin_wall */
    } cell;

    struct {
        int    width, height;      /* pixels */
        double fx, fy, cx, cy;     /* pixels (D415 colour at 640x480, paper Eq. 6) */
        double depth_scale;        /* m per depth unit */
        double rate_hz;            /* frame rate */
    } camera;

    config_arm_t arm[2];           /* [0] left, [1] right */

    struct {
        char   credentials_file[CONFIG_STR]; /* arms.credentials_file: "user:password", mode 0600 */
        double connect_timeout;    /* s */
        double rpc_timeout;        /* s */
        double keepalive;          /* s: send KeepAlive after this long idle (0.15) */
        double inactivity_timeout; /* s: the arm stops itself (connection_inactivity_timeout) */
        double session_timeout;    /* s: session_inactivity_timeout */
        double deadman;            /* s: no fresh twist for this long -> zero twist, Stop */
        double feedback_hz;        /* ARM_STATE publish rate */
        double feedback_max_age;   /* s: older feedback is published with fresh = false */
        double reconnect_min;      /* s: first reconnect delay, doubling */
        double reconnect_max;      /* s */
        int    rt_priority;        /* SCHED_FIFO priority of duet-kortex (1..99), 0 = normal
                                    * scheduling; optional, default 0 */
    } kortex;

    struct {
        double linear;             /* m/s, tool speed limit */
        double angular;            /* rad/s */
        double linear_accel;       /* m/s^2 */
        double angular_accel;      /* rad/s^2 */
        v3_t   workspace_min;      /* m, world frame box the tools must stay in */
        v3_t   workspace_max;
    } limits;

    /* The simulated cell (duet-sim only; every key optional, cell.conf has none). */
    struct {
        double physics_hz;         /* Hz of sim time, ODE step rate (1000) */
        int    solver_iterations;  /* dWorldQuickStep iterations (20) */
        double camera_hz;          /* Hz of sim time, CAMERA frames (30) */
        double truth_hz;           /* Hz of sim time, SIM_TRUTH messages (30) */
        double speed;              /* sim s per wall s; 0 = as fast as possible (1) */
        double time_limit;         /* s of sim time; 0 = none (600) */
        char   scenario[CONFIG_STR]; /* default scenario file; "" = random */
        int    random_objects;     /* objects when the scenario is random (10) */
        int    jpeg_quality;       /* CAMERA colour JPEG quality 1..100 (85) */
        double gripper_stroke;     /* m, finger gap at position 0 (0.085, Gen3 Lite 2F) */
        /* CAMERA depth through a D415's errors (render.h: render_depth_d415). */
        int    depth_noise;        /* 0: ideal depth, 1: the model below */
        double depth_subpixel;     /* px, RMS disparity error (0.08) */
        double depth_baseline;     /* m, stereo baseline (0.055) */
        double depth_focal_px;     /* px, depth imager focal length (1005: 1280 px, 65 deg) */
        double depth_hole_edge;    /* 0..1, occlusion-band pixels left invalid */
        double depth_hole_shiny;   /* 0..1, highlight pixels left invalid */
    } sim;

    /* duet-control: planner gains, thresholds and task allocation (paper.md sections
     * 3-6). */
    struct {
        int    mode;               /* CONFIG_MODE_IAPF | CONFIG_MODE_APF */
        int    fsm;                /* CONFIG_FSM_PAPER | CONFIG_FSM_SCOPED */
        double reach_speed;        /* m/s */
        double scope_margin;       /* m, body margin of the scoped lock's sweeps */
        int    scope_sweep;        /* CONFIG_SWEEP_SQUARE | CONFIG_SWEEP_LINKS */
        int    scope_clearance;    /* CONFIG_CLEAR_SLOW | CONFIG_CLEAR_STOP */
        int    lift;               /* CONFIG_LIFT_AUTO | CONFIG_LIFT_FREE | CONFIG_LIFT_LOCKED */
        int    wrist_turn;         /* CONFIG_WRIST_TASK | CONFIG_WRIST_NEXT */
        int    descent;            /* CONFIG_DESCENT_VERTICAL | CONFIG_DESCENT_FUNNEL */
        double funnel_radius;      /* m, funnel: GRIP begins this near the part (horizontally) */
        double funnel_clear;       /* m, funnel: fingertips this far above the grasp point ... */
        double funnel_core;        /* m, ... until this near it (horizontally) */
        int    attraction;         /* CONFIG_ATTRACTION_PAPER | CONFIG_ATTRACTION_BRAKING */
        int    repulsion;          /* CONFIG_REPULSION_PAPER | CONFIG_REPULSION_HORIZONTAL */
        double brake_accel;        /* m/s^2, braking floor's deceleration */
        double goal_gain;          /* 1/s, braking floor's final linear gain */
        int    rest;               /* CONFIG_REST_PAPER | CONFIG_REST_HOLD */
        int    wait_aim;           /* CONFIG_AIM_PAPER | CONFIG_AIM_EQUILIBRIUM */
        double rest_speed;         /* m/s, rest = hold: the field's speed under which it rests */
        double rest_release;       /* m/s, ... and over which it moves again */
        double rate_hz;            /* control loop rate (100; 1000 sustainable) */
        double status_hz;          /* PLANNER_STATUS rate, <= rate_hz */
        int    first_seg;          /* armdist: first link segment considered (0 = all) */
        double k_att, k_rep, k_home, k_damp, eta, s; /* paper Eq. 12-17 (published code) */
        double charge_goal;        /* c_goal (0.1) */
        double charge_obs;         /* c_obs (0.01): repulsion and home, 0 for the lock holder */
        double damp_grip;          /* damping charge multiplier while in GRIP */
        double d_floor;            /* m, repulsion distance floor */
        double apf_d0;             /* m, Khatib influence distance (mode apf) */
        double vel_lpf;            /* 0..1, FK-difference velocity filter (0.3) */
        double kp_rot, kd_rot;     /* 1/s, s: orientation PD (Eq. 18) */
        double grasp_yaw_offset[2];/* rad, tool yaw - object yaw for a grasp, [bolt, nut] */
        double yaw_margin;         /* rad, joint-6 margin when choosing the grasp yaw */
        double grasp_z_offset;     /* m, grasp point above the detected centroid */
        double grasp_z_min;        /* m, grasp point at least this above the table */
        double approach_height;    /* m */
        double grasp_band;         /* m, half width */
        double lift_height;        /* m */
        double reach_tol, grasp_tol, drop_tol; /* m */
        double yaw_tol;            /* rad */
        double dwell;              /* s inside a tolerance before moving on */
        double gripper_open_tol;   /* 0..1 */
        double gripper_empty;      /* 0..1, closed reading with nothing in the fingers */
        double gripper_settle;     /* s */
        double gripper_max;        /* s */
        double pick_timeout;       /* s */
        double transition_reach;   /* m */
        double transition_clearance; /* m */
        int    alloc_mode;         /* CONFIG_ALLOC_CLASS | CONFIG_ALLOC_NEAREST */
        int    arm_class[2];       /* detection class each arm sorts (0 bolt, 1 nut) */
        double assoc_radius;       /* m */
        int    confirm_hits;
        double vanish_timeout;     /* s */
        double forget_timeout;     /* s */
        double retry_cooldown;     /* s */
        int    max_retries;
        v3_t   pick_min, pick_max; /* m, world box where objects are picked */
        double reach_max;          /* m, horizontal reach from a base */
        double reach_min;          /* m, nearer a base a detection is implausible */
        int    start_enabled;      /* operator.start_enabled: move without duet-ctl enable */
        double journal_max_mb;     /* MB, one journal segment (two are kept); 0 = unbounded */
        double no_progress_s;      /* s without a placement while parts are pending: say so */
        double gripper_stroke;     /* m, finger gap at gripper position 0 (fully open) */
        double pregrasp_margin;    /* m, pre-grasp gap = part size + this */
        double finger_close_offset;/* rad, closing direction - tool yaw (tool y: pi/2) */
        double finger_clearance;   /* m, finger-neighbour distance that counts as clear */
    } control;

    /* duet-calibrate (vision/calib.h, docs/calibration.md). */
    struct {
        int    squares_x, squares_y; /* ChArUco chessboard squares (DICT_4X4_50 markers) */
        double square_m, marker_m;   /* m, square and marker side */
        tf_t   tool_from_board;      /* nominal board pose on the tool (aiming only; solved) */
        v3_t   center[2];            /* m, middle of the board poses, each arm's base frame */
        double spread;               /* m, board positions within +-spread of the centre */
        double tilt_deg, yaw_deg;    /* deg, board tilt and yaw range over the poses */
        int    poses;                /* poses per arm */
        int    min_poses;            /* views with the board seen needed per arm */
        int    min_corners;          /* ChArUco corners a view needs */
        double speed;                /* 0..1, fraction of limits.* while calibrating */
        double pos_tol;              /* m, a move is done within this */
        double rot_tol_deg;          /* deg */
        double move_timeout;         /* s, a move that takes longer fails */
        double settle;               /* s, still this long before a view is taken */
        double max_residual_px;      /* px, RMS reprojection bound for writing the file */
        double check_height;         /* m, --check hovers this far above a part */
    } calibrate;

    /* Safety layer of duet-control (src/plan/safety.h). */
    struct {
        double link_clearance;     /* m, C */
        double reaction_time;      /* s, T_r */
        double stopping_time;      /* s, T_s */
        double stopping_distance;  /* m, S_s */
        double position_uncertainty; /* m, Z */
        double slow_margin;        /* m, d_slow - d_stop */
        double retreat_speed;      /* m/s */
        double state_max_age;      /* s */
        double det_max_age;        /* s */
        double clock_skew;         /* s, tolerated between a sender's clock and ours */
        double ws_horizon;         /* s */
        double joint_margin;       /* rad */
        double manip_slow;         /* m^3 */
        double manip_min_scale;    /* 0..1 */
    } safety;
    /* duet-detector (vision/detector.h). Every key is optional (defaults in
     * config_detector.c). */
    struct {
        char   model[CONFIG_STR];  /* ONNX file (models/duet-obb-640x480.onnx) */
        int    input_width;        /* px, network input (the model's static size) */
        int    input_height;
        char   model2[CONFIG_STR]; /* ONNX file of a second pass at another input size, "" none */
        int    input2_width;       /* px, its static input */
        int    input2_height;
        double min2_px;            /* px, the second pass keeps boxes at least this wide */
        char   model3[CONFIG_STR]; /* ONNX file of a third, coarser pass, "" none */
        int    input3_width;       /* px, its static input */
        int    input3_height;
        double min3_px;            /* px, the third pass keeps boxes at least this wide */
        int    roi_x, roi_y;       /* px, crop of the source frame fed to the network; */
        int    roi_w, roi_h;       /* roi_w/roi_h 0 = the whole frame */
        double score[3];           /* per class (bolt, nut, reference) score threshold 0..1 */
        double nms_iou;            /* rotated NMS IoU threshold 0..1 */
        int    max_detections;     /* per frame */
        int    threads;            /* OpenCV threads */
        int    source;             /* CONFIG_SOURCE_* */
        char   source_path[CONFIG_STR]; /* images: file or folder; video: file; v4l2: device */
        char   depth_path[CONFIG_STR];  /* images: depth PNG folder; v4l2: depth device; "" none */
        double file_rate_hz;       /* frames per second from files (0: as fast as possible) */
        int    loop;               /* 1: files start over at the end, 0: stop */
        int    refine;             /* 1: measure yaw in the image (nut hexagon, bolt axis) */
    } detector;
} duet_config_t;

/* Loads and validates path into cfg (fully overwritten). Returns 0 on success; on
 * failure -1 and a one-line message "file:line: problem (expected ...)" in err. */
int config_load(const char *path, duet_config_t *cfg, char *err, int err_len);

/* Loads path or exits with status 2 after printing the message: what every process
 * main calls. */
void config_load_or_exit(const char *path, duet_config_t *cfg);

/* The default config path: $DUET_CONFIG, else "config/sim.conf" in a checkout, else an
 * installed "/etc/duet/cell.conf". */
const char *config_default_path(void);

/* The value of key (a path of the schema, "bus.key_file") in cfg as one line of text
 * into out: as loaded, so a relative file name is the path the processes open, an
 * enum is its name, a bool true or false, a vector [x, y, z], a pose
 * [x, y, z, rx, ry, rz] (m, deg; the angles recomputed from the rotation). Returns 0,
 * or -1 when the schema has no such key (out is then ""); a value longer than n is cut. */
int config_value_text(const duet_config_t *cfg, const char *key, char *out, size_t n);

/* Sets the enum key (a path of the schema, "control.lift") to the choice called name, as
 * a config file saying it would (a command line's override of the file). Returns 0, or
 * -1 when the schema has no such enum key or name is not one of its choices (cfg then
 * unchanged). */
int config_set_enum(duet_config_t *cfg, const char *key, const char *name);

/* Every key of the schema and its value (as config_value_text; strings and enums as
 * JSON strings) as one JSON object {"lcm.url": "...", ...}, in schema order, to f. */
void config_write_json(const duet_config_t *cfg, FILE *f);

/* Frames derived from the config. */
tf_t config_world_from_base(const duet_config_t *cfg, int arm);

#endif
