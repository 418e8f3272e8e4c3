/* alloc: task allocation. Tracks detected objects across frames by position and gives
 * each to exactly one arm. Pure C99: no allocation, no I/O, no globals; the caller owns
 * the alloc_t (fixed-size arrays).
 *
 * - Tracking: a detection joins the nearest track of its class within assoc_radius
 *   (oldest tracks choose first); otherwise it starts a new track. A track becomes
 *   claimable after confirm_hits sightings, so one-frame ghosts are never picked.
 * - Claims: by class (each arm takes the class set in arm_class[], nuts left and bolts
 *   right by default) or by nearest free arm; an object is claimed by one arm at most.
 *   A claim survives detection flicker: the track stays while unseen for less than
 *   vanish_timeout.
 * - Release: a claimed track unseen for vanish_timeout (and not held, i.e. not latched
 *   by a grasp in progress) is released; a failed grasp releases it too. Each release
 *   counts a retry; after max_retries the object is abandoned (never claimed again).
 *   A released object may be claimed again after retry_cooldown.
 * - Unclaimed tracks unseen for forget_timeout are dropped.
 * Positions are world frame (left base), m; times monotonic us.
 */
#ifndef DUET_ALLOC_H
#define DUET_ALLOC_H

#include <stdint.h>

#include "common/config.h"
#include "core/math3d.h"

#define ALLOC_MAX_TRACKS 32
#define ALLOC_MAX_DETS   64

typedef enum { ALLOC_BY_CLASS = 0, ALLOC_NEAREST = 1 } alloc_mode_t;

/* Part classes, as detection_t.CLASS_*. */
enum { ALLOC_CLASS_BOLT = 0, ALLOC_CLASS_NUT = 1 };

typedef struct {
    v3_t   xyz;              /* m, world */
    double yaw;              /* rad, world, modulo the object's symmetry */
    double size;             /* m */
    int    cls;              /* detection_t.CLASS_* (0 bolt, 1 nut) */
} alloc_det_t;

typedef struct {
    int     used;
    int     id;              /* >= 0, unique for the lifetime of the alloc_t */
    int     cls;
    v3_t    xyz;             /* m, filtered position */
    double  yaw, size;
    int64_t first_us, last_us;
    int     hits;
    int     owner;           /* -1 none, 0 left, 1 right */
    int     held;            /* latched by a grasp: not matched, never expires */
    int     retries;
    int     abandoned;
    int64_t cooldown_until_us;
} alloc_track_t;

typedef struct {
    alloc_mode_t mode;
    int    arm_class[2];     /* class each arm takes in ALLOC_BY_CLASS */
    double assoc_radius;     /* m */
    double pos_alpha;        /* 0..1, weight of a new sighting in the position filter */
    int    confirm_hits;     /* >= 1 */
    double vanish_timeout;   /* s */
    double forget_timeout;   /* s, >= vanish_timeout */
    double retry_cooldown;   /* s */
    int    max_retries;      /* >= 0 */
    v3_t   region_min, region_max; /* m, world: detections outside are ignored */
    v3_t   bin_xy[2];        /* m, world: bin centres (under the drop poses); z ignored */
    double bin_half;         /* m: half the bin's outer width (inner half + wall); a
                                detection within it along world x and y is a part in
                                that bin (or on its wall), never picked (0: none) */
    v3_t   arm_base[2];      /* m, world: base origins, for reach */
    double reach_max;        /* m, horizontal reach from a base */
} alloc_params_t;

typedef struct {
    alloc_params_t p;
    alloc_track_t  tracks[ALLOC_MAX_TRACKS];
    int            next_id;
    int64_t        sorted;          /* objects placed */
    int64_t        ignored;         /* detections outside the region or of no class */
    int64_t        overflow;        /* detections dropped: no free track slot */
} alloc_t;

/* The parameters from the config (section control, the arm placement cell.* and the
 * drop poses poses.*.drop: values, units and reasons in config/common.conf). */
void alloc_from_config(const duet_config_t *cfg, alloc_params_t *p);
void alloc_init(alloc_t *a, const alloc_params_t *p);
/* 1 when x (m, world; z ignored) lies on a bin's footprint: a part already sorted. */
int  alloc_in_bin(const alloc_params_t *p, v3_t x);

/* Feeds one frame of n detections (n is clamped to ALLOC_MAX_DETS) seen at t_us. */
void alloc_update(alloc_t *a, const alloc_det_t *dets, int n, int64_t t_us);
/* Releases and forgets per the timeouts at t_us. lost[arm] (may be NULL) is set to 1
 * for each arm whose claim was released here. */
void alloc_expire(alloc_t *a, int64_t t_us, int lost[2]);
/* Claims objects for the free arms (free_arm[i] = 1 and no current claim). tool[i] are
 * the tools (m, world). out_id[i] = the track id claimed, or -1. */
void alloc_assign(alloc_t *a, const int free_arm[2], const v3_t tool[2], int64_t t_us,
                  int out_id[2]);

/* The track id alloc_assign would claim next for arm alone with its tool at `from`
 * (m, world), claiming nothing: -1 when none. A hint (duet-control turns the wrist of
 * an arm still carrying its part towards that part's grasp yaw); with allocation
 * "nearest" the other arm may take it first. */
int  alloc_peek(const alloc_t *a, int arm, v3_t from, int64_t t_us);
/* The track with id, or NULL. */
const alloc_track_t *alloc_get(const alloc_t *a, int id);
/* Track id claimed by arm, or -1. */
int  alloc_claim_of(const alloc_t *a, int arm);
/* Latches (held = 1) / unlatches a claimed track while a grasp is in progress. */
void alloc_hold(alloc_t *a, int id, int held);
/* Releases a claim after a failure at t_us (one retry spent). */
void alloc_fail(alloc_t *a, int id, int64_t t_us);
/* A part found in arm's gripper after a restart (fsm_adopt), at xyz (m, world) at t_us:
 * a track claimed by that arm and held (never matched to detections, never expires),
 * so detections right at it are not a new object and alloc_done counts it. Its class
 * is the arm's in ALLOC_BY_CLASS, else -1 (unknown). Returns its id, -1 when no slot is
 * free (the part is still carried; alloc_done(-1) counts it). */
int  alloc_adopt(alloc_t *a, int arm, v3_t xyz, int64_t t_us);
/* The object was placed: its track is removed and counted as sorted. */
void alloc_done(alloc_t *a, int id);
/* Tracks that are not abandoned (objects still to sort). */
int  alloc_known(const alloc_t *a);
/* Parts the cell still has on its hands: confirmed tracks (confirm_hits sightings) and
 * held ones, abandoned ones included (they lie there still); *abandoned (may be NULL)
 * gets how many of them were given up after max_retries. */
int  alloc_pending(const alloc_t *a, int *abandoned);

#endif
