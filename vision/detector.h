/* detector: YOLOv8-OBB nut/bolt detector on OpenCV 4.6 DNN, with 3-D poses.
 * The C interface of a C++17 implementation (vision/detector.cpp).
 *
 * Pipeline per frame: crop (params.roi) -> letterbox into the network input ->
 * forward -> decode the OBB head -> per-class score thresholds (and the same again
 * for each optional coarser pass, params.coarse[]: the crop at a smaller scale, for
 * parts larger than the cell's, as in photographs taken closer) -> rotated NMS per
 * class (cv::dnn::NMSBoxes on RotatedRect) -> for each box: robust depth, centre,
 * size, yaw (vgeom.h, paper.md section 2), into the left-arm base frame.
 *
 * Network output (ultralytics OBB export, `output0`): [1, 4 + nc + 1, N] floats:
 * cx, cy, w, h in network-input pixels, nc class scores (sigmoid applied), then the
 * angle in radians in [-pi/4, 3pi/4), clockwise on screen, w being the side rotated
 * by the angle. nc is taken from the model (3 here: bolt, nut, reference).
 *
 * Conventions of the results: pixels in the source frame, continuous coordinates
 * (vgeom.h). xyz_* is the object's centre: the deprojected box centre at the robust
 * depth of its top surface plus vgeom_center_offset(). yaw is the object's axis in
 * the left base frame modulo its symmetry: a bolt's long axis (mod pi, in
 * (-pi/2, pi/2]), a nut flat's normal (mod pi/3, in (-pi/6, pi/6]). size: nut across
 * flats, bolt shank diameter (vgeom_size_px), m.
 *
 * Thread safety: one detector_t per thread. Ownership: detector_create() returns an
 * object freed by detector_destroy(); every buffer passed in stays the caller's.
 */
#ifndef DUET_DETECTOR_H
#define DUET_DETECTOR_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#include "common/config.h"
#include "core/math3d.h"

#define DETECTOR_MAX_CLASSES 8
#define DETECTOR_MAX_COARSE 2  /* coarser passes after the main one (detector.model2, model3) */

/* A coarser pass: the same network exported at a smaller static input, so the crop is
 * seen at a smaller scale; its boxes join the main pass's before the one NMS. */
typedef struct {
    char   model[CONFIG_STR];  /* ONNX path, "" none */
    int    input_w, input_h;   /* px, its static input */
    double min_px;             /* px (source frame): it keeps only boxes whose shorter side
                                  is at least this (its smaller boxes are parts an earlier,
                                  finer pass sees at the size it learned) */
} detector_coarse_t;

typedef struct {
    char   model[CONFIG_STR];  /* ONNX path */
    int    input_w, input_h;   /* px, network input (static) */
    detector_coarse_t coarse[DETECTOR_MAX_COARSE]; /* in order of decreasing scale */
    int    roi_x, roi_y, roi_w, roi_h; /* px, crop of the source frame (w or h 0: whole) */
    float  score[DETECTOR_MAX_CLASSES]; /* per-class thresholds 0..1 */
    float  nms_iou;            /* 0..1 */
    int    max_det;            /* kept per frame, <= DETECTOR_MAX_DET */
    int    threads;            /* cv::setNumThreads */
    int    refine;             /* 1: measure yaw in the image (vgeom_nut_angle / _axis_angle) */
    double fx, fy, cx, cy;     /* px, intrinsics of the source frame */
    double depth_scale;        /* m per depth unit */
    tf_t   base_left_from_cam; /* Eq. 19: left base <- right base <- camera */
} detector_params_t;

#define DETECTOR_MAX_DET 256

typedef struct {
    int    cls;                /* 0 bolt, 1 nut, 2 reference */
    float  score;
    double cx, cy, w, h, angle;/* px (source frame), rad: the network's box */
} detector_box_t;

typedef struct {
    detector_box_t box;
    int    has_3d;             /* 1 when a valid depth was found (xyz, size meaningful) */
    float  depth_m;            /* robust depth of the top surface, m (0 without depth) */
    double xyz_cam[3];         /* m, object centre, camera frame */
    double xyz_base_left[3];   /* m, left-arm base frame */
    double angle_img;          /* rad, the axis (bolt) / flat normal (nut) in the image */
    double yaw;                /* rad, left base frame, modulo the class symmetry */
    double size;               /* m (0 without depth) */
} detector_det_t;

typedef struct {
    double pre_ms, infer_ms, post_ms;
} detector_timing_t;

typedef struct detector detector_t;

/* Parameters from config (detector.*, camera.*, cell.*). */
void detector_params_from_config(const duet_config_t *cfg, detector_params_t *p);

/* Loads the model. NULL on failure, with a one-line reason in err ("model
 * models/x.onnx: cannot read the file", "...: OpenCV cannot run it: ..."). */
detector_t *detector_create(const detector_params_t *p, char *err, int err_len);
void detector_destroy(detector_t *d);
/* Number of classes of the loaded model. */
int detector_num_classes(const detector_t *d);
/* Replaces the intrinsics (px) and depth scale (m/unit), e.g. from an image_t. */
void detector_set_intrinsics(detector_t *d, double fx, double fy, double cx, double cy,
                             double depth_scale);
/* The parameters in use. */
const detector_params_t *detector_params(const detector_t *d);

/* Runs on one frame. bgr: 8-bit BGR, w x h, row stride in bytes. depth: uint16 in
 * depth_scale units aligned to the colour frame (same size), row stride in elements,
 * or NULL (then has_3d = 0). Writes at most max results, best score first.
 * Returns the number written, or -1 (bad arguments, inference failure). */
int detector_run(detector_t *d, const uint8_t *bgr, int w, int h, int stride,
                 const uint16_t *depth, int depth_stride, detector_det_t *out, int max,
                 detector_timing_t *timing);

/* The raw head output for one frame (letterbox + forward, no decoding): writes
 * rows x n floats (row-major [rows][n]) into out when max_floats allows, sets *rows
 * and *n. Returns 0, or -1 (bad arguments, buffer too small, inference failure).
 * For checks against another runtime (test_vision_model: onnxruntime). */
int detector_forward_raw(detector_t *d, const uint8_t *bgr, int w, int h, int stride, float *out,
                         int max_floats, int *rows, int *n);

/* Pure steps (exposed for tests). ------------------------------------------- */

/* Letterbox of a roi_w x roi_h crop into in_w x in_h: scale and padding (px of the
 * input), centred as ultralytics does. */
typedef struct {
    double scale;              /* input px per source px */
    double pad_x, pad_y;       /* px of the input */
    int    new_w, new_h;       /* resized crop size, px */
    int    roi_x, roi_y;       /* crop origin in the source frame */
} detector_letterbox_t;
void detector_letterbox(int roi_x, int roi_y, int roi_w, int roi_h, int in_w, int in_h,
                        detector_letterbox_t *lb);

/* Decodes the head output (rows = 4 + nc + 1, n anchors, row-major [rows][n]) into
 * boxes in source-frame pixels: for each anchor its best class, kept when its score
 * is >= score[cls]. Returns the count (<= max). */
int detector_decode(const float *out, int rows, int n, const float *score,
                    const detector_letterbox_t *lb, detector_box_t *boxes, int max);

/* Rotated NMS per class (cv::dnn::NMSBoxes on RotatedRect), in place: keeps at most
 * max_keep boxes, best score first. Returns the count kept. */
int detector_nms(detector_box_t *boxes, int n, float iou, int max_keep);

/* The 3-D step for one box (vgeom.h), with the image measurements when p->refine
 * and gray are given (gray: 8-bit, stride bytes; may be NULL). */
void detector_box_to_3d(const detector_params_t *p, const detector_box_t *box,
                        const uint8_t *gray, int gray_stride, const uint16_t *depth,
                        int depth_stride, int w, int h, detector_det_t *out);

#ifdef __cplusplus
}
#endif

#endif
