// bench_segdist: duet's segment distance (double and fixed point) against FCL 0.7
// (detail::closestPtSegmentSegment, fcl::distance on zero-radius capsules) and libccd 2.1
// (ccdMPRPenetration on inflated capsules; libccd has no distance query), on the same
// 10^6 random pairs, with each one's max error against a long-double oracle; then the
// 7x7 inter-arm matrix. Ends with one `BENCH segdist ...` line.
//
// Pairs: 10^6 uniform in a 2 m cube (the arms' workspace scale), plus 2*10^5 hard pairs
// (near-parallel to 1e-16 rad, crossing, T and V junctions, collinear, zero and subnormal
// lengths) for the error columns. Timings: thread CPU time (the machine is shared), each
// pair once per sweep in blocks of 8192 read from cache (best of 3 sweeps; 1 for libccd);
// a single pass streamed from DRAM is printed as well (on the 2-core build VM that pass is
// memory-bound, ~3.3 GB/s = 29 ns per 96-byte pair, for every method alike). Repeating a
// small set instead would let the branch predictor learn it and flatter branchy code.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <vector>

extern "C" {
#include "core/armdist.h"
#include "core/kin.h"
#include "core/math3d.h"
#include "core/segdist.h"
#include <ccd/ccd.h>
}

#include <fcl/geometry/shape/capsule.h>
#include <fcl/narrowphase/detail/primitive_shape_algorithm/capsule_capsule.h>
#include <fcl/narrowphase/distance.h>

namespace {

struct Pair {
    v3_t p0, p1, q0, q1;
};

// ---- deterministic random numbers (xorshift64*)
uint64_t rng = 0x452821E638D01377ull;
uint64_t rnext()
{
    rng ^= rng >> 12;
    rng ^= rng << 25;
    rng ^= rng >> 27;
    return rng * 0x2545F4914F6CDD1Dull;
}
double urand(double lo, double hi) { return lo + (hi - lo) * ((double)(rnext() >> 11) * 0x1p-53); }
v3_t rand_box(double h) { return v3(urand(-h, h), urand(-h, h), urand(-h, h)); }
v3_t rand_unit()
{
    for (;;) {
        v3_t v = rand_box(1);
        double n = v3_norm(v);
        if (n > 0.1 && n <= 1)
            return v3_scale(v, 1 / n);
    }
}
v3_t lerp(v3_t a, v3_t b, double u) { return v3_add(a, v3_scale(v3_sub(b, a), u)); }

Pair hard_pair()
{
    Pair r;
    switch (rnext() % 6) {
    case 0: { // near-parallel, 1e-3 .. 1e-16 rad, sometimes crossing
        v3_t u = rand_unit(), w = rand_unit();
        double ang = std::pow(10.0, -urand(3, 16));
        v3_t u2 = v3_unit_or(v3_add(u, v3_scale(v3_sub(w, v3_scale(u, v3_dot(w, u))), ang)), u);
        r.p0 = rand_box(1);
        r.p1 = v3_axpy(urand(0.01, 1), u, r.p0);
        double off = (rnext() & 1) ? 0.0 : std::pow(10.0, -urand(0, 6));
        r.q0 = v3_add(r.p0, v3_add(v3_scale(u, urand(-1, 1)), v3_scale(rand_box(1), off)));
        r.q1 = v3_axpy(urand(0.01, 1), u2, r.q0);
        break;
    }
    case 1: { // crossing or just missing
        r.p0 = rand_box(1); r.p1 = rand_box(1);
        v3_t x = lerp(r.p0, r.p1, urand(-0.1, 1.1)), d = rand_unit();
        r.q0 = v3_axpy(-urand(-0.1, 1), d, x);
        r.q1 = v3_axpy(urand(-0.1, 1), d, x);
        break;
    }
    case 2: // T junction
        r.p0 = rand_box(1); r.p1 = rand_box(1);
        r.q0 = lerp(r.p0, r.p1, urand(0, 1)); r.q1 = rand_box(1);
        break;
    case 3: // V junction
        r.p0 = rand_box(1); r.p1 = rand_box(1); r.q1 = rand_box(1);
        r.q0 = (rnext() & 1) ? r.p0 : r.p1;
        break;
    case 4: // collinear
        r.p0 = rand_box(1); r.p1 = rand_box(1);
        r.q0 = lerp(r.p0, r.p1, urand(-1, 2)); r.q1 = lerp(r.p0, r.p1, urand(-1, 2));
        break;
    default: { // zero, subnormal and tiny lengths
        static const double len[] = { 0.0, 4.9e-324, 1e-310, 1e-300, 1e-100, 1e-20, 1e-9, 1e-3 };
        r.p0 = rand_box(1); r.q0 = rand_box(1);
        r.p1 = v3_axpy(len[rnext() % 8], rand_unit(), r.p0);
        r.q1 = (rnext() & 1) ? v3_axpy(len[rnext() % 8], rand_unit(), r.q0) : rand_box(1);
        break;
    }
    }
    return r;
}

// ---- oracle (long double): minimum over an exhaustive candidate set (four endpoint-to-
// segment distances, and the centre lines' critical point paired with its projections).
struct LV {
    long double x, y, z;
};
LV L(v3_t v) { return { v.x, v.y, v.z }; }
LV lsub(LV a, LV b) { return { a.x - b.x, a.y - b.y, a.z - b.z }; }
LV lax(LV a, long double s, LV d) { return { a.x + s * d.x, a.y + s * d.y, a.z + s * d.z }; }
long double ldot(LV a, LV b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
LV lcross(LV a, LV b) { return { a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x }; }
long double clamp01(long double x) { return x < 0 ? 0 : x > 1 ? 1 : x; }
long double pt_seg2(LV p, LV a, LV d)
{
    long double dd = ldot(d, d), u = 0;
    if (dd > 0)
        u = clamp01(ldot(lsub(p, a), d) / dd);
    LV w = lsub(lax(a, u, d), p);
    return ldot(w, w);
}
long double oracle(const Pair &q)
{
    LV P0 = L(q.p0), Q0 = L(q.q0), d1 = lsub(L(q.p1), P0), d2 = lsub(L(q.q1), Q0), r = lsub(P0, Q0);
    long double best = std::min(std::min(pt_seg2(P0, Q0, d2), pt_seg2(L(q.p1), Q0, d2)),
                                std::min(pt_seg2(Q0, P0, d1), pt_seg2(L(q.q1), P0, d1)));
    LV n = lcross(d1, d2);
    long double nn = ldot(n, n);
    if (nn > 0) {
        long double s = clamp01(ldot(lcross(d2, r), n) / nn), t = clamp01(ldot(lcross(d1, r), n) / nn);
        best = std::min(best, pt_seg2(lax(P0, s, d1), Q0, d2));
        best = std::min(best, pt_seg2(lax(Q0, t, d2), P0, d1));
    }
    return std::sqrt(best);
}

// ---- libccd: a capsule = segment + radius (support and centre functions)
struct CcdCapsule {
    v3_t a, b;
    double radius;
};
void ccd_support(const void *obj, const ccd_vec3_t *dir, ccd_vec3_t *out)
{
    const CcdCapsule *c = static_cast<const CcdCapsule *>(obj);
    double dx = dir->v[0], dy = dir->v[1], dz = dir->v[2];
    double da = c->a.x * dx + c->a.y * dy + c->a.z * dz, db = c->b.x * dx + c->b.y * dy + c->b.z * dz;
    const v3_t &e = da >= db ? c->a : c->b;
    double n = std::sqrt(dx * dx + dy * dy + dz * dz);
    double k = n > 0 ? c->radius / n : 0;
    out->v[0] = e.x + k * dx;
    out->v[1] = e.y + k * dy;
    out->v[2] = e.z + k * dz;
}
void ccd_center(const void *obj, ccd_vec3_t *out)
{
    const CcdCapsule *c = static_cast<const CcdCapsule *>(obj);
    out->v[0] = 0.5 * (c->a.x + c->b.x);
    out->v[1] = 0.5 * (c->a.y + c->b.y);
    out->v[2] = 0.5 * (c->a.z + c->b.z);
}
// Inflation radius per pair: dist <= the smallest endpoint-to-endpoint distance m, so with
// R = m / 2 + 1 cm the inflated capsules always overlap (by at least 2 cm) and
// dist = 2 R - depth. Keeping R small keeps the penetration shallow, where MPR is at its
// most accurate (this upper bound is computed inside the timed call).
double ccd_radius(const Pair &p)
{
    double m = std::min(std::min(v3_dist(p.p0, p.q0), v3_dist(p.p0, p.q1)),
                        std::min(v3_dist(p.p1, p.q0), v3_dist(p.p1, p.q1)));
    return 0.5 * m + 0.01;
}

// ---- FCL capsule pose: centre at the midpoint, local z along the segment.
fcl::Transform3d capsule_pose(v3_t a, v3_t b, double *len)
{
    Eigen::Vector3d pa(a.x, a.y, a.z), pb(b.x, b.y, b.z), d = pb - pa;
    *len = d.norm();
    fcl::Transform3d T = fcl::Transform3d::Identity();
    T.translation() = 0.5 * (pa + pb);
    if (*len > 0)
        T.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), d).toRotationMatrix();
    return T;
}

// Thread CPU time: the build machine is shared, and wall time counts the time this thread
// is descheduled. (A syscall per call: used per block of 8192 pairs, < 0.5% overhead.)
double now_s()
{
    timespec t;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

const size_t kBlock = 8192; // pairs per timed block: 768 KiB, inside L2

// Touches a block so that the timed pass reads it from cache, not DRAM.
double touch(const std::vector<Pair> &v, size_t from, size_t n)
{
    double w = 0;
    for (size_t i = from; i < from + n; i++)
        w += v[i].p0.x + v[i].p1.y + v[i].q0.z + v[i].q1.x;
    return w;
}

struct Result {
    double ns_per_pair = 0, ns_stream = 0, max_err_uniform = 0, max_err_hard = 0;
    long nonfinite = 0, negative = 0;
};

volatile double g_sink;

// Times fn over the uniform set: each pair once per sweep, block by block from cache
// (best of `reps` sweeps), plus one pass streamed from DRAM; then its error on both sets.
Result run(const char *name, const std::vector<Pair> &uni, const std::vector<Pair> &hard,
           const std::vector<double> &ou, const std::vector<double> &oh,
           const std::function<double(size_t, const Pair &)> &fn, int reps, bool stream = true)
{
    Result r;
    double best = 1e300, w = 0;
    for (int k = 0; k < reps; k++) {
        double sum = 0, total = 0;
        for (size_t from = 0; from < uni.size(); from += kBlock) {
            size_t n = std::min(kBlock, uni.size() - from);
            w += touch(uni, from, n);
            double t0 = now_s();
            for (size_t i = from; i < from + n; i++)
                sum += fn(i, uni[i]);
            total += now_s() - t0;
        }
        best = std::min(best, total);
        g_sink = sum + w;
    }
    r.ns_per_pair = best / (double)uni.size() * 1e9;
    if (stream) {
        // Evict by touching the hard set and the far end first, then one streamed pass.
        double sum = touch(hard, 0, hard.size());
        double t0 = now_s();
        for (size_t i = 0; i < uni.size(); i++)
            sum += fn(i, uni[i]);
        r.ns_stream = (now_s() - t0) / (double)uni.size() * 1e9;
        g_sink = sum;
    }
    for (int set = 0; set < 2; set++) {
        const std::vector<Pair> &v = set ? hard : uni;
        const std::vector<double> &o = set ? oh : ou;
        double m = 0;
        for (size_t i = 0; i < v.size(); i++) {
            double d = fn(set ? uni.size() + i : i, v[i]);
            if (!std::isfinite(d)) {
                r.nonfinite++;
                continue;
            }
            if (d < 0)
                r.negative++;
            m = std::max(m, std::fabs(d - o[i]));
        }
        (set ? r.max_err_hard : r.max_err_uniform) = m;
    }
    if (stream)
        std::printf("%-38s %8.1f ns/pair (streamed %6.1f)  ", name, r.ns_per_pair, r.ns_stream);
    else
        std::printf("%-38s %8.1f ns/pair                   ", name, r.ns_per_pair);
    std::printf("max err uniform %.3g m, hard %.3g m, non-finite %ld, negative %ld\n", r.max_err_uniform, r.max_err_hard,
                r.nonfinite, r.negative);
    std::fflush(stdout);
    return r;
}

} // namespace

int main()
{
    const size_t N = 1000000, NH = 200000;
    std::vector<Pair> uni(N), hard(NH);
    for (auto &p : uni)
        p = { rand_box(1), rand_box(1), rand_box(1), rand_box(1) };
    for (auto &p : hard)
        p = hard_pair();
    std::vector<double> ou(N), oh(NH);
    for (size_t i = 0; i < N; i++)
        ou[i] = (double)oracle(uni[i]);
    for (size_t i = 0; i < NH; i++)
        oh[i] = (double)oracle(hard[i]);
    std::printf("bench_segdist: %zu uniform pairs in [-1,1]^3 m, %zu hard pairs; oracle: long-double closed form with exhaustive candidates\n",
                N, NH);

    // fixed-point copies (the hard set's subnormal lengths round to 0 on the 2^-20 m grid)
    std::vector<v3fx_t> fx((N + NH) * 4);
    for (size_t i = 0; i < N + NH; i++) {
        const Pair &p = i < N ? uni[i] : hard[i - N];
        fx[4 * i] = v3fx_from_m(p.p0);
        fx[4 * i + 1] = v3fx_from_m(p.p1);
        fx[4 * i + 2] = v3fx_from_m(p.q0);
        fx[4 * i + 3] = v3fx_from_m(p.q1);
    }

    // The four fast methods, timed interleaved block by block (the machine is shared: load
    // changes hit all of them alike), each pair once per sweep, best of 3 sweeps.
    const double U = 1.0 / (1 << SEGDIST_FX_SHIFT);
    std::vector<double> bout(N + NH);
    auto f_duet = [](const Pair &p) { return segdist(p.p0, p.p1, p.q0, p.q1).dist; };
    auto f_fx = [&](size_t i) {
        const v3fx_t *f = &fx[4 * i];
        return (double)segdist_fx(f[0], f[1], f[2], f[3]).dist * U;
    };
    auto f_fcl = [](const Pair &p) {
        Eigen::Vector3d a(p.p0.x, p.p0.y, p.p0.z), b(p.p1.x, p.p1.y, p.p1.z);
        Eigen::Vector3d c(p.q0.x, p.q0.y, p.q0.z), d(p.q1.x, p.q1.y, p.q1.z), c1, c2;
        double s, t;
        return std::sqrt(fcl::detail::closestPtSegmentSegment(a, b, c, d, &s, &t, &c1, &c2));
    };
    enum { M_DUET, M_BATCH, M_FX, M_FCL, M_N };
    const char *mname[M_N] = { "duet segdist (double)", "duet segdist_batch (8-lane kernel)", "duet segdist_fx (Q20 int64)",
                               "fcl::detail::closestPtSegmentSegment" };
    double mbest_t[M_N];
    for (int m = 0; m < M_N; m++)
        mbest_t[m] = 1e300;
    for (int rep = 0; rep < 3; rep++) {
        double tot[M_N] = { 0 }, sum = 0, w = 0;
        for (size_t from = 0, blk = 0; from < N; from += kBlock, blk++) {
            const size_t n = std::min(kBlock, N - from);
            for (int k = 0; k < M_N; k++) {
                const int m = (int)((k + blk) % M_N); // rotate the order
                w += touch(uni, from, n);
                double t0 = now_s();
                switch (m) {
                case M_DUET:
                    for (size_t i = from; i < from + n; i++)
                        sum += f_duet(uni[i]);
                    break;
                case M_BATCH:
                    segdist_batch(&uni[from].p0, (int)n, &bout[from]);
                    sum += bout[from];
                    break;
                case M_FX:
                    for (size_t i = from; i < from + n; i++)
                        sum += f_fx(i);
                    break;
                default:
                    for (size_t i = from; i < from + n; i++)
                        sum += f_fcl(uni[i]);
                    break;
                }
                tot[m] += now_s() - t0;
            }
        }
        g_sink = sum + w;
        for (int m = 0; m < M_N; m++)
            mbest_t[m] = std::min(mbest_t[m], tot[m]);
    }
    // Errors against the oracle, both sets.
    segdist_batch(&uni[0].p0, (int)N, &bout[0]);
    segdist_batch(&hard[0].p0, (int)NH, &bout[N]);
    Result res[M_N];
    for (int m = 0; m < M_N; m++) {
        Result &r = res[m];
        r.ns_per_pair = mbest_t[m] / (double)N * 1e9;
        for (size_t i = 0; i < N + NH; i++) {
            const Pair &p = i < N ? uni[i] : hard[i - N];
            double d = m == M_DUET ? f_duet(p) : m == M_BATCH ? bout[i] : m == M_FX ? f_fx(i) : f_fcl(p);
            double o = i < N ? ou[i] : oh[i - N];
            if (!std::isfinite(d)) {
                r.nonfinite++;
                continue;
            }
            if (d < 0)
                r.negative++;
            double &e = i < N ? r.max_err_uniform : r.max_err_hard;
            e = std::max(e, std::fabs(d - o));
        }
        std::printf("%-38s %8.1f ns/pair%s  max err uniform %.3g m, hard %.3g m, non-finite %ld, negative %ld\n",
                    mname[m], r.ns_per_pair, m == M_BATCH ? " (distances only)" : "                 ", r.max_err_uniform,
                    r.max_err_hard, r.nonfinite, r.negative);
    }
    // One streamed pass (DRAM-bound on the build VM) for the two single-call methods.
    {
        double sum = touch(hard, 0, hard.size()), t0 = now_s();
        for (size_t i = 0; i < N; i++)
            sum += f_duet(uni[i]);
        double t1 = now_s();
        sum += touch(hard, 0, hard.size());
        double t2 = now_s();
        for (size_t i = 0; i < N; i++)
            sum += f_fcl(uni[i]);
        double t3 = now_s();
        g_sink = sum;
        std::printf("streamed from DRAM, one pass: duet segdist %.1f ns/pair, closestPtSegmentSegment %.1f ns/pair\n",
                    (t1 - t0) / (double)N * 1e9, (t3 - t2) / (double)N * 1e9);
    }
    const Result &duet = res[M_DUET], &dbatch = res[M_BATCH], &dfx = res[M_FX], &fclc = res[M_FCL];

    // fcl::distance on zero-radius capsules, poses and shapes prepared outside the timing.
    Result fcld;
    {
        const size_t B = kBlock;
        std::vector<fcl::Capsuled> caps;
        std::vector<fcl::Transform3d, Eigen::aligned_allocator<fcl::Transform3d>> tfs;
        fcl::DistanceRequestd req(true); // nearest points, as the others return them
        fcl::DistanceResultd res;
        auto prepare = [&](const std::vector<Pair> &v, size_t from, size_t n) {
            caps.clear();
            tfs.clear();
            for (size_t i = from; i < from + n; i++) {
                double l1, l2;
                tfs.push_back(capsule_pose(v[i].p0, v[i].p1, &l1));
                tfs.push_back(capsule_pose(v[i].q0, v[i].q1, &l2));
                caps.emplace_back(0.0, l1);
                caps.emplace_back(0.0, l2);
            }
        };
        auto query = [&](size_t k) {
            res.clear(); // stale results leak otherwise (platform-notes.md)
            fcl::distance(&caps[2 * k], tfs[2 * k], &caps[2 * k + 1], tfs[2 * k + 1], req, res);
            return res.min_distance;
        };
        double best = 1e300;
        for (int rep = 0; rep < 3; rep++) {
            double total = 0, sum = 0;
            for (size_t from = 0; from < N; from += B) {
                prepare(uni, from, std::min(B, N - from));
                double t0 = now_s();
                for (size_t k = 0; k < std::min(B, N - from); k++)
                    sum += query(k);
                total += now_s() - t0;
            }
            g_sink = sum;
            best = std::min(best, total);
        }
        fcld.ns_per_pair = best / (double)N * 1e9;
        for (int set = 0; set < 2; set++) {
            const std::vector<Pair> &v = set ? hard : uni;
            const std::vector<double> &o = set ? oh : ou;
            double m = 0;
            for (size_t from = 0; from < v.size(); from += B) {
                const size_t n = std::min(B, v.size() - from);
                prepare(v, from, n);
                for (size_t k = 0; k < n; k++) {
                    double d = query(k);
                    if (!std::isfinite(d)) {
                        fcld.nonfinite++;
                        continue;
                    }
                    if (d < 0)
                        fcld.negative++;
                    m = std::max(m, std::fabs(d - o[from + k]));
                }
            }
            (set ? fcld.max_err_hard : fcld.max_err_uniform) = m;
        }
        std::printf("%-38s %8.1f ns/pair (poses ready)      max err uniform %.3g m, hard %.3g m, non-finite %ld, negative %ld\n",
                    "fcl::distance (capsules r=0)", fcld.ns_per_pair, fcld.max_err_uniform, fcld.max_err_hard,
                    fcld.nonfinite, fcld.negative);
    }

    ccd_t ccd;
    CCD_INIT(&ccd);
    ccd.support1 = ccd_support;
    ccd.support2 = ccd_support;
    ccd.center1 = ccd_center;
    ccd.center2 = ccd_center;
    ccd.max_iterations = 1000;
    auto f_ccd = [&](size_t, const Pair &p) {
        const double R = ccd_radius(p);
        CcdCapsule a = { p.p0, p.p1, R }, b = { p.q0, p.q1, R };
        ccd_real_t depth = 0;
        ccd_vec3_t dir, pos;
        if (ccdMPRPenetration(&a, &b, &ccd, &depth, &dir, &pos) != 0)
            return std::nan(""); // no overlap reported: no distance
        return 2 * R - depth;
    };
    Result rccd = run("libccd ccdMPRPenetration (inflated)", uni, hard, ou, oh, f_ccd, 1, false);
    {
        // MPR is not a distance method: its error distribution, uniform set.
        std::vector<double> e;
        e.reserve(N);
        for (size_t i = 0; i < N; i++) {
            double d = f_ccd(i, uni[i]);
            e.push_back(std::isfinite(d) ? std::fabs(d - ou[i]) : 1e300);
        }
        std::sort(e.begin(), e.end());
        std::printf("%-38s error median %.3g m, p90 %.3g m, p99 %.3g m, max %.3g m\n", "  libccd MPR error distribution",
                    e[N / 2], e[N * 9 / 10], e[N * 99 / 100], e[N - 1]);
    }

    // ---- the 7x7 inter-arm matrix on the paper's cell (right base at x = 0.761 m, rz 180)
    const size_t NC = 2000, MREP = 50;
    std::vector<v3_t> chains(NC * 2 * KIN_NPTS);
    tf_t left_from_right = tf_make(m3_rotz(M3D_PI), v3(0.761, 0, 0));
    double lo[KIN_NJ], hi[KIN_NJ];
    kin_joint_limits(lo, hi);
    for (size_t c = 0; c < NC; c++) {
        double ql[KIN_NJ], qr[KIN_NJ];
        for (int j = 0; j < KIN_NJ; j++) {
            ql[j] = urand(lo[j], hi[j]);
            qr[j] = urand(lo[j], hi[j]);
        }
        kin_chain_points(ql, KIN_TOOL_GRIPPER, tf_identity(), &chains[c * 2 * KIN_NPTS]);
        kin_chain_points(qr, KIN_TOOL_GRIPPER, left_from_right, &chains[c * 2 * KIN_NPTS + KIN_NPTS]);
    }
    double mbest = 1e300, fbest = 1e300, sum = 0;
    for (int rep = 0; rep < 3; rep++) {
        double t0 = now_s();
        for (size_t k = 0; k < MREP; k++)
            for (size_t c = 0; c < NC; c++) {
                armdist_t a;
                armdist_compute(&chains[c * 2 * KIN_NPTS], &chains[c * 2 * KIN_NPTS + KIN_NPTS], 0, &a);
                sum += a.d_min + a.away_from_right.x;
            }
        mbest = std::min(mbest, now_s() - t0);
        t0 = now_s();
        for (size_t k = 0; k < MREP; k++)
            for (size_t c = 0; c < NC; c++) {
                const v3_t *Lp = &chains[c * 2 * KIN_NPTS], *Rp = Lp + KIN_NPTS;
                double m = 1e300;
                for (int i = 0; i < KIN_NSEG; i++)
                    for (int j = 0; j < KIN_NSEG; j++) {
                        Eigen::Vector3d a(Lp[i].x, Lp[i].y, Lp[i].z), b(Lp[i + 1].x, Lp[i + 1].y, Lp[i + 1].z);
                        Eigen::Vector3d cc(Rp[j].x, Rp[j].y, Rp[j].z), d(Rp[j + 1].x, Rp[j + 1].y, Rp[j + 1].z), c1, c2;
                        double s, t;
                        m = std::min(m, fcl::detail::closestPtSegmentSegment(a, b, cc, d, &s, &t, &c1, &c2));
                    }
                sum += std::sqrt(m);
            }
        fbest = std::min(fbest, now_s() - t0);
    }
    g_sink = sum;
    double matrix_ns = mbest / (double)(NC * MREP) * 1e9, fmatrix_ns = fbest / (double)(NC * MREP) * 1e9;
    std::printf("%-38s %8.1f ns per 7x7 matrix (49 pairs, minimum, closest points, direction)\n",
                "duet armdist_compute", matrix_ns);
    std::printf("%-38s %8.1f ns per 7x7 (49 x closestPtSegmentSegment + minimum only)\n", "baseline FCL matrix",
                fmatrix_ns);

    double max_err = std::max(duet.max_err_uniform, duet.max_err_hard);
    std::printf("ratios (baseline / duet segdist): closestPtSegmentSegment %.2fx (goal >= 2), fcl::distance %.2fx (goal >= 5), "
                "ccdMPRPenetration %.1fx; fixed/double %.2f; matrix %.0f ns (goal < 1000), FCL matrix / duet %.2fx\n",
                fclc.ns_per_pair / duet.ns_per_pair, fcld.ns_per_pair / duet.ns_per_pair,
                rccd.ns_per_pair / duet.ns_per_pair, dfx.ns_per_pair / duet.ns_per_pair, matrix_ns,
                fmatrix_ns / matrix_ns);
    std::printf("ratios (baseline / duet segdist_batch): closestPtSegmentSegment %.2fx, fcl::distance %.2fx\n",
                fclc.ns_per_pair / dbatch.ns_per_pair, fcld.ns_per_pair / dbatch.ns_per_pair);
    std::printf("fixed point: max |fx - oracle| %.3g m uniform, %.3g m hard (stated bound vs double on grid points: %d x 2^-20 m = %.3g m, plus input rounding)\n",
                dfx.max_err_uniform, dfx.max_err_hard, SEGDIST_FX_ERR_BOUND_U, SEGDIST_FX_ERR_BOUND_U * U);
    std::printf("BENCH segdist ns_per_pair=%.1f fixed_ns_per_pair=%.1f fcl_closest_ns_per_pair=%.1f "
                "fcl_distance_ns_per_pair=%.1f ccd_ns_per_pair=%.1f max_err_m=%.3g fixed_max_err_m=%.3g "
                "fcl_closest_max_err_m=%.3g fcl_distance_max_err_m=%.3g ccd_max_err_m=%.3g matrix7x7_ns=%.0f "
                "ratio_fcl_closest=%.2f ratio_fcl_distance=%.2f batch_ns_per_pair=%.1f batch_max_err_m=%.3g\n",
                duet.ns_per_pair, dfx.ns_per_pair, fclc.ns_per_pair, fcld.ns_per_pair, rccd.ns_per_pair, max_err,
                std::max(dfx.max_err_uniform, dfx.max_err_hard), std::max(fclc.max_err_uniform, fclc.max_err_hard),
                std::max(fcld.max_err_uniform, fcld.max_err_hard), std::max(rccd.max_err_uniform, rccd.max_err_hard),
                matrix_ns, fclc.ns_per_pair / duet.ns_per_pair, fcld.ns_per_pair / duet.ns_per_pair, dbatch.ns_per_pair,
                std::max(dbatch.max_err_uniform, dbatch.max_err_hard));
    return 0;
}
