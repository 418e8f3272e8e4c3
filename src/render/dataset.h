/* dataset: synthetic RGB-D scenes of the cell for training and evaluating the detector.
 *
 * A scene is the table (procedural wood, or a plain top), nuts and bolts (ISO M6..M12)
 * at random poses, "reference" objects (steel pins, discs and balls: things that
 * look like parts but are not nuts or bolts, labelled so the detector learns them
 * as negatives), unlabelled distractors (coloured blocks, tape rolls, bins), and
 * sometimes an arm reaching into view (capsule links and gripper fingers) that
 * occludes parts. Lighting, colours, texture and sensor noise are randomised.
 * Everything is a function of the seed (deterministic).
 *
 * Labels follow the ultralytics OBB format, one object per line, coordinates
 * normalised by the image size:  `class x1 y1 x2 y2 x3 y3 x4 y4`.
 * Label geometry (the detector relies on it, vision/detector.h):
 * - bolt (0): rectangle along the projected bolt axis, its length the projected total
 *   length, its width the head's projected width across corners;
 * - nut (1): a square, sides along the image axes, side = the projected width across
 *   corners (the circumscribed circle's diameter). A hexagon's yaw is only defined
 *   modulo 60 deg, which a rectangle cannot express; the detector measures it in the
 *   image instead. A nut on its side (realistic scenes): the rectangle bounding its
 *   projection, across corners by thickness, the long side across the nut's axis;
 * - a bolt standing on its head (realistic scenes): the square bounding its projection;
 * - reference (2): bounding rectangle along the object's main axis.
 * Both are centred on the projection of the object's 3-D centre. Parts less than
 * 45 % visible (occluded by an arm or outside the frame) are not labelled.
 *
 * Files written by dataset_export() into DIR:
 *   images/NNNNNN.png  colour, 8-bit RGB, camera.width x camera.height
 *   depth/NNNNNN.png   aligned depth, 16-bit grey, camera.depth_scale units (0 = none)
 *   labels/NNNNNN.txt  ultralytics OBB labels as above
 *   truth/NNNNNN.txt   ground truth: one line per labelled object
 *                      `cls metric u v x y z yaw size visible` with u, v the pixel
 *                      centre, x y z (m) the 3-D centre in the left base frame (world),
 *                      yaw (rad, world, about z: bolt axis head->tip, or a nut flat's
 *                      normal), size (m: nut across flats, bolt shank diameter,
 *                      reference 0), visible (0..1)
 *   camera.txt         width height fx fy cx cy depth_scale, and the 4x4 world_from_camera
 *   classes.txt        bolt, nut, reference (one a line)
 */
#ifndef DUET_DATASET_H
#define DUET_DATASET_H

#include <stdint.h>

#include "common/config.h"
#include "render/render.h"

#define DATASET_MAX_OBJECTS 48

enum { DATASET_BOLT = 0, DATASET_NUT = 1, DATASET_REFERENCE = 2 };

typedef struct {
    int    cls;          /* DATASET_* */
    int    metric;       /* M size for nuts and bolts, 0 for reference objects */
    tf_t   world_from_obj; /* render.h conventions (nut centre / bolt mid-axis) */
    v3_t   center;       /* m, world: centre of the object's bounding box */
    double yaw;          /* rad, world, about z (see truth/ above) */
    double size;         /* m, width across the gripper direction (see truth/) */
    double half_extent[3]; /* m, bounding box half sizes along the object's label axes:
                              [0] along the label's long axis, [1] across it, [2] up */
    int    prim_first, prim_count; /* its primitives in the scene's list */
    int    id;           /* render id of its primitives */
} dataset_object_t;

/* What a real camera adds after the optics (realistic scenes only; all 0: nothing). */
typedef struct {
    int    on;           /* 1: apply the fields below in dataset_render */
    double exposure;     /* gain on every channel (1: none) */
    double wb[3];        /* white-balance error, gain per channel (1: none) */
    double blur_px;      /* Gaussian blur sigma, px (0: none; focus, motion) */
    int    jpeg_quality; /* 1..100: the export stores the frame through JPEG (0: lossless) */
} dataset_look_t;

typedef struct {
    render_camera_t  cam;
    render_light_t   light;
    dataset_look_t   look;
    render_prim_t    prims[RENDER_MAX_PRIMS];
    int              nprims;
    int              first_occluder;   /* prims[first_occluder..] are arms (occluders) */
    dataset_object_t obj[DATASET_MAX_OBJECTS];
    int              nobj;
} dataset_scene_t;

/* One label as computed from a scene. */
typedef struct {
    int    cls;
    double corners[4][2];  /* px, clockwise in image coordinates */
    double u, v;           /* px, centre */
    double visible;        /* 0..1 */
    int    obj;            /* index into scene->obj */
} dataset_label_t;

/* The world region (m, left base frame xy) where parts are placed: the table area
 * seen by the camera, with a margin. */
void dataset_region(const duet_config_t *cfg, double *xmin, double *xmax, double *ymin,
                    double *ymax);

/* Builds a random scene for `seed` (deterministic). cfg gives the camera (pose and
 * intrinsics) and table height. Returns 0, or -1 for NULL arguments. */
int dataset_scene_random(const duet_config_t *cfg, uint64_t seed, dataset_scene_t *scene);

/* A scene randomised further towards real photographs (the training export's
 * `--realistic`; the default scene above is what the simulated cell looks like):
 * - camera 0.4-1.2 m above the table, tilted up to 4 deg, focal length scaled so
 *   that the image holds 380-1700 px per metre (log-uniform: an M6 nut ~4 px to an
 *   M12 bolt ~85 px), principal point moved up to 15 px;
 * - light from 30-85 deg elevation, warm to cool colour, dim to bright, shadows;
 * - finishes: bright zinc, stainless, yellow zinc, black oxide, brass, galvanised,
 *   specular 0.1-0.9; threads on shanks; socket-cap and pan-head screws (class bolt)
 *   as well as hex bolts; washers (ISO 7089, unlabelled) among the distractors;
 * - poses: 3 nuts in 10 on their sides (a flat down, truth yaw = the nut's axis, size
 *   = its thickness), 1 hex bolt in 10 standing on its head (real photographs show
 *   both: about a quarter of the nuts in the held-out photos lie on their sides);
 * - tables: wood, chipboard, MDF, brushed steel, rubber mat, painted;
 * - look: exposure 0.6-1.5, white balance +-15 %, blur up to 1.2 px, sensor noise
 *   up to 6 %, JPEG quality 50-95 in 70 % of the frames.
 * Same conventions and labels as dataset_scene_random. Returns 0 or -1. */
int dataset_scene_realistic(const duet_config_t *cfg, uint64_t seed, dataset_scene_t *scene);

/* Renders the scene. rgb (w*h*3), depth (w*h), id and id_free (w*h) and zbuf (w*h
 * floats) are caller-owned. id_free receives the id image rendered without the
 * occluders, used to measure how visible each part is. Returns 0 or -1. */
int dataset_render(const dataset_scene_t *scene, uint8_t *rgb, uint16_t *depth,
                   uint16_t *id, uint16_t *id_free, float *zbuf);

/* Labels of the rendered scene (ids from dataset_render). Returns the number of
 * labels written to out (at most max). */
int dataset_labels(const dataset_scene_t *scene, const uint16_t *id, const uint16_t *id_free,
                   dataset_label_t *out, int max);

/* Writes n scenes (seeds seed, seed+1, ...) as described above into dir (created
 * with its subfolders). Returns 0, or -1 after logging one line naming the problem
 * (cannot create or write a file, bad arguments). */
int dataset_export(const duet_config_t *cfg, int n, const char *dir, uint64_t seed);

/* The same with realistic = 1: dataset_scene_realistic scenes (camera.txt then holds
 * the configured camera, not each scene's). */
int dataset_export_ex(const duet_config_t *cfg, int n, const char *dir, uint64_t seed, int realistic);

/* PNG writers used by the export (libpng). Return 0 or -1. */
int dataset_write_png_rgb(const char *path, const uint8_t *rgb, int w, int h);
int dataset_write_png_gray16(const char *path, const uint16_t *v, int w, int h);

#endif
