/* scenario: see scenario.h. */
#include "scenario.h"

#include <libconfig.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

void scenario_region_default(scenario_region_t *r)
{
    /* World = left base. Both arms reach x in [0.2, 0.56] (the right base is at
     * 0.761 m); the camera sees y in about [-0.09, 0.51]; the bins are at y = -0.15. */
    r->xmin = 0.22;
    r->xmax = 0.54;
    r->ymin = 0.02;
    r->ymax = 0.32;
    r->mid_xmin = 0.33;
    r->mid_xmax = 0.43;
    r->conflict_share = 0.4;
    r->nut_base_x = 0.0;
    r->nut_base_y = 0.0;
    r->bolt_base_x = 0.761;
    r->bolt_base_y = 0.0;
    r->reach = 0.47; /* the planner's control.reach_max_m is 0.48 m; IK reaches ~0.52 */
}

static int reachable(const scenario_region_t *r, const world_object_spec_t *o)
{
    double bx = o->cls == WORLD_CLASS_NUT ? r->nut_base_x : r->bolt_base_x;
    double by = o->cls == WORLD_CLASS_NUT ? r->nut_base_y : r->bolt_base_y;
    return hypot(o->x - bx, o->y - by) <= r->reach;
}

double scenario_footprint(const world_object_spec_t *o)
{
    double s, h, d;
    if (world_fastener_size(o->metric, &s, &h, &d) != 0)
        return 0.02;
    if (o->cls == WORLD_CLASS_NUT)
        return s / sqrt(3.0); /* across corners / 2 */
    double L = o->length > 0 ? o->length : (o->metric <= 8 ? 0.030 : 0.040);
    return (L + 0.008) / 2;
}

/* splitmix64: small, portable, good enough for placements. */
static uint64_t next_u64(uint64_t *s)
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static double uniform(uint64_t *s, double lo, double hi)
{
    return lo + (hi - lo) * ((double)(next_u64(s) >> 11) / 9007199254740992.0);
}

static int fits(const scenario_t *sc, const world_object_spec_t *o, double gap)
{
    double r = scenario_footprint(o);
    for (int i = 0; i < sc->n; i++) {
        double d = hypot(sc->obj[i].x - o->x, sc->obj[i].y - o->y);
        if (d < r + scenario_footprint(&sc->obj[i]) + gap)
            return 0;
    }
    return 1;
}

static void random_part(uint64_t *s, int cls, world_object_spec_t *o)
{
    static const int sizes[4] = { 6, 8, 10, 12 };
    memset(o, 0, sizeof *o);
    o->cls = cls;
    o->metric = sizes[next_u64(s) % 4];
    if (cls == WORLD_CLASS_BOLT)
        o->length = (o->metric <= 8 ? 0.025 : 0.030) + 0.005 * (double)(next_u64(s) % 4);
    o->yaw = uniform(s, -M3D_PI, M3D_PI);
}

int scenario_random(uint64_t seed, int n, const scenario_region_t *r, scenario_t *out)
{
    if (!r || !out || n < 0 || n > WORLD_MAX_OBJECTS)
        return -1;
    memset(out, 0, sizeof *out);
    snprintf(out->name, sizeof out->name, "random-%llu", (unsigned long long)seed);
    uint64_t s = seed ^ 0x6475657473696dull; /* "duetsim" */
    int pairs = (int)(n * r->conflict_share / 2 + 0.5);
    /* Conflict pairs first: a nut and a bolt 5-15 mm apart in the middle. */
    for (int p = 0; p < pairs && out->n + 2 <= n; p++) {
        int placed = 0;
        for (int tries = 0; tries < 500 && !placed; tries++) {
            world_object_spec_t a, b;
            random_part(&s, WORLD_CLASS_NUT, &a);
            random_part(&s, WORLD_CLASS_BOLT, &b);
            a.x = uniform(&s, r->mid_xmin, r->mid_xmax);
            a.y = uniform(&s, r->ymin + 0.03, r->ymax - 0.03);
            double dir = uniform(&s, -M3D_PI, M3D_PI);
            double dist = scenario_footprint(&a) + scenario_footprint(&b) + uniform(&s, 0.005, 0.015);
            b.x = a.x + dist * cos(dir);
            b.y = a.y + dist * sin(dir);
            if (b.x < r->xmin || b.x > r->xmax || b.y < r->ymin || b.y > r->ymax)
                continue;
            if (!reachable(r, &a) || !reachable(r, &b))
                continue;
            if (!fits(out, &a, 0.01) || !fits(out, &b, 0.01))
                continue;
            out->obj[out->n++] = a;
            if (!fits(out, &b, 0.004)) {
                out->n--;
                continue;
            }
            out->obj[out->n++] = b;
            placed = 1;
        }
        if (!placed)
            return -1;
    }
    while (out->n < n) {
        int placed = 0;
        for (int tries = 0; tries < 1000 && !placed; tries++) {
            world_object_spec_t a;
            random_part(&s, (next_u64(&s) & 1) ? WORLD_CLASS_NUT : WORLD_CLASS_BOLT, &a);
            a.x = uniform(&s, r->xmin, r->xmax);
            a.y = uniform(&s, r->ymin, r->ymax);
            if (reachable(r, &a) && fits(out, &a, 0.015)) {
                out->obj[out->n++] = a;
                placed = 1;
            }
        }
        if (!placed)
            return -1;
    }
    return 0;
}

/* pose = [x m, y m, yaw deg] of object o (line: for the error). 0 or -1 with err. */
static int load_pose(config_setting_t *e, const char *path, int line, world_object_spec_t *o, char *err, int err_len)
{
    config_setting_t *pose = config_setting_get_member(e, "pose");
    if (!pose || !config_setting_is_array(pose) || config_setting_length(pose) != 3) {
        snprintf(err, (size_t)err_len, "%s:%d: pose must be [x m, y m, yaw deg]", path, line);
        return -1;
    }
    double v[3];
    for (int k = 0; k < 3; k++) {
        config_setting_t *x = config_setting_get_elem(pose, (unsigned)k);
        int t = config_setting_type(x);
        v[k] = t == CONFIG_TYPE_FLOAT ? config_setting_get_float(x) : (double)config_setting_get_int(x);
        if (!isfinite(v[k]) || (k < 2 && fabs(v[k]) > 2.0)) {
            snprintf(err, (size_t)err_len, "%s:%d: pose values out of range", path, line);
            return -1;
        }
    }
    o->x = v[0];
    o->y = v[1];
    o->yaw = v[2] * M3D_PI / 180.0;
    return 0;
}

/* held = "left"|"right" with held_pose = [x, y, z, roll, pitch, yaw deg] (a checkpoint's
 * part in a gripper), into out->held[i] and out->held_pose[i]. 0 or -1 with err. */
static int load_held(config_setting_t *e, const char *path, int line, scenario_t *out, int i, char *err,
                     int err_len)
{
    const char *held = NULL;
    config_setting_t *hp = config_setting_get_member(e, "held_pose");
    if (config_setting_lookup_string(e, "held", &held) != CONFIG_TRUE)
        return 0;
    int arm = !strcmp(held, "left") ? 0 : (!strcmp(held, "right") ? 1 : -1);
    if (arm < 0 || !hp || config_setting_length(hp) != 6) {
        snprintf(err, (size_t)err_len, "%s:%d: held must be \"left\" or \"right\" with held_pose = [6]", path, line);
        return -1;
    }
    double h[6];
    for (int k = 0; k < 6; k++) {
        h[k] = config_setting_get_float_elem(hp, k);
        if (!isfinite(h[k]) || fabs(h[k]) > 360.0) {
            snprintf(err, (size_t)err_len, "%s:%d: held_pose values out of range", path, line);
            return -1;
        }
    }
    const double d2r = M3D_PI / 180.0;
    out->held[i] = 1 + arm;
    out->held_pose[i] = tf_from_xyz_euler(v3(h[0], h[1], h[2]), v3(h[3] * d2r, h[4] * d2r, h[5] * d2r));
    return 0;
}

/* Element i of objects = ( ... ) into out->obj[i]. 0 or -1 with err. */
static int load_object(config_setting_t *e, const char *path, scenario_t *out, int i, char *err, int err_len)
{
    int line = config_setting_source_line(e);
    world_object_spec_t *o = &out->obj[i];
    memset(o, 0, sizeof *o);
    const char *cls = NULL;
    int size = 0;
    if (config_setting_lookup_string(e, "class", &cls) != CONFIG_TRUE ||
        (strcmp(cls, "nut") != 0 && strcmp(cls, "bolt") != 0)) {
        snprintf(err, (size_t)err_len, "%s:%d: class must be \"nut\" or \"bolt\"", path, line);
        return -1;
    }
    o->cls = strcmp(cls, "nut") == 0 ? WORLD_CLASS_NUT : WORLD_CLASS_BOLT;
    double s_, h_, d_;
    if (config_setting_lookup_int(e, "size", &size) != CONFIG_TRUE || world_fastener_size(size, &s_, &h_, &d_) != 0) {
        snprintf(err, (size_t)err_len, "%s:%d: size must be 6, 8, 10 or 12 (M size)", path, line);
        return -1;
    }
    o->metric = size;
    double len = 0;
    if (config_setting_lookup_float(e, "length", &len) == CONFIG_TRUE) {
        if (o->cls != WORLD_CLASS_BOLT || !(len >= 0.01 && len <= 0.2)) {
            snprintf(err, (size_t)err_len, "%s:%d: length (bolts only) must be 0.01 .. 0.2 m", path, line);
            return -1;
        }
        o->length = len;
    }
    if (load_pose(e, path, line, o, err, err_len) != 0)
        return -1;
    int grasped = 0;
    if (config_setting_lookup_int(e, "grasped", &grasped) == CONFIG_TRUE)
        o->times_grasped = grasped >= 0 && grasped < 1000 ? grasped : 0;
    return load_held(e, path, line, out, i, err, err_len);
}

/* A checkpoint's resume = { time_s; contacts; q_left; q_right; grip_left; grip_right; }.
 * 0 or -1 with err. */
static int load_resume(config_setting_t *res, const char *path, scenario_t *out, char *err, int err_len)
{
    const char *qn[WORLD_NARMS] = {"q_left", "q_right"};
    double t0 = 0;
    int contacts = 0;
    if (config_setting_lookup_float(res, "time_s", &t0) != CONFIG_TRUE || !(t0 >= 0 && t0 < 1e7) ||
        config_setting_lookup_int(res, "contacts", &contacts) != CONFIG_TRUE || contacts < 0) {
        snprintf(err, (size_t)err_len, "%s:%d: resume needs time_s (s) and contacts", path,
                 config_setting_source_line(res));
        return -1;
    }
    for (int a = 0; a < WORLD_NARMS; a++) {
        config_setting_t *q = config_setting_get_member(res, qn[a]);
        if (!q || config_setting_length(q) != KIN_NJ) {
            snprintf(err, (size_t)err_len, "%s:%d: resume.%s must hold %d joint angles (rad)", path,
                     config_setting_source_line(res), qn[a], KIN_NJ);
            return -1;
        }
        for (int j = 0; j < KIN_NJ; j++) {
            double v = config_setting_get_float_elem(q, j);
            if (!isfinite(v) || fabs(v) > 10.0) {
                snprintf(err, (size_t)err_len, "%s:%d: resume.%s[%d] is not a joint angle", path,
                         config_setting_source_line(res), qn[a], j);
                return -1;
            }
            out->q0[a][j] = v;
        }
    }
    const char *gn[WORLD_NARMS] = {"grip_left", "grip_right"};
    for (int a = 0; a < WORLD_NARMS; a++) {
        double g = 0;
        if (config_setting_lookup_float(res, gn[a], &g) == CONFIG_TRUE && g >= 0 && g <= 1)
            out->grip[a] = g;
    }
    out->resume = 1;
    out->t0 = t0;
    out->contacts0 = contacts;
    return 0;
}

/* The parsed file into out. 0 or -1 with err. */
static int load_parsed(config_t *c, const char *path, scenario_t *out, char *err, int err_len)
{
    const char *name = NULL;
    if (config_lookup_string(c, "name", &name) == CONFIG_TRUE)
        snprintf(out->name, sizeof out->name, "%s", name);
    else
        snprintf(out->name, sizeof out->name, "%s", path);
    config_setting_t *list = config_lookup(c, "objects");
    if (!list || !config_setting_is_list(list)) {
        snprintf(err, (size_t)err_len, "%s: missing list objects = ( { class = ...; size = ...; pose = [x, y, yaw_deg]; }, ... )", path);
        return -1;
    }
    int n = config_setting_length(list);
    if (n > WORLD_MAX_OBJECTS) {
        snprintf(err, (size_t)err_len, "%s: %d objects (at most %d)", path, n, WORLD_MAX_OBJECTS);
        return -1;
    }
    for (int i = 0; i < n; i++)
        if (load_object(config_setting_get_elem(list, (unsigned)i), path, out, i, err, err_len) != 0)
            return -1;
    out->n = n;
    config_setting_t *res = config_lookup(c, "resume");
    return res ? load_resume(res, path, out, err, err_len) : 0;
}

int scenario_load(const char *path, scenario_t *out, char *err, int err_len)
{
    memset(out, 0, sizeof *out);
    config_t c;
    config_init(&c);
    int rc = -1;
    if (config_read_file(&c, path) != CONFIG_TRUE) {
        if (config_error_type(&c) == CONFIG_ERR_FILE_IO)
            snprintf(err, (size_t)err_len, "%s: cannot read the file", path);
        else
            snprintf(err, (size_t)err_len, "%s:%d: %s", path, config_error_line(&c), config_error_text(&c));
    } else {
        rc = load_parsed(&c, path, out, err, err_len);
    }
    config_destroy(&c);
    return rc;
}

int scenario_apply(const scenario_t *s, world_t *w)
{
    for (int i = 0; i < s->n; i++)
        if (world_add_object(w, &s->obj[i]) < 0)
            return -1;
    return 0;
}
