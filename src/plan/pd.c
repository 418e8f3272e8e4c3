/* pd: see pd.h. */
#include "plan/pd.h"

#include <assert.h>
#include <stddef.h>
#include <math.h>

void pd_from_config(const duet_config_t *cfg, pd_params_t *p)
{
    p->kp = cfg->control.kp_rot;
    p->kd = cfg->control.kd_rot;
    p->d_lpf = 0.3;   /* not a config key: weight of the newest derivative sample */
    p->w_max = cfg->limits.angular;
}

void pd_reset(pd_state_t *s)
{
    s->init = 0;
    s->e_prev = s->de = v3(0.0, 0.0, 0.0);
}

static int m3_finite(m3_t R)
{
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            if (!isfinite(R.m[r][c]))
                return 0;
    return 1;
}

v3_t pd_omega(const pd_params_t *p, pd_state_t *s, m3_t R_d, m3_t R_c, double dt, v3_t *err)
{
    assert(p != NULL && s != NULL);
    v3_t zero = v3(0.0, 0.0, 0.0);
    if (err)
        *err = zero;
    if (!m3_finite(R_d) || !m3_finite(R_c))
        return zero;
    v3_t e = m3_to_rotvec(m3_mul(R_d, m3_transpose(R_c)));
    if (!v3_isfinite(e))
        return zero;
    if (err)
        *err = e;
    if (s->init && dt > 0.0) {
        v3_t de = v3_scale(v3_sub(e, s->e_prev), 1.0 / dt);
        /* Near theta = pi the rotation vector may flip sign between ticks; such a jump
         * is not a rate, so it is not fed to the derivative. */
        if (v3_isfinite(de) && v3_norm(v3_sub(e, s->e_prev)) < 1.0)
            s->de = v3_add(v3_scale(de, p->d_lpf), v3_scale(s->de, 1.0 - p->d_lpf));
    }
    s->init = 1;
    s->e_prev = e;
    v3_t w = v3_add(v3_scale(e, p->kp), v3_scale(s->de, p->kd));
    return v3_clamp_norm(w, p->w_max);
}

m3_t pd_tool_down(double yaw) { return m3_from_euler(v3(0.0, -M3D_PI, yaw)); }

double pd_tool_yaw(m3_t R)
{
    /* Tool down: the tool x axis is Rz(yaw) Ry(-pi) e_x = (-cos yaw, -sin yaw, 0). */
    double x = -R.m[0][0], y = -R.m[1][0];
    if (!(x * x + y * y > 1e-18))
        return 0.0;
    return ang_wrap(atan2(y, x));
}

/* In the published set-up the camera frame is the right base with y flipped
 * (T_rc = Rx(180)), so an image angle theta (clockwise in the image) is the direction
 * phi = -theta in that base, and 270 - theta = phi - 90 deg (mod 180 for a bolt): an
 * offset of 90 deg between the box angle and the tool yaw. Which box side theta refers
 * to and which tool axis the fingers close along decide the sign of the whole rule, so
 * duet takes the offset from config instead. */
double pd_eq20_yaw_deg(double theta_deg) { return 270.0 - theta_deg; }

double pd_grasp_yaw_clear(double obj_yaw, double period, double offset, double yaw_cur,
                          double q6_cur, double q6_lo, double q6_hi, double margin,
                          double q6_per_yaw, const double nb[][2], int n_nb,
                          double half_gap, double close_offset, double clear_enough)
{
    assert(period > 0.0); /* pd.h: period (rad) > 0 */
    assert(n_nb >= 0 && (n_nb == 0 || nb != NULL));
    double nearest = pd_grasp_yaw(obj_yaw, period, offset, yaw_cur, q6_cur, q6_lo, q6_hi,
                                  margin, q6_per_yaw);
    if (!nb || n_nb <= 0 || !isfinite(nearest) || !isfinite(half_gap))
        return nearest;
    if (!(period > 0.0) || !isfinite(period))
        period = PD_PERIOD_NONE;
    double lo = q6_lo + margin, hi = q6_hi - margin;
    double best = nearest, best_clear = -1.0, best_dist = INFINITY;
    int n = (int)ceil(2.0 * M3D_PI / period) + 1;
    for (int k = -n; k <= n; k++) {
        double y = nearest + k * period;
        double q6 = isfinite(q6_cur) ? q6_cur + q6_per_yaw * (y - yaw_cur) : 0.0;
        if (q6 < lo || q6 > hi)
            continue;
        double c = cos(y + close_offset) * half_gap, s = sin(y + close_offset) * half_gap;
        double clear = clear_enough;
        for (int j = 0; j < n_nb; j++)
            for (int f = -1; f <= 1; f += 2) {
                double d = hypot(nb[j][0] - f * c, nb[j][1] - f * s);
                if (isfinite(d) && d < clear)
                    clear = d;
            }
        double dist = fabs(y - yaw_cur);
        if (clear > best_clear + 1e-9 || (fabs(clear - best_clear) <= 1e-9 && dist < best_dist)) {
            best = y;
            best_clear = clear;
            best_dist = dist;
        }
    }
    return best;
}

double pd_grasp_yaw(double obj_yaw, double period, double offset, double yaw_cur,
                    double q6_cur, double q6_lo, double q6_hi, double margin,
                    double q6_per_yaw)
{
    assert(period > 0.0); /* pd.h: period (rad) > 0 */
    if (!isfinite(obj_yaw) || !isfinite(offset))
        return isfinite(yaw_cur) ? yaw_cur : 0.0;
    if (!(period > 0.0) || !isfinite(period))
        period = PD_PERIOD_NONE;
    if (!isfinite(yaw_cur))
        yaw_cur = 0.0;
    double base = ang_nearest_equivalent(obj_yaw + offset, period, yaw_cur);
    double best = base, best_viol = INFINITY, best_dist = INFINITY;
    double lo = q6_lo + margin, hi = q6_hi - margin;
    /* Candidates within one turn either side: at most 2 * 2pi / period + 1 (13 for a
     * nut), a bounded loop. */
    int n = (int)ceil(2.0 * M3D_PI / period) + 1;
    for (int k = -n; k <= n; k++) {
        double y = base + k * period;
        double q6 = isfinite(q6_cur) ? q6_cur + q6_per_yaw * (y - yaw_cur) : 0.0;
        double viol = q6 < lo ? lo - q6 : (q6 > hi ? q6 - hi : 0.0);
        double dist = fabs(y - yaw_cur);
        if (viol < best_viol - 1e-12 || (fabs(viol - best_viol) <= 1e-12 && dist < best_dist)) {
            best = y;
            best_viol = viol;
            best_dist = dist;
        }
    }
    return best;
}
