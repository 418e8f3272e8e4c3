/* dataset: see dataset.h. */
#include "render/dataset.h"

#include <errno.h>
#include <math.h>
#include <png.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>

#include "common/log.h"
#include "render/codec.h"

#define DS_PI 3.14159265358979323846

/* ------------------------------------------------------------------------- */
/* Deterministic random numbers (splitmix64). */

typedef struct { uint64_t s; } rng_t;

static uint64_t rng_next(rng_t *r)
{
    uint64_t z = (r->s += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

static double rng_uniform(rng_t *r, double lo, double hi)
{
    return lo + (hi - lo) * ((double)(rng_next(r) >> 11) * (1.0 / 9007199254740992.0));
}

static int rng_int(rng_t *r, int lo, int hi) /* inclusive */
{
    return lo + (int)(rng_next(r) % (uint64_t)(hi - lo + 1));
}

static void set_rgb(uint8_t out[3], double r, double g, double b)
{
    double v[3] = {r, g, b};
    for (int k = 0; k < 3; k++)
        out[k] = (uint8_t)(v[k] < 0 ? 0 : v[k] > 255 ? 255 : v[k]);
}

/* ------------------------------------------------------------------------- */

/* The table region seen by cam, shrunk by a margin so parts are fully in view: the
 * bounding box of the image corners back-projected onto the plane z = tz. */
static void region_of_camera(const render_camera_t *cam, double tz, double *xmin, double *xmax, double *ymin,
                             double *ymax)
{
    double x0 = 1e9, x1 = -1e9, y0 = 1e9, y1 = -1e9;
    double us[2] = {0.0, (double)cam->width}, vs[2] = {0.0, (double)cam->height};
    for (int a = 0; a < 2; a++)
        for (int b = 0; b < 2; b++) {
            v3_t ray_c = v3((us[a] - cam->cx) / cam->fx, (vs[b] - cam->cy) / cam->fy, 1.0);
            v3_t ray_w = tf_rotate(cam->world_from_camera, ray_c);
            v3_t o = cam->world_from_camera.t;
            double t = fabs(ray_w.z) > 1e-9 ? (tz - o.z) / ray_w.z : 0.0;
            v3_t p = v3_axpy(t, ray_w, o);
            if (p.x < x0) x0 = p.x;
            if (p.x > x1) x1 = p.x;
            if (p.y < y0) y0 = p.y;
            if (p.y > y1) y1 = p.y;
        }
    const double margin = 0.03;
    *xmin = x0 + margin; *xmax = x1 - margin;
    *ymin = y0 + margin; *ymax = y1 - margin;
}

void dataset_region(const duet_config_t *cfg, double *xmin, double *xmax, double *ymin, double *ymax)
{
    render_camera_t cam;
    render_camera_from_config(cfg, &cam);
    region_of_camera(&cam, cfg->cell.table_z, xmin, xmax, ymin, ymax);
}

static int overlaps(const dataset_scene_t *s, double x, double y, double r)
{
    for (int i = 0; i < s->nobj; i++) {
        double dx = s->obj[i].center.x - x, dy = s->obj[i].center.y - y;
        double ri = hypot(s->obj[i].half_extent[0], s->obj[i].half_extent[1]);
        if (dx * dx + dy * dy < (r + ri + 0.004) * (r + ri + 0.004))
            return 1;
    }
    return 0;
}

static void metal_colour(rng_t *r, uint8_t rgb[3], double *spec)
{
    int kind = rng_int(r, 0, 9);
    double g = rng_uniform(r, 140, 205);
    if (kind <= 5) {            /* bright zinc / stainless */
        set_rgb(rgb, g, g + rng_uniform(r, -4, 4), g + rng_uniform(r, 0, 10));
        *spec = rng_uniform(r, 0.3, 0.7);
    } else if (kind <= 7) {     /* yellow zinc */
        set_rgb(rgb, g + 15, g, g * 0.65);
        *spec = rng_uniform(r, 0.3, 0.6);
    } else {                    /* black oxide */
        g = rng_uniform(r, 45, 80);
        set_rgb(rgb, g, g, g + 4);
        *spec = rng_uniform(r, 0.2, 0.5);
    }
}

/* Realistic finishes (dataset_scene_realistic): albedo and specular strength. */
static void metal_real(rng_t *r, uint8_t rgb[3], double *spec)
{
    int kind = rng_int(r, 0, 5);
    double g = rng_uniform(r, 120, 215);
    *spec = rng_uniform(r, 0.1, 0.9);
    switch (kind) {
    case 0:  set_rgb(rgb, g, g + rng_uniform(r, -4, 4), g + rng_uniform(r, 0, 12)); break;   /* bright zinc */
    case 1:  set_rgb(rgb, g * 0.92, g * 0.93, g * 0.95); break;                              /* stainless */
    case 2:  set_rgb(rgb, g + 20, g * 0.95, g * 0.55); break;                                /* yellow zinc */
    case 3:  g = rng_uniform(r, 30, 80); set_rgb(rgb, g, g, g + 4); *spec *= 0.6; break;     /* black oxide */
    case 4:  set_rgb(rgb, g + 25, g * 0.78, g * 0.38); break;                                /* brass */
    default: set_rgb(rgb, g * 0.8, g * 0.82, g * 0.8); *spec *= 0.3; break;                  /* galvanised */
    }
}

/* ISO 261 coarse thread pitch (m) of metric size m. */
static double thread_pitch(int metric)
{
    return metric <= 6 ? 0.001 : metric <= 8 ? 0.00125 : metric <= 10 ? 0.0015 : 0.00175;
}

static render_prim_t *add_prim(dataset_scene_t *s)
{
    if (s->nprims >= RENDER_MAX_PRIMS)
        return NULL;
    render_prim_t *p = &s->prims[s->nprims++];
    memset(p, 0, sizeof *p);
    return p;
}

static int place_screw(dataset_scene_t *s, rng_t *r, dataset_object_t *o, const render_fastener_t *f, tf_t *T,
                       double x, double y, double tz, double yaw, const uint8_t rgb[3], int id);

/* A nut lying flat or (real: 3 in 10) on its side; fills o as place_part does. */
static int place_nut(dataset_scene_t *s, rng_t *r, dataset_object_t *o, const render_fastener_t *f, v3_t at,
                     double yaw, const uint8_t rgb[3], int id, int real)
{
    double rc = f->across_flats / sqrt(3.0);
    tf_t T;
    if (real && rng_int(r, 0, 9) < 3) {
        /* On its side, resting on a flat (render.h: the +x flat turned down), its axis
         * horizontal along yaw: real photographs show about a quarter of their nuts so. */
        T = tf_make(m3_mul(m3_rotz(yaw), m3_roty(DS_PI / 2)), v3(at.x, at.y, at.z + f->across_flats / 2));
        o->yaw = atan2(sin(yaw), cos(yaw));
        o->size = f->height;
        o->half_extent[1] = f->height / 2;
        o->half_extent[2] = f->across_flats / 2;
    } else {
        T = tf_make(m3_rotz(yaw), v3(at.x, at.y, at.z + f->height / 2));
        o->yaw = atan2(sin(6 * yaw), cos(6 * yaw)) / 6.0; /* modulo 60 deg, (-30, 30] */
        o->size = f->across_flats;
        o->half_extent[1] = rc;
        o->half_extent[2] = f->height / 2;
    }
    if (render_add_nut(s->prims, &s->nprims, RENDER_MAX_PRIMS, T, f, rgb, id))
        return -1;
    o->world_from_obj = T;
    o->center = T.t;
    o->half_extent[0] = rc;
    return 0;
}

/* A hex bolt resting on a head flat and its shank tip or (real: 1 in 10) standing on its
 * head; fills o as place_part does. */
static int place_hex_bolt(dataset_scene_t *s, rng_t *r, dataset_object_t *o, render_fastener_t *f, v3_t at,
                          double yaw, const uint8_t rgb[3], int id, int real)
{
    double hh = f->height * 0.72;   /* as render_add_bolt */
    double rc = f->across_flats / sqrt(3.0);
    tf_t T;
    if (real && rng_int(r, 0, 9) == 0) {
        /* Standing on its head, the shank up (render_add_bolt: the head at object -x). */
        double L = hh + f->shank_length;
        T = tf_make(m3_mul(m3_rotz(yaw), m3_roty(-DS_PI / 2)), v3(at.x, at.y, at.z + L / 2));
        o->half_extent[0] = rc;
        o->half_extent[2] = L / 2;
    } else {
        if (rng_int(r, 0, 2) == 0)
            f->shank_length = rng_uniform(r, 0.016, 0.05);
        double L = hh + f->shank_length;
        /* Tilt about the bolt's y so that the head's lower flat edge (pivot) and the
         * shank tip both touch the table. */
        double beta = atan2((f->across_flats - f->hole_or_shank) / 2.0, L - hh);
        m3_t R = m3_mul(m3_rotz(yaw), m3_roty(beta));
        v3_t pivot = m3_apply(R, v3(-L / 2 + hh, 0, -f->across_flats / 2));
        T = tf_make(R, v3(at.x, at.y, at.z - pivot.z));
        o->half_extent[0] = L / 2;
        o->half_extent[2] = f->across_flats / 2;
    }
    if (render_add_bolt(s->prims, &s->nprims, RENDER_MAX_PRIMS, T, f, rgb, id))
        return -1;
    o->world_from_obj = T;
    o->center = T.t;
    o->yaw = yaw;
    o->size = f->hole_or_shank;
    o->half_extent[1] = rc;
    return 0;
}

/* A nut (place_nut) or a bolt (place_hex_bolt, or real: a screw); real: the realistic
 * finishes, threads, screws and poses (dataset_scene_realistic). */
static int place_part(dataset_scene_t *s, rng_t *r, int cls, double x, double y, double tz, int id, int real)
{
    static const int sizes[4] = {6, 8, 10, 12};
    int metric = sizes[rng_int(r, 0, 3)];
    render_fastener_t f;
    render_fastener_iso(metric, &f);
    double yaw = rng_uniform(r, -DS_PI, DS_PI);
    uint8_t rgb[3];
    double spec;
    if (real)
        metal_real(r, rgb, &spec);
    else
        metal_colour(r, rgb, &spec);
    dataset_object_t *o = &s->obj[s->nobj];
    memset(o, 0, sizeof *o);
    o->cls = cls;
    o->metric = metric;
    o->id = id;
    o->prim_first = s->nprims;
    if (cls == DATASET_NUT) {
        if (place_nut(s, r, o, &f, v3(x, y, tz), yaw, rgb, id, real))
            return -1;
    } else if (real && rng_int(r, 0, 9) < 4) {
        tf_t T;
        if (place_screw(s, r, o, &f, &T, x, y, tz, yaw, rgb, id))
            return -1;
    } else if (place_hex_bolt(s, r, o, &f, v3(x, y, tz), yaw, rgb, id, real)) {
        return -1;
    }
    for (int k = o->prim_first; k < s->nprims; k++)
        s->prims[k].specular = spec;
    if (real && cls == DATASET_BOLT) {   /* the shank (last primitive): thread bands */
        render_prim_t *sh = &s->prims[s->nprims - 1];
        sh->texture = RENDER_TEX_THREAD;
        sh->tex_scale = thread_pitch(metric);
        set_rgb(sh->rgb2, rgb[0] * 0.55, rgb[1] * 0.55, rgb[2] * 0.55);
    }
    o->prim_count = s->nprims - o->prim_first;
    s->nobj++;
    return 0;
}

/* A screw (class bolt) lying on its round head and its tip: socket cap (ISO 4762:
 * head diameter 1.5 d, height d) or pan head (ISO 14583: about 2 d, 0.6 d), shank
 * 2-6 d. Fills o and *T as place_part does for a bolt. */
static int place_screw(dataset_scene_t *s, rng_t *r, dataset_object_t *o, const render_fastener_t *f, tf_t *T,
                       double x, double y, double tz, double yaw, const uint8_t rgb[3], int id)
{
    double d = f->hole_or_shank;
    int pan = rng_int(r, 0, 1);
    double hr = pan ? d : 0.75 * d, hh = pan ? 0.6 * d : d, len = rng_uniform(r, 2.0, 6.0) * d;
    double L = hh + len;
    /* Tilted about the screw's y so that the head's rim and the shank tip touch the table. */
    double beta = atan2(hr - d / 2, L - hh);
    m3_t R = m3_mul(m3_rotz(yaw), m3_roty(beta));
    v3_t pivot = m3_apply(R, v3(-L / 2 + hh, 0, -hr));
    *T = tf_make(R, v3(x, y, tz - pivot.z));
    /* Cylinder z (its axis) -> screw x, as render_add_bolt. */
    m3_t A;
    A.m[0][0] = 0; A.m[0][1] = 0;  A.m[0][2] = 1;
    A.m[1][0] = 0; A.m[1][1] = -1; A.m[1][2] = 0;
    A.m[2][0] = 1; A.m[2][1] = 0;  A.m[2][2] = 0;
    const double cx[2] = {-L / 2 + hh / 2, -L / 2 + hh + len / 2}, rad[2] = {hr, d / 2}, ln[2] = {hh, len};
    for (int k = 0; k < 2; k++) {
        render_prim_t *p = add_prim(s);
        if (!p)
            return -1;
        p->kind = RENDER_CYLINDER;
        p->world_from_obj = tf_mul(*T, tf_make(A, v3(cx[k], 0, 0)));
        p->dim[0] = rad[k];
        p->dim[1] = ln[k];
        memcpy(p->rgb, rgb, 3);
        memcpy(p->rgb2, rgb, 3);
        p->id = id;
    }
    o->world_from_obj = *T;
    o->center = T->t;
    o->yaw = yaw;
    o->size = d;
    o->half_extent[0] = L / 2;
    o->half_extent[1] = hr;
    o->half_extent[2] = hr;
    return 0;
}

/* Reference objects: a steel pin lying down, a disc (washer-like) or a ball. */
static int place_reference(dataset_scene_t *s, rng_t *r, double x, double y, double tz, int id)
{
    uint8_t rgb[3];
    double spec;
    metal_colour(r, rgb, &spec);
    if (rng_int(r, 0, 4) == 0)
        set_rgb(rgb, rng_uniform(r, 160, 210), rng_uniform(r, 110, 150), rng_uniform(r, 50, 80)); /* brass */
    dataset_object_t *o = &s->obj[s->nobj];
    memset(o, 0, sizeof *o);
    o->cls = DATASET_REFERENCE;
    o->id = id;
    o->prim_first = s->nprims;
    double yaw = rng_uniform(r, -DS_PI, DS_PI);
    render_prim_t *p = add_prim(s);
    if (!p)
        return -1;
    int kind = rng_int(r, 0, 2);
    if (kind == 0) {            /* pin: cylinder axis along x, lying */
        double rad = rng_uniform(r, 0.0025, 0.006), len = rng_uniform(r, 0.02, 0.05);
        m3_t R = m3_mul(m3_rotz(yaw), m3_roty(DS_PI / 2));
        p->kind = RENDER_CYLINDER;
        p->world_from_obj = tf_make(R, v3(x, y, tz + rad));
        p->dim[0] = rad; p->dim[1] = len;
        o->half_extent[0] = len / 2; o->half_extent[1] = rad; o->half_extent[2] = rad;
    } else if (kind == 1) {     /* disc */
        double rad = rng_uniform(r, 0.006, 0.014), th = rng_uniform(r, 0.0012, 0.003);
        p->kind = RENDER_CYLINDER;
        p->world_from_obj = tf_make(m3_rotz(yaw), v3(x, y, tz + th / 2));
        p->dim[0] = rad; p->dim[1] = th;
        o->half_extent[0] = rad; o->half_extent[1] = rad; o->half_extent[2] = th / 2;
    } else {                    /* ball */
        double rad = rng_uniform(r, 0.004, 0.009);
        p->kind = RENDER_SPHERE;
        p->world_from_obj = tf_make(m3_rotz(yaw), v3(x, y, tz + rad));
        p->dim[0] = rad;
        o->half_extent[0] = rad; o->half_extent[1] = rad; o->half_extent[2] = rad;
    }
    memcpy(p->rgb, rgb, 3);
    memcpy(p->rgb2, rgb, 3);
    p->specular = spec;
    p->id = id;
    o->world_from_obj = p->world_from_obj;
    o->center = p->world_from_obj.t;
    o->yaw = yaw;
    o->size = 0.0;
    o->prim_first = s->nprims - 1;
    o->prim_count = 1;
    s->nobj++;
    return 0;
}

/* Unlabelled clutter: coloured blocks and tape rolls. */
static void place_distractor(dataset_scene_t *s, rng_t *r, double x, double y, double tz)
{
    render_prim_t *p = add_prim(s);
    if (!p)
        return;
    double yaw = rng_uniform(r, -DS_PI, DS_PI);
    set_rgb(p->rgb, rng_uniform(r, 20, 240), rng_uniform(r, 20, 240), rng_uniform(r, 20, 240));
    memcpy(p->rgb2, p->rgb, 3);
    if (rng_int(r, 0, 1) == 0) {
        p->kind = RENDER_BOX;
        p->dim[0] = rng_uniform(r, 0.02, 0.08);
        p->dim[1] = rng_uniform(r, 0.02, 0.08);
        p->dim[2] = rng_uniform(r, 0.01, 0.05);
        p->world_from_obj = tf_make(m3_rotz(yaw), v3(x, y, tz + p->dim[2] / 2));
    } else {
        p->kind = RENDER_CYLINDER;
        p->dim[0] = rng_uniform(r, 0.015, 0.045);
        p->dim[1] = rng_uniform(r, 0.01, 0.05);
        p->world_from_obj = tf_make(m3_rotz(yaw), v3(x, y, tz + p->dim[1] / 2));
    }
    p->id = 0;
}

/* An unlabelled washer (ISO 7089: inner d1, outer d2, thickness h) lying flat. */
static void place_washer(dataset_scene_t *s, rng_t *r, double x, double y, double tz)
{
    static const double iso[4][3] = {{0.0064, 0.012, 0.0016}, {0.0084, 0.016, 0.0016},
                                     {0.0105, 0.020, 0.0020}, {0.013, 0.024, 0.0025}};
    render_prim_t *p = add_prim(s);
    if (!p)
        return;
    const double *w = iso[rng_int(r, 0, 3)];
    double spec;
    metal_real(r, p->rgb, &spec);
    memcpy(p->rgb2, p->rgb, 3);
    p->specular = spec;
    p->kind = RENDER_CYLINDER;
    p->dim[0] = w[1] / 2;
    p->dim[1] = w[2];
    p->dim[2] = w[0] / 2;
    p->world_from_obj = tf_make(m3_identity(), v3(x, y, tz + w[2] / 2));
}

/* A capsule between two world points. */
static void add_capsule(dataset_scene_t *s, v3_t a, v3_t b, double rad, const uint8_t rgb[3])
{
    render_prim_t *p = add_prim(s);
    if (!p)
        return;
    v3_t d = v3_sub(b, a);
    double len = v3_norm(d);
    v3_t z = v3_unit_or(d, v3(0, 0, 1));
    v3_t x = v3_unit_or(v3_cross(fabs(z.z) < 0.9 ? v3(0, 0, 1) : v3(1, 0, 0), z), v3(1, 0, 0));
    v3_t y = v3_cross(z, x);
    m3_t R;
    R.m[0][0] = x.x; R.m[0][1] = y.x; R.m[0][2] = z.x;
    R.m[1][0] = x.y; R.m[1][1] = y.y; R.m[1][2] = z.y;
    R.m[2][0] = x.z; R.m[2][1] = y.z; R.m[2][2] = z.z;
    p->kind = RENDER_CAPSULE;
    p->world_from_obj = tf_make(R, v3_scale(v3_add(a, b), 0.5));
    p->dim[0] = rad;
    p->dim[1] = len;
    memcpy(p->rgb, rgb, 3);
    memcpy(p->rgb2, rgb, 3);
    p->specular = 0.15;
    p->id = 0;
}

/* An arm reaching in from one of the bases: upper arm, forearm, wrist pointing down,
 * two fingers. */
static void place_arm(dataset_scene_t *s, rng_t *r, const duet_config_t *cfg, double x, double y)
{
    int arm = rng_int(r, 0, 1);
    tf_t wb = config_world_from_base(cfg, arm);
    v3_t base = v3_add(wb.t, v3(0, 0, 0.24));
    double g = rng_uniform(r, 170, 235);
    uint8_t light[3], dark[3];
    set_rgb(light, g, g, g + 3);
    set_rgb(dark, 50, 52, 56);
    double tz = cfg->cell.table_z;
    double hz = tz + rng_uniform(r, 0.015, 0.12);   /* fingertips height */
    v3_t wrist = v3(x, y, hz + 0.12);
    v3_t elbow = v3_scale(v3_add(base, wrist), 0.5);
    elbow.z = tz + rng_uniform(r, 0.25, 0.4);   /* the elbow stays well below the camera */
    add_capsule(s, base, elbow, 0.045, light);
    add_capsule(s, elbow, wrist, 0.04, light);
    add_capsule(s, wrist, v3(x, y, hz + 0.05), 0.035, dark);
    /* Fingers: two boxes either side of the tool axis. */
    double yaw = rng_uniform(r, -DS_PI, DS_PI), gap = rng_uniform(r, 0.02, 0.085);
    for (int k = -1; k <= 1; k += 2) {
        render_prim_t *p = add_prim(s);
        if (!p)
            return;
        p->kind = RENDER_BOX;
        p->dim[0] = 0.012; p->dim[1] = 0.022; p->dim[2] = 0.05;
        v3_t off = m3_apply(m3_rotz(yaw), v3(k * (gap / 2 + 0.006), 0, 0));
        p->world_from_obj = tf_make(m3_rotz(yaw), v3_add(v3(x, y, hz + 0.025), off));
        memcpy(p->rgb, dark, 3);
        memcpy(p->rgb2, dark, 3);
        p->specular = 0.1;
    }
}

/* Ranges of a random light: elevation (rad), ambient and diffuse (0..1), noise up to. */
typedef struct {
    double el[2], ambient[2], diffuse[2], noise_max;
} light_ranges_t;

/* The default light with a uniform elevation in lr->el, any azimuth, ambient, diffuse
 * and noise in their ranges, and a random noise seed (draws in that order). */
static void random_light(dataset_scene_t *s, rng_t *r, const light_ranges_t *lr)
{
    s->light = render_light_default();
    double el = rng_uniform(r, lr->el[0], lr->el[1]), az = rng_uniform(r, -DS_PI, DS_PI);
    s->light.to_light_world = v3(cos(el) * cos(az), cos(el) * sin(az), sin(el));
    s->light.ambient = rng_uniform(r, lr->ambient[0], lr->ambient[1]);
    s->light.diffuse = rng_uniform(r, lr->diffuse[0], lr->diffuse[1]);
    s->light.noise = rng_uniform(r, 0.0, lr->noise_max);
    s->light.noise_seed = (uint32_t)rng_next(r);
}

/* A random light: elevation 0.9..1.5 rad, any azimuth, ambient, diffuse and noise. */
static void scene_light(dataset_scene_t *s, rng_t *r)
{
    const light_ranges_t lr = { { 0.9, 1.5 }, { 0.25, 0.5 }, { 0.45, 0.8 }, 0.04 };
    random_light(s, r, &lr);
}

/* Table: wood most of the time, else a plain speckled top. */
static void scene_table(dataset_scene_t *s, rng_t *r, double tz)
{
    render_prim_t *t = add_prim(s);
    t->kind = RENDER_BOX;
    t->dim[0] = 2.0; t->dim[1] = 1.6; t->dim[2] = 0.04;
    m3_t trot = m3_rotz(rng_int(r, 0, 3) == 0 ? rng_uniform(r, -DS_PI, DS_PI) : rng_uniform(r, -0.15, 0.15));
    t->world_from_obj = tf_make(trot, v3(0.38, 0.2, tz - 0.02));
    if (rng_int(r, 0, 5) > 0) {
        double h = rng_uniform(r, 0.0, 1.0);
        set_rgb(t->rgb, 150 + 80 * h, 100 + 60 * h, 55 + 45 * h);
        double d = rng_uniform(r, 0.5, 0.8);
        set_rgb(t->rgb2, t->rgb[0] * d, t->rgb[1] * d * 0.95, t->rgb[2] * d * 0.9);
        t->texture = RENDER_TEX_WOOD;
        t->tex_scale = rng_uniform(r, 0.006, 0.03);
    } else {
        double g = rng_uniform(r, 60, 230);
        set_rgb(t->rgb, g, g * rng_uniform(r, 0.9, 1.05), g * rng_uniform(r, 0.85, 1.05));
        set_rgb(t->rgb2, t->rgb[0] * 0.8, t->rgb[1] * 0.8, t->rgb[2] * 0.8);
        t->texture = RENDER_TEX_NOISE;
    }
    t->tex_seed = (uint32_t)rng_next(r);
}

/* Realistic light: 30-85 deg elevation, warm to cool, dim to bright, shadows. */
static void scene_light_real(dataset_scene_t *s, rng_t *r)
{
    const light_ranges_t lr = { { 0.52, 1.48 }, { 0.15, 0.55 }, { 0.3, 0.9 }, 0.06 };
    random_light(s, r, &lr);
    double warm = rng_uniform(r, -1.0, 1.0);   /* -1 cool (daylight) .. 1 warm (tungsten) */
    s->light.colour[0] = 1.0 + 0.12 * warm;
    s->light.colour[1] = 1.0;
    s->light.colour[2] = 1.0 - 0.25 * warm;
    s->light.shadow = rng_int(r, 0, 4) ? rng_uniform(r, 0.2, 0.65) : 0.0;
    s->light.background_rgb[0] = s->light.background_rgb[1] = s->light.background_rgb[2] =
        (uint8_t)rng_int(r, 10, 120);
}

/* Realistic table tops (4 x 4 m: the view at 1.2 m is ~1.8 m across): wood,
 * chipboard, MDF, brushed steel, a rubber mat or a painted top. */
static void scene_table_real(dataset_scene_t *s, rng_t *r, double tz, v3_t centre)
{
    render_prim_t *t = add_prim(s);
    t->kind = RENDER_BOX;
    t->dim[0] = 4.0; t->dim[1] = 4.0; t->dim[2] = 0.04;
    t->world_from_obj = tf_make(m3_rotz(rng_uniform(r, -DS_PI, DS_PI)), v3(centre.x, centre.y, tz - 0.02));
    double h = rng_uniform(r, 0.0, 1.0), d = rng_uniform(r, 0.5, 0.85), g = rng_uniform(r, 20, 230);
    int kind = rng_int(r, 0, 7);
    if (kind <= 2) {            /* wood, light to dark */
        set_rgb(t->rgb, 90 + 150 * h, 55 + 110 * h, 30 + 80 * h);
        set_rgb(t->rgb2, t->rgb[0] * d, t->rgb[1] * d * 0.95, t->rgb[2] * d * 0.9);
        t->texture = RENDER_TEX_WOOD;
        t->tex_scale = rng_uniform(r, 0.004, 0.03);
    } else if (kind == 3) {     /* chipboard */
        set_rgb(t->rgb, 170 + 50 * h, 135 + 45 * h, 90 + 40 * h);
        set_rgb(t->rgb2, t->rgb[0] * d, t->rgb[1] * d, t->rgb[2] * d * 0.9);
        t->texture = RENDER_TEX_CHIP;
        t->tex_scale = rng_uniform(r, 0.002, 0.006);
    } else if (kind == 4) {     /* MDF: fine, low-contrast speckle */
        set_rgb(t->rgb, 150 + 40 * h, 110 + 35 * h, 75 + 30 * h);
        set_rgb(t->rgb2, t->rgb[0] * 0.9, t->rgb[1] * 0.9, t->rgb[2] * 0.9);
        t->texture = RENDER_TEX_NOISE;
    } else if (kind == 5) {     /* brushed steel */
        set_rgb(t->rgb, 110 + 90 * h, 112 + 90 * h, 116 + 90 * h);
        set_rgb(t->rgb2, t->rgb[0] * d, t->rgb[1] * d, t->rgb[2] * d);
        t->texture = RENDER_TEX_BRUSHED;
        t->specular = rng_uniform(r, 0.05, 0.3);
    } else if (kind == 6) {     /* rubber mat: dark, green, blue or grey */
        double c[4][3] = {{35, 35, 38}, {40, 85, 60}, {40, 60, 100}, {70, 72, 75}};
        const double *k = c[rng_int(r, 0, 3)];
        set_rgb(t->rgb, k[0], k[1], k[2]);
        set_rgb(t->rgb2, k[0] * 1.3, k[1] * 1.3, k[2] * 1.3);
        t->texture = RENDER_TEX_NOISE;
    } else {                    /* painted or laminate */
        set_rgb(t->rgb, g, g * rng_uniform(r, 0.85, 1.1), g * rng_uniform(r, 0.8, 1.1));
        set_rgb(t->rgb2, t->rgb[0] * 0.93, t->rgb[1] * 0.93, t->rgb[2] * 0.93);
        t->texture = RENDER_TEX_NOISE;
    }
    t->tex_seed = (uint32_t)rng_next(r);
}

/* Realistic camera: 0.4-1.2 m above the table, 380-1700 px/m, tilted up to 4 deg,
 * principal point moved up to 15 px, xy moved up to 10 cm. */
static void scene_camera_real(dataset_scene_t *s, rng_t *r, double tz)
{
    render_camera_t *c = &s->cam;
    double ppm = exp(rng_uniform(r, log(380.0), log(1700.0)));
    double h = rng_uniform(r, 0.4, 1.2);
    c->fx = c->fy = ppm * h;
    c->cx += rng_uniform(r, -15, 15);
    c->cy += rng_uniform(r, -15, 15);
    m3_t tilt = m3_mul(m3_rotx(rng_uniform(r, -0.07, 0.07)), m3_roty(rng_uniform(r, -0.07, 0.07)));
    c->world_from_camera.R = m3_mul(c->world_from_camera.R, tilt);
    c->world_from_camera.t.x += rng_uniform(r, -0.1, 0.1);
    c->world_from_camera.t.y += rng_uniform(r, -0.1, 0.1);
    c->world_from_camera.t.z = tz + h;
}

/* What the sensor and its processing add (dataset_look_t). */
static void scene_look_real(dataset_scene_t *s, rng_t *r)
{
    dataset_look_t *l = &s->look;
    l->on = 1;
    l->exposure = exp(rng_uniform(r, log(0.6), log(1.5)));
    for (int c = 0; c < 3; c++)
        l->wb[c] = rng_uniform(r, 0.85, 1.15);
    l->blur_px = rng_int(r, 0, 2) ? rng_uniform(r, 0.0, 1.2) : 0.0;
    l->jpeg_quality = rng_int(r, 0, 9) < 7 ? rng_int(r, 50, 95) : 0;
}

/* Parts in the region [x0, x1] x [y0, y1], sometimes clustered (near-goal conflicts
 * put parts close together), then references and distractors; ids from *id. */
static void scene_parts(dataset_scene_t *s, rng_t *r, double x0, double x1, double y0, double y1, double tz,
                        int *id, int real)
{
    int nparts = rng_int(r, 3, 16);
    int cluster = rng_int(r, 0, 2) == 0;
    double ccx = rng_uniform(r, x0 + 0.08, x1 - 0.08), ccy = rng_uniform(r, y0 + 0.08, y1 - 0.08);
    for (int i = 0; i < nparts && s->nobj < DATASET_MAX_OBJECTS - 8; i++) {
        int cls = rng_int(r, 0, 1) ? DATASET_NUT : DATASET_BOLT;
        for (int tries = 0; tries < 30; tries++) {
            double x, y;
            if (cluster && i < 6) {
                x = ccx + rng_uniform(r, -0.05, 0.05);
                y = ccy + rng_uniform(r, -0.05, 0.05);
            } else {
                x = rng_uniform(r, x0, x1);
                y = rng_uniform(r, y0, y1);
            }
            if (overlaps(s, x, y, cls == DATASET_BOLT ? 0.03 : 0.012))
                continue;
            place_part(s, r, cls, x, y, tz, (*id)++, real);
            break;
        }
    }
}

/* References (class reference) and distractors (no class) around the parts. */
static void scene_others(dataset_scene_t *s, rng_t *r, double x0, double x1, double y0, double y1, double tz,
                         int *id, int real)
{
    int nref = rng_int(r, 0, 3);
    for (int i = 0; i < nref; i++) {
        for (int tries = 0; tries < 30; tries++) {
            double x = rng_uniform(r, x0, x1), y = rng_uniform(r, y0, y1);
            if (overlaps(s, x, y, 0.03))
                continue;
            place_reference(s, r, x, y, tz, (*id)++);
            break;
        }
    }
    int ndis = rng_int(r, 0, 3);
    for (int i = 0; i < ndis; i++) {
        for (int tries = 0; tries < 30; tries++) {
            double x = rng_uniform(r, x0 - 0.05, x1 + 0.05), y = rng_uniform(r, y0 - 0.05, y1 + 0.05);
            if (overlaps(s, x, y, 0.06))
                continue;
            place_distractor(s, r, x, y, tz);
            break;
        }
    }
    for (int i = real ? rng_int(r, 0, 4) : 0; i > 0; i--)
        place_washer(s, r, rng_uniform(r, x0, x1), rng_uniform(r, y0, y1), tz);
}

/* dataset_scene_random (real = 0) or dataset_scene_realistic (real = 1). */
static int scene_build(const duet_config_t *cfg, uint64_t seed, int real, dataset_scene_t *s)
{
    if (!cfg || !s)
        return -1;
    memset(s, 0, sizeof *s);
    rng_t r = {seed * 0x2545F4914F6CDD1DULL + 12345};
    render_camera_from_config(cfg, &s->cam);
    double tz = cfg->cell.table_z;
    double x0, x1, y0, y1;
    if (real) {
        scene_camera_real(s, &r, tz);
        scene_look_real(s, &r);
        scene_light_real(s, &r);
        region_of_camera(&s->cam, tz, &x0, &x1, &y0, &y1);
        scene_table_real(s, &r, tz, v3((x0 + x1) / 2, (y0 + y1) / 2, tz));
    } else {
        scene_light(s, &r);
        scene_table(s, &r, tz);
        dataset_region(cfg, &x0, &x1, &y0, &y1);
    }
    int id = 1;
    scene_parts(s, &r, x0, x1, y0, y1, tz, &id, real);
    scene_others(s, &r, x0, x1, y0, y1, tz, &id, real);
    s->first_occluder = s->nprims;
    if (rng_int(&r, 0, 2) == 0)
        place_arm(s, &r, cfg, rng_uniform(&r, x0, x1), rng_uniform(&r, y0, y1));
    return 0;
}

int dataset_scene_random(const duet_config_t *cfg, uint64_t seed, dataset_scene_t *s)
{
    return scene_build(cfg, seed, 0, s);
}

int dataset_scene_realistic(const duet_config_t *cfg, uint64_t seed, dataset_scene_t *s)
{
    return scene_build(cfg, seed, 1, s);
}

/* One channel-interleaved line of n pixels (stride `step` bytes between pixels)
 * blurred with the normalised kernel k[-R..R] (clamped at the ends), in place. */
static void blur_line(uint8_t *px, int n, int step, const float *k, int R)
{
    float buf[3 * 8192];
    for (int i = 0; i < n; i++)
        for (int c = 0; c < 3; c++)
            buf[3 * i + c] = px[(size_t)i * step + c];
    for (int i = 0; i < n; i++)
        for (int c = 0; c < 3; c++) {
            float acc = 0.0f;
            for (int j = -R; j <= R; j++) {
                int q = i + j < 0 ? 0 : i + j >= n ? n - 1 : i + j;
                acc += k[j + R] * buf[3 * q + c];
            }
            px[(size_t)i * step + c] = (uint8_t)(acc < 0 ? 0 : acc > 255 ? 255 : acc + 0.5f);
        }
}

/* The look (dataset_look_t): exposure and white balance, then a separable Gaussian blur. */
static void apply_look(const dataset_look_t *l, uint8_t *rgb, int w, int h)
{
    size_t npx = (size_t)w * (size_t)h;
    for (size_t k = 0; k < npx; k++)
        for (int c = 0; c < 3; c++) {
            double v = rgb[3 * k + c] * l->exposure * l->wb[c];
            rgb[3 * k + c] = (uint8_t)(v > 255 ? 255 : v + 0.5);
        }
    if (!(l->blur_px > 0.05) || w > 8192 || h > 8192)
        return;
    float k[9];
    int R = (int)ceil(2.5 * l->blur_px);
    R = R > 4 ? 4 : R;
    float sum = 0.0f;
    for (int j = -R; j <= R; j++)
        sum += (k[j + R] = (float)exp(-0.5 * j * j / (l->blur_px * l->blur_px)));
    for (int j = 0; j <= 2 * R; j++)
        k[j] /= sum;
    for (int y = 0; y < h; y++)
        blur_line(rgb + (size_t)y * w * 3, w, 3, k, R);
    for (int x = 0; x < w; x++)
        blur_line(rgb + (size_t)x * 3, h, w * 3, k, R);
}

int dataset_render(const dataset_scene_t *s, uint8_t *rgb, uint16_t *depth, uint16_t *id,
                   uint16_t *id_free, float *zbuf)
{
    if (!s || !rgb || !depth || !id || !id_free || !zbuf)
        return -1;
    size_t npx = (size_t)s->cam.width * (size_t)s->cam.height;
    if (s->first_occluder < s->nprims) {
        /* The id image without occluders (colour discarded). */
        render_light_t l = s->light;
        l.noise = 0.0;
        if (render_frame(&s->cam, &l, s->prims, s->first_occluder, rgb, NULL, id_free, zbuf) < 0)
            return -1;
    }
    if (render_frame(&s->cam, &s->light, s->prims, s->nprims, rgb, depth, id, zbuf) < 0)
        return -1;
    if (s->first_occluder >= s->nprims)
        memcpy(id_free, id, npx * sizeof *id);
    if (s->look.on)
        apply_look(&s->look, rgb, s->cam.width, s->cam.height);
    return 0;
}

static void proj(const dataset_scene_t *s, v3_t p, double *u, double *v)
{
    double z;
    if (!render_project(&s->cam, p, u, v, &z)) {
        *u = -1e6;
        *v = -1e6;
    }
}

/* Pixels of each object in view (cnt_vis) and in the view without occluders (cnt_free). */
static void count_pixels(const dataset_scene_t *s, const uint16_t *id, const uint16_t *id_free, int *cnt_vis,
                         int *cnt_free)
{
    int W = s->cam.width, H = s->cam.height;
    int id_to_obj[256];
    for (int k = 0; k < 256; k++)
        id_to_obj[k] = -1;
    for (int i = 0; i < s->nobj; i++)
        if (s->obj[i].id > 0 && s->obj[i].id < 256)
            id_to_obj[s->obj[i].id] = i;
    memset(cnt_vis, 0, (DATASET_MAX_OBJECTS + 1) * sizeof *cnt_vis);
    memset(cnt_free, 0, (DATASET_MAX_OBJECTS + 1) * sizeof *cnt_free);
    for (int k = 0; k < W * H; k++) {
        if (id[k] > 0 && id[k] < 256 && id_to_obj[id[k]] >= 0)
            cnt_vis[id_to_obj[id[k]]]++;
        if (id_free[k] > 0 && id_free[k] < 256 && id_to_obj[id_free[k]] >= 0)
            cnt_free[id_to_obj[id_free[k]]]++;
    }
}

/* A bolt's or reference's label: a rectangle along the projected long axis, spanning
 * the projected corners of the object's bounding box, symmetric about the projected
 * centre (cu, cv). */
static void long_box(const dataset_scene_t *s, const dataset_object_t *o, double cu, double cv, double *half_w,
                     double *half_h, double *ang)
{
    v3_t ax = m3_col(o->world_from_obj.R, 0);
    if (o->cls == DATASET_NUT)   /* on its side: the long axis lies across its own */
        ax = v3_cross(v3(0, 0, 1), m3_col(o->world_from_obj.R, 2));
    if (o->cls == DATASET_REFERENCE && o->half_extent[0] == o->half_extent[1])
        ax = v3(cos(o->yaw), sin(o->yaw), 0);
    if (o->cls == DATASET_REFERENCE && s->prims[o->prim_first].kind == RENDER_CYLINDER &&
        o->half_extent[0] != o->half_extent[1])
        ax = m3_col(o->world_from_obj.R, 2);  /* pin: its cylinder axis */
    v3_t up = v3(0, 0, 1);
    v3_t side = v3_unit_or(v3_cross(up, ax), v3(0, 1, 0));
    v3_t axh = v3_unit_or(v3_cross(side, up), v3(1, 0, 0));
    double ua, va, ub, vb;
    proj(s, v3_axpy(-o->half_extent[0], axh, o->center), &ua, &va);
    proj(s, v3_axpy(o->half_extent[0], axh, o->center), &ub, &vb);
    *ang = atan2(vb - va, ub - ua);
    double ca = cos(*ang), sa = sin(*ang);
    double lo0 = 1e9, hi0 = -1e9, lo1 = 1e9, hi1 = -1e9;
    for (int a = -1; a <= 1; a += 2)
        for (int b = -1; b <= 1; b += 2)
            for (int c = -1; c <= 1; c += 2) {
                v3_t p = o->center;
                p = v3_axpy(a * o->half_extent[0], axh, p);
                p = v3_axpy(b * o->half_extent[1], side, p);
                p = v3_axpy(c * o->half_extent[2], up, p);
                double pu, pv;
                proj(s, p, &pu, &pv);
                double e0 = (pu - cu) * ca + (pv - cv) * sa;
                double e1 = -(pu - cu) * sa + (pv - cv) * ca;
                if (e0 < lo0) lo0 = e0;
                if (e0 > hi0) hi0 = e0;
                if (e1 < lo1) lo1 = e1;
                if (e1 > hi1) hi1 = e1;
            }
    *half_w = fmax(-lo0, hi0);
    *half_h = fmax(-lo1, hi1);
}

int dataset_labels(const dataset_scene_t *s, const uint16_t *id, const uint16_t *id_free,
                   dataset_label_t *out, int max)
{
    if (!s || !id || !id_free || !out)
        return 0;
    int W = s->cam.width, H = s->cam.height;
    int cnt_vis[DATASET_MAX_OBJECTS + 1], cnt_free[DATASET_MAX_OBJECTS + 1];
    count_pixels(s, id, id_free, cnt_vis, cnt_free);
    int n = 0;
    for (int i = 0; i < s->nobj && n < max; i++) {
        const dataset_object_t *o = &s->obj[i];
        double cu, cv;
        proj(s, o->center, &cu, &cv);
        /* Outside the frame (or too near its border to be whole): no label. */
        if (cu < 4 || cv < 4 || cu > W - 4 || cv > H - 4 || cnt_free[i] == 0)
            continue;
        double vis = (double)cnt_vis[i] / (double)cnt_free[i];
        if (vis < 0.45)
            continue;
        dataset_label_t *L = &out[n];
        L->cls = o->cls;
        L->u = cu;
        L->v = cv;
        L->visible = vis;
        L->obj = i;
        double half_w, half_h, ang;
        if (o->cls == DATASET_NUT && m3_col(o->world_from_obj.R, 2).z > 0.5) {
            /* Lying flat: the square of the projected across-corners width, along the
             * image axes. */
            double z;
            render_project(&s->cam, o->center, NULL, NULL, &z);
            half_w = half_h = s->cam.fx * o->half_extent[0] / z;
            ang = 0.0;
        } else {
            long_box(s, o, cu, cv, &half_w, &half_h, &ang);
        }
        double ca = cos(ang), sa = sin(ang);
        const double sg[4][2] = {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}};
        for (int k = 0; k < 4; k++) {
            double du = sg[k][0] * half_w, dv = sg[k][1] * half_h;
            L->corners[k][0] = cu + du * ca - dv * sa;
            L->corners[k][1] = cv + du * sa + dv * ca;
        }
        n++;
    }
    return n;
}

/* ------------------------------------------------------------------------- */
/* Files. */

static int write_png(const char *path, const void *data, int w, int h, int gray16)
{
    FILE *f = fopen(path, "wb");
    if (!f)
        return -1;
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, NULL, NULL);
    png_infop info = png ? png_create_info_struct(png) : NULL;
    if (!png || !info) {
        png_destroy_write_struct(&png, &info);
        fclose(f);
        return -1;
    }
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        fclose(f);
        return -1;
    }
    png_init_io(png, f);
    png_set_compression_level(png, 3);
    png_set_IHDR(png, info, (png_uint_32)w, (png_uint_32)h, gray16 ? 16 : 8,
                 gray16 ? PNG_COLOR_TYPE_GRAY : PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    if (gray16) {
        uint16_t one = 1;
        if (*(const uint8_t *)&one == 1)
            png_set_swap(png);   /* PNG stores 16-bit samples big-endian */
    }
    size_t stride = (size_t)w * (gray16 ? 2 : 3);
    for (int y = 0; y < h; y++)
        png_write_row(png, (png_const_bytep)data + (size_t)y * stride);
    png_write_end(png, NULL);
    png_destroy_write_struct(&png, &info);
    return fclose(f) == 0 ? 0 : -1;
}

int dataset_write_png_rgb(const char *path, const uint8_t *rgb, int w, int h)
{
    return (path && rgb && w > 0 && h > 0) ? write_png(path, rgb, w, h, 0) : -1;
}

int dataset_write_png_gray16(const char *path, const uint16_t *v, int w, int h)
{
    return (path && v && w > 0 && h > 0) ? write_png(path, v, w, h, 1) : -1;
}

/* Like `mkdir -p`: creates the missing parents too (make's build/vision may not exist). */
static int mkdir_p(const char *path)
{
    char buf[1024];
    size_t n = strlen(path);
    if (n == 0 || n >= sizeof buf) {
        errno = ENAMETOOLONG;
        return -1;
    }
    memcpy(buf, path, n + 1);
    for (size_t i = 1; i <= n; i++) {
        if (buf[i] != '/' && buf[i] != '\0')
            continue;
        char c = buf[i];
        buf[i] = '\0';
        if (mkdir(buf, 0755) != 0 && errno != EEXIST)
            return -1;
        buf[i] = c;
    }
    return 0;
}

/* DIR and its sub-folders, classes.txt and camera.txt (intrinsics, world_from_camera). */
static int export_layout(const duet_config_t *cfg, const char *dir)
{
    char path[1024];
    const char *sub[5] = {"images", "depth", "labels", "truth", "difficult"};
    if (mkdir_p(dir)) {
        log_error("dataset: cannot create %s: %s", dir, strerror(errno));
        return -1;
    }
    for (int k = 0; k < 5; k++) {
        snprintf(path, sizeof path, "%s/%s", dir, sub[k]);
        if (mkdir_p(path)) {
            log_error("dataset: cannot create %s: %s", path, strerror(errno));
            return -1;
        }
    }
    snprintf(path, sizeof path, "%s/classes.txt", dir);
    FILE *f = fopen(path, "w");
    if (!f) {
        log_error("dataset: cannot write %s: %s", path, strerror(errno));
        return -1;
    }
    fprintf(f, "bolt\nnut\nreference\n");
    fclose(f);
    /* The same folder in ultralytics' layout (duet-eval-vision --yolo reads it). */
    snprintf(path, sizeof path, "%s/data.yaml", dir);
    if (!(f = fopen(path, "w"))) {
        log_error("dataset: cannot write %s: %s", path, strerror(errno));
        return -1;
    }
    fprintf(f, "path: .\ntrain: images\nval: images\nnames:\n  0: bolt\n  1: nut\n  2: reference\n");
    fclose(f);
    snprintf(path, sizeof path, "%s/camera.txt", dir);
    f = fopen(path, "w");
    if (!f) {
        log_error("dataset: cannot write %s: %s", path, strerror(errno));
        return -1;
    }
    render_camera_t cam;
    render_camera_from_config(cfg, &cam);
    double m[16];
    tf_to_m44(cam.world_from_camera, m);
    fprintf(f, "%d %d %.6f %.6f %.6f %.6f %.6g\n", cfg->camera.width, cfg->camera.height, cam.fx, cam.fy, cam.cx,
            cam.cy, cam.depth_scale);
    for (int k = 0; k < 16; k++)
        fprintf(f, "%.9g%c", m[k], k % 4 == 3 ? '\n' : ' ');
    fclose(f);
    return 0;
}

/* Parts in view but left unlabelled (under 45% visible, or cut by the frame's border):
 * "difficult", as PASCAL VOC calls them. An evaluation ignores a detection on one
 * instead of counting it as a false positive. */
static void write_difficult(const char *path, const dataset_scene_t *s, const dataset_label_t *labels, int nl)
{
    int W = s->cam.width, H = s->cam.height;
    FILE *fd = fopen(path, "w");
    if (!fd)
        return;
    fprintf(fd, "# cls u v radius_px (parts in view without a label)\n");
    for (int j = 0; j < s->nobj; j++) {
        int labelled = 0;
        for (int k = 0; k < nl && !labelled; k++)
            labelled = labels[k].obj == j;
        double u, v, z;
        const dataset_object_t *o = &s->obj[j];
        if (labelled || !render_project(&s->cam, o->center, &u, &v, &z) || z <= 0)
            continue;
        double r = s->cam.fx * fmax(o->half_extent[0], fmax(o->half_extent[1], o->half_extent[2])) / z;
        if (u > -r && v > -r && u < W + r && v < H + r)
            fprintf(fd, "%d %.2f %.2f %.2f\n", o->cls, u, v, r);
    }
    fclose(fd);
}

/* Scene i's labels (YOLO OBB, normalised corners), truth and difficult parts. */
static int write_labels(const char *dir, int i, const dataset_scene_t *s, const dataset_label_t *labels, int nl)
{
    int W = s->cam.width, H = s->cam.height;
    char path[1024];
    snprintf(path, sizeof path, "%s/labels/%06d.txt", dir, i);
    FILE *fl = fopen(path, "w");
    snprintf(path, sizeof path, "%s/truth/%06d.txt", dir, i);
    FILE *ft = fopen(path, "w");
    if (!fl || !ft) {
        if (fl) fclose(fl);
        if (ft) fclose(ft);
        log_error("dataset: cannot write labels of scene %d in %s", i, dir);
        return -1;
    }
    fprintf(ft, "# cls metric u v x y z yaw size visible\n");
    for (int k = 0; k < nl; k++) {
        const dataset_label_t *L = &labels[k];
        const dataset_object_t *o = &s->obj[L->obj];
        fprintf(fl, "%d", L->cls);
        for (int c = 0; c < 4; c++) {
            double u = L->corners[c][0] / W, v = L->corners[c][1] / H;
            u = u < 0 ? 0 : u > 1 ? 1 : u;
            v = v < 0 ? 0 : v > 1 ? 1 : v;
            fprintf(fl, " %.6f %.6f", u, v);
        }
        fprintf(fl, "\n");
        fprintf(ft, "%d %d %.3f %.3f %.6f %.6f %.6f %.6f %.6f %.3f\n", L->cls, o->metric, L->u, L->v,
                o->center.x, o->center.y, o->center.z, o->yaw, o->size, L->visible);
    }
    snprintf(path, sizeof path, "%s/difficult/%06d.txt", dir, i);
    write_difficult(path, s, labels, nl);
    int e1 = fclose(fl), e2 = fclose(ft);
    if (e1 || e2) {
        log_error("dataset: cannot write labels of scene %d in %s", i, dir);
        return -1;
    }
    return 0;
}

/* The frame buffers of one scene. */
typedef struct {
    dataset_scene_t *s;
    uint8_t *rgb;
    uint16_t *depth, *id, *id_free;
    float *zbuf;
    int realistic;             /* dataset_scene_realistic scenes */
    uint8_t *jpg;              /* the JPEG of a realistic frame (grown by the codec) */
    size_t jpg_cap;
} export_bufs_t;

/* A realistic frame through JPEG at its look's quality (in place). 0 or -1. */
static int through_jpeg(export_bufs_t *b, int w, int h)
{
    size_t len = 0;
    int q = b->s->look.jpeg_quality;
    if (q <= 0)
        return 0;
    if (codec_jpeg_encode(b->rgb, w, h, q, &b->jpg, &b->jpg_cap, &len) ||
        codec_jpeg_decode(b->jpg, len, w, h, b->rgb))
        return -1;
    return 0;
}

/* Scene i (seed sd): rendered, labelled, written. */
static int export_scene(const duet_config_t *cfg, const char *dir, int i, uint64_t sd, export_bufs_t *b)
{
    int W = cfg->camera.width, H = cfg->camera.height;
    char path[1024];
    (b->realistic ? dataset_scene_realistic : dataset_scene_random)(cfg, sd, b->s);
    if (dataset_render(b->s, b->rgb, b->depth, b->id, b->id_free, b->zbuf) || through_jpeg(b, W, H)) {
        log_error("dataset: render failed for scene %d", i);
        return -1;
    }
    dataset_label_t labels[DATASET_MAX_OBJECTS];
    int nl = dataset_labels(b->s, b->id, b->id_free, labels, DATASET_MAX_OBJECTS);
    snprintf(path, sizeof path, "%s/images/%06d.png", dir, i);
    if (dataset_write_png_rgb(path, b->rgb, W, H)) {
        log_error("dataset: cannot write %s", path);
        return -1;
    }
    snprintf(path, sizeof path, "%s/depth/%06d.png", dir, i);
    if (dataset_write_png_gray16(path, b->depth, W, H)) {
        log_error("dataset: cannot write %s", path);
        return -1;
    }
    return write_labels(dir, i, b->s, labels, nl);
}

int dataset_export(const duet_config_t *cfg, int n, const char *dir, uint64_t seed)
{
    return dataset_export_ex(cfg, n, dir, seed, 0);
}

int dataset_export_ex(const duet_config_t *cfg, int n, const char *dir, uint64_t seed, int realistic)
{
    if (!cfg || !dir || n < 0) {
        log_error("dataset: bad arguments");
        return -1;
    }
    size_t npx = (size_t)cfg->camera.width * (size_t)cfg->camera.height;
    export_bufs_t b;
    memset(&b, 0, sizeof b);
    b.realistic = realistic;
    b.s = malloc(sizeof *b.s);
    b.rgb = malloc(npx * 3);
    b.depth = malloc(npx * 2);
    b.id = malloc(npx * 2);
    b.id_free = malloc(npx * 2);
    b.zbuf = malloc(npx * sizeof(float));
    int rc = -1;
    if (!b.s || !b.rgb || !b.depth || !b.id || !b.id_free || !b.zbuf)
        log_error("dataset: out of memory");
    else if (export_layout(cfg, dir) == 0) {
        rc = 0;
        for (int i = 0; i < n && rc == 0; i++)
            rc = export_scene(cfg, dir, i, seed + (uint64_t)i, &b);
    }
    free(b.s);
    free(b.rgb);
    free(b.depth);
    free(b.id);
    free(b.id_free);
    free(b.zbuf);
    free(b.jpg);
    return rc;
}
