/* bench_sim: real-time factor of the simulated cell, headless, as duet-sim runs it:
 * both arms moving (each tool circles in its own half of the table, driven through
 * the firmware model's twist interface at 100 Hz), 10 parts (seeded random scene with
 * near-goal conflicts), physics at 1 kHz, the camera rendered at 30 Hz of sim time
 * and encoded (JPEG + PNG16) on the encoder thread. The frames go to a counting sink
 * instead of LCM (a benchmark must not need a multicast route); publishing a ~60 KB
 * frame is a few sendmsg calls on top.
 * Baseline, same run: the same motion without the camera ("physics only").
 * Ends with: BENCH sim rtf=... rtf_physics_only=... camera_share=... */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "common/clock.h"
#include "common/config.h"
#include "sim/simloop.h"

typedef struct {
    int64_t frames, bytes;
} sink_t;

static void count_frame(void *user, const duet_image_t *img)
{
    sink_t *s = user;
    s->frames++;
    s->bytes += img->color_size + img->depth_size;
}

/* Each tool circles (radius 6 cm, 8 s period) around a point in its own half. */
static void drive(simloop_t *s, double t)
{
    static const v3_t centre = { 0.26, 0.06, 0.16 }; /* own base: toward the camera side */
    for (int a = 0; a < WORLD_NARMS; a++) {
        double ph = 2 * M3D_PI * t / 8.0 + a * M3D_PI;
        double sgn = a == 0 ? 1.0 : -1.0;
        v3_t c = v3(centre.x, sgn * centre.y, centre.z);
        v3_t goal = v3(c.x + 0.06 * cos(ph), c.y + 0.06 * sin(ph), c.z + 0.03 * sin(2 * ph));
        v3_t ff = v3(-0.06 * sin(ph), 0.06 * cos(ph), 0.06 * cos(2 * ph));
        ff = v3_scale(ff, 2 * M3D_PI / 8.0);
        v3_t v = v3_add(ff, v3_scale(v3_sub(goal, s->fw[a].tool.t), 2.0));
        arm_fw_twist(&s->fw[a], v3_clamp_norm(v, 0.25), v3(0, 0, 0));
    }
}

static double cpu_s(clockid_t id)
{
    struct timespec ts;
    clock_gettime(id, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

typedef struct {
    double rtf, wall, step_us, render_ms;
    double main_cpu, other_cpu;  /* s of CPU: simulation thread, encoder thread */
    int collisions;
    int64_t frames;
    double dmin;
} result_t;

static int run(const duet_config_t *cfg, int camera, double sim_s, result_t *r)
{
    scenario_t sc;
    scenario_region_t reg;
    scenario_region_default(&reg);
    if (scenario_random(11, 10, &reg, &sc) != 0)
        return -1;
    simloop_t s;
    char err[256];
    if (simloop_init(&s, cfg, &sc, camera, err, sizeof err) != 0) {
        fprintf(stderr, "bench_sim: %s\n", err);
        return -1;
    }
    sink_t sink = { 0, 0 };
    if (camera && sim_camera_start_worker(s.cam, count_frame, &sink) != 0)
        return -1;
    int steps = (int)(sim_s * cfg->sim.physics_hz);
    int64_t render_us = 0, frames = 0;
    double dmin = 1e9;
    int64_t t0 = clock_mono_us();
    double c0 = cpu_s(CLOCK_THREAD_CPUTIME_ID), p0 = cpu_s(CLOCK_PROCESS_CPUTIME_ID);
    for (int i = 0; i < steps; i++) {
        if (i % 10 == 0)
            drive(&s, simloop_time(&s));
        simloop_step(&s);
        if (camera) {
            int64_t a = clock_mono_us();
            if (simloop_camera_due(&s)) {
                sim_camera_submit(s.cam, (int64_t)(simloop_time(&s) * 1e6), s.camera_seq);
                frames++;
            }
            render_us += clock_mono_us() - a;
        }
        if (i % 33 == 0) {
            double d = world_arm_distance(s.world, NULL);
            if (d < dmin)
                dmin = d;
        }
    }
    sim_camera_flush(s.cam);
    r->main_cpu = cpu_s(CLOCK_THREAD_CPUTIME_ID) - c0;
    r->other_cpu = cpu_s(CLOCK_PROCESS_CPUTIME_ID) - p0 - r->main_cpu;
    r->wall = (double)(clock_mono_us() - t0) * 1e-6;
    r->rtf = simloop_time(&s) / r->wall;
    r->step_us = r->wall * 1e6 / steps;
    r->render_ms = frames ? (double)render_us / 1e3 / (double)frames : 0;
    r->frames = camera ? sink.frames : 0;
    r->collisions = s.collisions;
    r->dmin = dmin;
    simloop_free(&s);
    return 0;
}

int main(int argc, char **argv)
{
    duet_config_t cfg;
    char err[512];
    const char *path = argc > 1 ? argv[1] : "config/sim.conf";
    if (config_load(path, &cfg, err, sizeof err) != 0) {
        fprintf(stderr, "bench_sim: %s\n", err);
        return 2;
    }
    cfg.sim.camera_hz = 30.0;
    const double sim_s = 30.0;
    result_t base, cam;
    if (run(&cfg, 0, sim_s, &base) != 0 || run(&cfg, 1, sim_s, &cam) != 0)
        return 1;
    printf("scene: 10 parts (seed 11), both arms circling, %.0f s of sim time, physics %.0f Hz\n", sim_s,
           cfg.sim.physics_hz);
    printf("baseline physics only: rtf %.2f (%.1f us per step), collisions %d, min capsule gap %.3f m\n", base.rtf,
           base.step_us, base.collisions, base.dmin);
    printf("with camera 30 Hz:     rtf %.2f (%.1f us per step), %lld frames encoded, render+handoff %.2f ms per frame\n",
           cam.rtf, cam.step_us, (long long)cam.frames, cam.render_ms);
    /* On a shared machine the wall-clock RTF depends on the load; the CPU time each
     * thread needed gives the RTF with a core per thread (two threads). */
    double busiest = cam.main_cpu > cam.other_cpu ? cam.main_cpu : cam.other_cpu;
    double rtf_cpu = busiest > 0 ? sim_s / busiest : 0;
    printf("CPU per sim second: simulation thread %.1f ms, encoder thread %.1f ms (physics only: %.1f ms)\n",
           cam.main_cpu / sim_s * 1e3, cam.other_cpu / sim_s * 1e3, base.main_cpu / sim_s * 1e3);
    printf("rtf with a free core per thread (sim s / busiest thread's CPU s): %.2f\n", rtf_cpu);
    printf("ratio rtf / baseline: %.2f; goal rtf >= 10\n", cam.rtf / base.rtf);
    printf("BENCH sim rtf=%.2f rtf_cpu=%.2f rtf_physics_only=%.2f step_us=%.1f render_ms=%.2f frames=%lld "
           "collisions=%d\n",
           cam.rtf, rtf_cpu, base.rtf, cam.step_us, cam.render_ms, (long long)cam.frames, cam.collisions);
    return 0;
}
