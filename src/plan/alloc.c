/* alloc: see alloc.h. */
#include "plan/alloc.h"

#include <assert.h>
#include <math.h>
#include <stddef.h>

void alloc_from_config(const duet_config_t *cfg, alloc_params_t *p)
{
    p->mode = cfg->control.alloc_mode == CONFIG_ALLOC_NEAREST ? ALLOC_NEAREST : ALLOC_BY_CLASS;
    p->arm_class[0] = cfg->control.arm_class[0];
    p->arm_class[1] = cfg->control.arm_class[1];
    p->assoc_radius = cfg->control.assoc_radius;
    p->pos_alpha = 0.3;   /* not a config key: weight of a new sighting in the position filter */
    p->confirm_hits = cfg->control.confirm_hits;
    p->vanish_timeout = cfg->control.vanish_timeout;
    p->forget_timeout = cfg->control.forget_timeout > cfg->control.vanish_timeout
                            ? cfg->control.forget_timeout : cfg->control.vanish_timeout;
    p->retry_cooldown = cfg->control.retry_cooldown;
    p->max_retries = cfg->control.max_retries;
    p->region_min = cfg->control.pick_min;
    p->region_max = cfg->control.pick_max;
    p->reach_max = cfg->control.reach_max;
    for (int i = 0; i < 2; i++) {
        tf_t wb = config_world_from_base(cfg, i);
        p->arm_base[i] = wb.t;
        p->bin_xy[i] = tf_apply(wb, cfg->arm[i].drop);   /* the bins under the drop poses */
    }
    p->bin_half = 0.5 * cfg->cell.bin_size + cfg->cell.bin_wall;
}

void alloc_init(alloc_t *a, const alloc_params_t *p)
{
    assert(a != NULL && p != NULL);
    /* alloc.h ranges (config-validated): confirm_hits >= 1, forget >= vanish, alpha 0..1 */
    assert(p->confirm_hits >= 1 && p->max_retries >= 0);
    assert(!(p->forget_timeout < p->vanish_timeout));
    assert(p->pos_alpha >= 0.0 && p->pos_alpha <= 1.0);
    a->p = *p;
    for (int i = 0; i < ALLOC_MAX_TRACKS; i++) {
        a->tracks[i].used = 0;
        a->tracks[i].owner = -1;
        a->tracks[i].id = -1;
    }
    a->next_id = 0;
    a->sorted = a->ignored = a->overflow = 0;
}

int alloc_in_bin(const alloc_params_t *p, v3_t x)
{
    for (int k = 0; k < 2; k++)
        if (p->bin_half > 0.0 && fabs(x.x - p->bin_xy[k].x) < p->bin_half &&
            fabs(x.y - p->bin_xy[k].y) < p->bin_half)
            return 1;
    return 0;
}

static int in_region(const alloc_params_t *p, v3_t x)
{
    if (alloc_in_bin(p, x))
        return 0;
    return x.x >= p->region_min.x && x.x <= p->region_max.x && x.y >= p->region_min.y &&
           x.y <= p->region_max.y && x.z >= p->region_min.z && x.z <= p->region_max.z;
}

/* Matches detections to the existing tracks, oldest track first (lowest id = oldest):
 * claimed objects keep their detection even when a newcomer appears close by. Bounded:
 * 32 x (32 + 64). used[j] marks the detections taken. */
static void match_tracks(alloc_t *a, const alloc_det_t *dets, int n, int used[], int64_t t_us)
{
    int visited[ALLOC_MAX_TRACKS];
    for (int i = 0; i < ALLOC_MAX_TRACKS; i++)
        visited[i] = !a->tracks[i].used || a->tracks[i].held;
    for (int pass = 0; pass < ALLOC_MAX_TRACKS; pass++) {
        int ti = -1;
        for (int i = 0; i < ALLOC_MAX_TRACKS; i++)
            if (!visited[i] && (ti < 0 || a->tracks[i].id < a->tracks[ti].id))
                ti = i;
        if (ti < 0)
            break;
        visited[ti] = 1;
        alloc_track_t *t = &a->tracks[ti];
        int best = -1;
        double bd = a->p.assoc_radius;
        for (int j = 0; j < n; j++) {
            if (used[j] || dets[j].cls != t->cls)
                continue;
            double d = v3_dist(dets[j].xyz, t->xyz);
            if (d <= bd) {
                bd = d;
                best = j;
            }
        }
        if (best < 0)
            continue;
        used[best] = 1;
        t->last_us = t_us;
        t->xyz = v3_add(t->xyz, v3_scale(v3_sub(dets[best].xyz, t->xyz), a->p.pos_alpha));
        t->yaw = dets[best].yaw;
        t->size = dets[best].size;
        if (t->hits < 1000000)
            t->hits++;
    }
}

/* New tracks for the detections left. A detection right on a held track is the part in
 * the gripper's shadow or the part itself being lifted: not a new object. */
static void new_tracks(alloc_t *a, const alloc_det_t *dets, int n, const int used[], int64_t t_us)
{
    for (int j = 0; j < n; j++) {
        if (used[j])
            continue;
        int near_held = 0, slot = -1;
        for (int i = 0; i < ALLOC_MAX_TRACKS; i++) {
            alloc_track_t *t = &a->tracks[i];
            if (t->used && t->held && v3_dist(t->xyz, dets[j].xyz) <= a->p.assoc_radius)
                near_held = 1;
            if (!t->used && slot < 0)
                slot = i;
        }
        if (near_held)
            continue;
        if (slot < 0) {
            a->overflow++;
            continue;
        }
        alloc_track_t *t = &a->tracks[slot];
        t->used = 1;
        t->id = a->next_id;
        a->next_id = a->next_id < 0x3fffffff ? a->next_id + 1 : 0;
        t->cls = dets[j].cls;
        t->xyz = dets[j].xyz;
        t->yaw = dets[j].yaw;
        t->size = dets[j].size;
        t->first_us = t->last_us = t_us;
        t->hits = 1;
        t->owner = -1;
        t->held = 0;
        t->retries = 0;
        t->abandoned = 0;
        t->cooldown_until_us = t_us;
    }
}

void alloc_update(alloc_t *a, const alloc_det_t *dets, int n, int64_t t_us)
{
    assert(a != NULL); /* dets NULL or n < 0 is handled: an empty frame */
    if (n > ALLOC_MAX_DETS)
        n = ALLOC_MAX_DETS;
    if (n < 0 || !dets)
        n = 0;
    int used[ALLOC_MAX_DETS];
    for (int j = 0; j < n; j++) {
        used[j] = 0;
        if (!v3_isfinite(dets[j].xyz) || !in_region(&a->p, dets[j].xyz) ||
            (dets[j].cls != 0 && dets[j].cls != 1)) {
            used[j] = 1;
            a->ignored++;
        }
    }
    match_tracks(a, dets, n, used, t_us);
    new_tracks(a, dets, n, used, t_us);
}

static void release(alloc_t *a, alloc_track_t *t, int64_t t_us)
{
    t->owner = -1;
    t->held = 0;
    t->retries++;
    t->cooldown_until_us = t_us + (int64_t)(a->p.retry_cooldown * 1e6);
    if (t->retries > a->p.max_retries)
        t->abandoned = 1;
}

void alloc_expire(alloc_t *a, int64_t t_us, int lost[2])
{
    assert(a != NULL);
    if (lost)
        lost[0] = lost[1] = 0;
    int64_t vanish = (int64_t)(a->p.vanish_timeout * 1e6);
    int64_t forget = (int64_t)(a->p.forget_timeout * 1e6);
    for (int i = 0; i < ALLOC_MAX_TRACKS; i++) {
        alloc_track_t *t = &a->tracks[i];
        if (!t->used || t->held)
            continue;
        int64_t unseen = t_us - t->last_us;
        if (t->owner >= 0 && unseen > vanish) {
            if (lost)
                lost[t->owner] = 1;
            release(a, t, t_us);
        }
        if (t->owner < 0 && unseen > forget)
            t->used = 0;
    }
}

static int claimable(const alloc_t *a, const alloc_track_t *t, int arm, int64_t t_us)
{
    if (!t->used || t->owner >= 0 || t->held || t->abandoned || t->hits < a->p.confirm_hits ||
        t_us < t->cooldown_until_us)
        return 0;
    if (a->p.mode == ALLOC_BY_CLASS && t->cls != a->p.arm_class[arm])
        return 0;
    v3_t b = a->p.arm_base[arm];
    return hypot(t->xyz.x - b.x, t->xyz.y - b.y) <= a->p.reach_max;
}

/* The claimable track nearest `from` for arm k (index into tracks, -1 when none) and its
 * distance: ties to the lower track id (deterministic). */
static int nearest_claimable(const alloc_t *a, int k, v3_t from, int64_t t_us, double *dist)
{
    int best = -1;
    double bd = INFINITY;
    for (int i = 0; i < ALLOC_MAX_TRACKS; i++) {
        const alloc_track_t *t = &a->tracks[i];
        if (!claimable(a, t, k, t_us))
            continue;
        double d = v3_dist(t->xyz, from);
        if (!isfinite(d))
            d = 1e9;
        if (d < bd || (d == bd && best >= 0 && t->id < a->tracks[best].id)) {
            bd = d;
            best = i;
        }
    }
    *dist = bd;
    return best;
}

void alloc_assign(alloc_t *a, const int free_arm[2], const v3_t tool[2], int64_t t_us,
                  int out_id[2])
{
    assert(a != NULL && free_arm != NULL && tool != NULL && out_id != NULL);
    out_id[0] = out_id[1] = -1;
    int want[2];
    for (int k = 0; k < 2; k++)
        want[k] = free_arm[k] && alloc_claim_of(a, k) < 0;
    /* Repeatedly take the globally nearest (arm, object) pair: at most two rounds. */
    for (int round = 0; round < 2; round++) {
        int bi = -1, bk = -1;
        double bd = INFINITY;
        for (int k = 0; k < 2; k++) {
            double d;
            int i = want[k] ? nearest_claimable(a, k, tool[k], t_us, &d) : -1;
            /* Ties: lower track id, then the left arm (deterministic). */
            if (i >= 0 && (d < bd || (d == bd && bi >= 0 && a->tracks[i].id < a->tracks[bi].id))) {
                bd = d;
                bi = i;
                bk = k;
            }
        }
        if (bi < 0)
            break;
        a->tracks[bi].owner = bk;
        out_id[bk] = a->tracks[bi].id;
        want[bk] = 0;
    }
}

int alloc_peek(const alloc_t *a, int arm, v3_t from, int64_t t_us)
{
    assert(a != NULL && arm >= 0 && arm < 2);
    double d;
    int i = nearest_claimable(a, arm, from, t_us, &d);
    return i >= 0 ? a->tracks[i].id : -1;
}

const alloc_track_t *alloc_get(const alloc_t *a, int id)
{
    assert(a != NULL);
    if (id < 0)
        return NULL;
    for (int i = 0; i < ALLOC_MAX_TRACKS; i++)
        if (a->tracks[i].used && a->tracks[i].id == id)
            return &a->tracks[i];
    return NULL;
}

int alloc_claim_of(const alloc_t *a, int arm)
{
    assert(a != NULL);
    for (int i = 0; i < ALLOC_MAX_TRACKS; i++)
        if (a->tracks[i].used && a->tracks[i].owner == arm)
            return a->tracks[i].id;
    return -1;
}

static alloc_track_t *find(alloc_t *a, int id)
{
    return (alloc_track_t *)alloc_get(a, id);
}

void alloc_hold(alloc_t *a, int id, int held)
{
    alloc_track_t *t = find(a, id);
    if (t && t->owner >= 0)
        t->held = held ? 1 : 0;
}

void alloc_fail(alloc_t *a, int id, int64_t t_us)
{
    alloc_track_t *t = find(a, id);
    if (t) {
        t->last_us = t_us; /* give it a fresh vanish window */
        release(a, t, t_us);
    }
}

int alloc_adopt(alloc_t *a, int arm, v3_t xyz, int64_t t_us)
{
    if (arm < 0 || arm > 1 || !v3_isfinite(xyz))
        return -1;
    for (int i = 0; i < ALLOC_MAX_TRACKS; i++) {
        alloc_track_t *t = &a->tracks[i];
        if (t->used)
            continue;
        t->used = 1;
        t->id = a->next_id;
        a->next_id = a->next_id < 0x3fffffff ? a->next_id + 1 : 0;
        t->cls = a->p.mode == ALLOC_BY_CLASS ? a->p.arm_class[arm] : -1;
        t->xyz = xyz;
        t->yaw = 0.0;
        t->size = 0.0;
        t->first_us = t->last_us = t_us;
        t->hits = a->p.confirm_hits;
        t->owner = arm;
        t->held = 1;
        t->retries = 0;
        t->abandoned = 0;
        t->cooldown_until_us = t_us;
        return t->id;
    }
    a->overflow++;
    return -1;
}

void alloc_done(alloc_t *a, int id)
{
    alloc_track_t *t = find(a, id);
    if (t) {
        t->used = 0;
        t->owner = -1;
        t->held = 0;
        a->sorted++;
    } else if (id < 0) {
        a->sorted++;   /* an adopted part without a track */
    }
}

int alloc_known(const alloc_t *a)
{
    assert(a != NULL);
    int n = 0;
    for (int i = 0; i < ALLOC_MAX_TRACKS; i++)
        if (a->tracks[i].used && !a->tracks[i].abandoned)
            n++;
    return n;
}

int alloc_pending(const alloc_t *a, int *abandoned)
{
    int n = 0, ab = 0;
    for (int i = 0; i < ALLOC_MAX_TRACKS; i++) {
        const alloc_track_t *t = &a->tracks[i];
        if (!t->used || (t->hits < a->p.confirm_hits && !t->held))
            continue;
        n++;
        ab += t->abandoned ? 1 : 0;
    }
    if (abandoned)
        *abandoned = ab;
    return n;
}
