/* vgeom: see vgeom.h. */
#include "vgeom.h"

#include <math.h>
#include <stddef.h>

#define VG_PI 3.14159265358979323846

double vgeom_symmetry(int cls)
{
    return cls == VGEOM_NUT ? VG_PI / 3.0 : VG_PI;
}

double vgeom_wrap_period(double a, double period)
{
    if (!isfinite(a) || !(period > 0.0))
        return 0.0;
    double r = fmod(a, period);          /* (-period, period) */
    if (r <= -period / 2)
        r += period;
    else if (r > period / 2)
        r -= period;
    return r;
}

/* Insertion-free median: nth_element by quickselect on a small buffer. */
static uint16_t select_kth(uint16_t *v, int n, int k)
{
    int lo = 0, hi = n - 1;
    while (lo < hi) {
        uint16_t pivot = v[(lo + hi) / 2];
        int i = lo, j = hi;
        while (i <= j) {
            while (v[i] < pivot) i++;
            while (v[j] > pivot) j--;
            if (i <= j) {
                uint16_t t = v[i]; v[i] = v[j]; v[j] = t;
                i++; j--;
            }
        }
        if (k <= j)
            hi = j;
        else if (k >= i)
            lo = i;
        else
            break;
    }
    return v[k];
}

int vgeom_depth_robust(const uint16_t *depth, int width, int height, int stride,
                       const vgeom_obb_t *box, int cls, double depth_scale, double *z_m)
{
    if (!depth || !box || !z_m || width <= 0 || height <= 0 || stride < width || !(depth_scale > 0.0))
        return -1;
    if (!isfinite(box->cx) || !isfinite(box->cy) || !(box->w > 0.0) || !(box->h > 0.0) ||
        !isfinite(box->angle) || box->w > 1e4 || box->h > 1e4)
        return -1;
    double ca = cos(box->angle), sa = sin(box->angle);
    double side = 0.5 * (box->w + box->h);
    double r_in = 0.27 * side, r_out = 0.40 * side;
    /* Pixel bounding box of the whole OBB. */
    double ex = 0.5 * (fabs(box->w * ca) + fabs(box->h * sa));
    double ey = 0.5 * (fabs(box->w * sa) + fabs(box->h * ca));
    int i0 = (int)floor(box->cx - ex), i1 = (int)ceil(box->cx + ex);
    int j0 = (int)floor(box->cy - ey), j1 = (int)ceil(box->cy + ey);
    if (i0 < 0) i0 = 0;
    if (j0 < 0) j0 = 0;
    if (i1 > width - 1) i1 = width - 1;
    if (j1 > height - 1) j1 = height - 1;
    if (i0 > i1 || j0 > j1)
        return -1;
    /* Subsample so the whole region fits the buffer. */
    long area = (long)(i1 - i0 + 1) * (long)(j1 - j0 + 1);
    int step = 1;
    while (area / ((long)step * step) > VGEOM_DEPTH_SAMPLES)
        step++;
    uint16_t buf[VGEOM_DEPTH_SAMPLES];
    int n = 0;
    for (int j = j0; j <= j1; j += step) {
        for (int i = i0; i <= i1 && n < VGEOM_DEPTH_SAMPLES; i += step) {
            double du = (i + 0.5) - box->cx, dv = (j + 0.5) - box->cy;
            int inside;
            if (cls == VGEOM_NUT) {
                double r2 = du * du + dv * dv;
                inside = r2 >= r_in * r_in && r2 <= r_out * r_out;
            } else {
                double a = du * ca + dv * sa, b = -du * sa + dv * ca;
                inside = fabs(a) <= 0.3 * box->w && fabs(b) <= 0.12 * box->h + 0.5;
            }
            if (!inside)
                continue;
            uint16_t d = depth[(size_t)j * (size_t)stride + (size_t)i];
            if (d != 0)
                buf[n++] = d;
        }
    }
    if (n < 3)
        return -1;
    uint16_t med = select_kth(buf, n, n / 2);
    *z_m = (double)med * depth_scale;
    return 0;
}

void vgeom_deproject(double u, double v, double z, double fx, double fy, double cx, double cy,
                     double xyz[3])
{
    xyz[0] = (fx > 0.0) ? (u - cx) / fx * z : 0.0;
    xyz[1] = (fy > 0.0) ? (v - cy) / fy * z : 0.0;
    xyz[2] = z;
}

double vgeom_size(double side_px, double fx, double z)
{
    return (fx > 0.0) ? side_px / fx * z : 0.0;
}

double vgeom_yaw_base(double angle_img, const tf_t *base_from_cam, double period)
{
    v3_t d_cam = v3(cos(angle_img), sin(angle_img), 0.0);
    v3_t d = base_from_cam ? tf_rotate(*base_from_cam, d_cam) : d_cam;
    if (!(fabs(d.x) + fabs(d.y) > 1e-12))
        return 0.0;
    return vgeom_wrap_period(atan2(d.y, d.x), period);
}

double vgeom_center_offset(int cls, double size_m)
{
    if (!(size_m > 0.0) || !isfinite(size_m))
        return 0.0;
    if (cls == VGEOM_NUT)
        return 0.5 * 0.53 * size_m;
    if (cls == VGEOM_BOLT)
        return 0.5 * size_m;
    return 0.0;
}

double vgeom_size_px(int cls, double w_px, double h_px)
{
    if (cls == VGEOM_NUT)
        return 0.5 * (w_px + h_px) * cos(VG_PI / 6.0);
    if (cls == VGEOM_BOLT)
        return 0.543 * (w_px < h_px ? w_px : h_px);
    return 0.0;
}

/* Scharr gradient at (i, j) (interior pixels only). */
static void scharr(const uint8_t *g, int stride, int i, int j, double *gx, double *gy)
{
    const uint8_t *r0 = g + (size_t)(j - 1) * (size_t)stride;
    const uint8_t *r1 = r0 + stride;
    const uint8_t *r2 = r1 + stride;
    *gx = 3.0 * (r0[i + 1] - r0[i - 1]) + 10.0 * (r1[i + 1] - r1[i - 1]) + 3.0 * (r2[i + 1] - r2[i - 1]);
    *gy = 3.0 * (r2[i - 1] - r0[i - 1]) + 10.0 * (r2[i] - r0[i]) + 3.0 * (r2[i + 1] - r0[i + 1]);
}

int vgeom_nut_angle(const uint8_t *gray, int width, int height, int stride, double cx, double cy,
                    double side, double *angle)
{
    if (!gray || !angle || width < 3 || height < 3 || stride < width || !(side > 2.0) || side > 2000.0 ||
        !isfinite(cx) || !isfinite(cy))
        return -1;
    double r_in = 0.3 * side, r_out = 0.56 * side + 1.0;
    int i0 = (int)floor(cx - r_out), i1 = (int)ceil(cx + r_out);
    int j0 = (int)floor(cy - r_out), j1 = (int)ceil(cy + r_out);
    if (i0 < 1) i0 = 1;
    if (j0 < 1) j0 = 1;
    if (i1 > width - 2) i1 = width - 2;
    if (j1 > height - 2) j1 = height - 2;
    if (i0 > i1 || j0 > j1)
        return -1;
    double C = 0.0, S = 0.0, M = 0.0;
    for (int j = j0; j <= j1; j++) {
        for (int i = i0; i <= i1; i++) {
            double du = (i + 0.5) - cx, dv = (j + 0.5) - cy;
            double r2 = du * du + dv * dv;
            if (r2 < r_in * r_in || r2 > r_out * r_out)
                continue;
            double gx, gy;
            scharr(gray, stride, i, j, &gx, &gy);
            double m2 = gx * gx + gy * gy;
            if (m2 <= 0.0)
                continue;
            /* cos(6 phi), sin(6 phi) from the unit gradient without atan2:
             * with c = cos phi, s = sin phi: cos 2 = c^2 - s^2, sin 2 = 2cs, then 3x. */
            double inv = 1.0 / sqrt(m2);
            double c = gx * inv, s = gy * inv;
            double c2 = c * c - s * s, s2 = 2.0 * c * s;
            double c6 = c2 * (c2 * c2 - 3.0 * s2 * s2), s6 = s2 * (3.0 * c2 * c2 - s2 * s2);
            /* Weight: gradient magnitude (strong outline edges dominate wood grain). */
            double wgt = sqrt(m2);
            C += wgt * c6;
            S += wgt * s6;
            M += wgt;
        }
    }
    if (!(M > 0.0) || hypot(C, S) < 0.05 * M)
        return -1;
    *angle = vgeom_wrap_period(atan2(S, C) / 6.0, VG_PI / 3.0);
    return 0;
}

int vgeom_axis_angle(const uint8_t *gray, int width, int height, int stride, const vgeom_obb_t *box,
                     double *angle, double *coherence)
{
    if (!gray || !box || !angle || width < 3 || height < 3 || stride < width)
        return -1;
    if (!isfinite(box->cx) || !isfinite(box->cy) || !(box->w > 1.0) || !(box->h > 1.0) ||
        !isfinite(box->angle) || box->w > 4000 || box->h > 4000)
        return -1;
    /* The long axis of the box, for the region only. */
    double ang = box->angle, L = box->w, Wd = box->h;
    if (box->h > box->w) {
        ang += VG_PI / 2;
        L = box->h;
        Wd = box->w;
    }
    double ca = cos(ang), sa = sin(ang);
    double hl = 0.5 * L + 1.0, hw = 0.5 * Wd + 1.0;
    double ex = fabs(hl * ca) + fabs(hw * sa), ey = fabs(hl * sa) + fabs(hw * ca);
    int i0 = (int)floor(box->cx - ex), i1 = (int)ceil(box->cx + ex);
    int j0 = (int)floor(box->cy - ey), j1 = (int)ceil(box->cy + ey);
    if (i0 < 1) i0 = 1;
    if (j0 < 1) j0 = 1;
    if (i1 > width - 2) i1 = width - 2;
    if (j1 > height - 2) j1 = height - 2;
    if (i0 > i1 || j0 > j1)
        return -1;
    double jxx = 0, jxy = 0, jyy = 0;
    for (int j = j0; j <= j1; j++) {
        for (int i = i0; i <= i1; i++) {
            double du = (i + 0.5) - box->cx, dv = (j + 0.5) - box->cy;
            double a = du * ca + dv * sa, b = -du * sa + dv * ca;
            if (fabs(a) > hl || fabs(b) > hw)
                continue;
            /* Leave out the ends (the head's hexagon, the tip) where edges cross. */
            if (fabs(a) > 0.35 * L)
                continue;
            double gx, gy;
            scharr(gray, stride, i, j, &gx, &gy);
            jxx += gx * gx;
            jxy += gx * gy;
            jyy += gy * gy;
        }
    }
    double tr = jxx + jyy;
    if (!(tr > 0.0))
        return -1;
    double diff = sqrt((jxx - jyy) * (jxx - jyy) + 4.0 * jxy * jxy);
    /* Dominant gradient orientation, the axis is across it. */
    double phi = 0.5 * atan2(2.0 * jxy, jxx - jyy);
    *angle = vgeom_wrap_period(phi + VG_PI / 2, VG_PI);
    if (coherence)
        *coherence = diff / tr;
    return 0;
}
