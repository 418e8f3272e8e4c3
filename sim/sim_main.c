/* duet-sim: the simulated cell. Serves each arm over Kortex on its own loopback port
 * (config arms.left/right), renders the overhead RGB-D camera on CAMERA and the
 * ground truth on SIM_TRUTH, all on sim time.
 *
 * Usage: duet-sim [--config PATH] [--scenario FILE | --random SEED [--objects N]]
 *                 [--headless] [--no-camera] [--speed 1|N|max] [--time-limit S]
 *                 [--credentials FILE] [--export-dataset N DIR]
 * Stops when every part is in its right bin or at the time limit; prints one summary
 * line "duet-sim: result=... sorted=.. remaining=.. contacts=.. ..." on stdout and
 * exits 0 when everything was sorted, 1 otherwise, 2 on a start-up error.
 * Time: sim time advances at --speed x wall time (max: as fast as it computes). The
 * CAMERA utime is the sim clock: start wall time + sim time (equal to the wall clock
 * at --speed 1).
 */
#include <errno.h>
#include <math.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "common/bus.h"
#include "common/clock.h"
#include "common/config.h"
#include "common/log.h"
#include "common/proc.h"
#include "render/dataset.h"
#include "kortex/kortex_client.h"
#include "scenario.h"
#include "sim_kortex.h"
#include "simloop.h"
#include "duet_image_t.h"
#include "duet_sim_truth_t.h"

static void usage(void)
{
    fprintf(stderr,
            "usage: duet-sim [--config PATH] [--scenario FILE | --random SEED [--objects N]]\n"
            "                [--headless] [--no-camera] [--speed 1|N|max] [--time-limit S]\n"
            "                [--credentials FILE] [--checkpoint FILE] [--export-dataset N DIR]\n");
}

/* CAMERA sink, on the camera's encoder thread (lcm_publish is thread-safe). */
typedef struct {
    lcm_t *lcm;
    log_limit_t lim;
    int64_t failed;
} cam_sink_t;

static void publish_frame(void *user, const duet_image_t *img)
{
    cam_sink_t *k = user;
    if (duet_image_t_publish(k->lcm, BUS_CH_CAMERA, img) != 0) {
        k->failed++;
        if (log_every(&k->lim, 5000000))
            log_warn("CAMERA publish failed (%lld so far)", (long long)k->failed);
    }
}

static int parse_double(const char *s, double lo, double hi, double *out)
{
    char *end = NULL;
    errno = 0;
    double v = strtod(s, &end);
    if (errno || !end || *end || !isfinite(v) || v < lo || v > hi)
        return -1;
    *out = v;
    return 0;
}

static void publish_truth(lcm_t *lcm, simloop_t *sim, const sim_kortex_t kx[WORLD_NARMS])
{
    duet_sim_truth_t tr;
    int64_t last[WORLD_NARMS] = { kx[0].last_twist_sim_us, kx[1].last_twist_sim_us };
    simloop_truth(sim, clock_wall_us(), last, &tr);
    for (int a = 0; a < WORLD_NARMS; a++) {
        tr.last_motion_sim_us[a] = kx[a].last_motion_sim_us;
        tr.halt_sim_us[a] = kx[a].halt_sim_us;
        tr.max_cmd_gap_us[a] = kx[a].max_gap_us;
    }
    duet_sim_truth_t_publish(lcm, BUS_CH_SIM_TRUTH, &tr);
}

int main(int argc, char **argv)
{
    const char *config_path = NULL, *scenario_path = NULL, *cred_path = NULL, *export_dir = NULL;
    const char *checkpoint = NULL;
    double speed = -1, time_limit = -1;
    long long seed = -1;
    int objects = -1, camera = 1, export_n = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        double v;
        if (!strcmp(a, "--config") && i + 1 < argc) {
            config_path = argv[++i];
        } else if (!strcmp(a, "--scenario") && i + 1 < argc) {
            scenario_path = argv[++i];
        } else if (!strcmp(a, "--random") && i + 1 < argc && !parse_double(argv[i + 1], 0, 9e15, &v)) {
            seed = (long long)v;
            i++;
        } else if (!strcmp(a, "--objects") && i + 1 < argc && !parse_double(argv[i + 1], 0, WORLD_MAX_OBJECTS, &v)) {
            objects = (int)v;
            i++;
        } else if (!strcmp(a, "--headless")) {
            /* duet-sim never opens a window; accepted for the launcher's sake. */
        } else if (!strcmp(a, "--no-camera")) {
            camera = 0;
        } else if (!strcmp(a, "--speed") && i + 1 < argc) {
            i++;
            if (!strcmp(argv[i], "max"))
                speed = 0;
            else if (parse_double(argv[i], 0.01, 1000, &speed)) {
                usage();
                return 2;
            }
        } else if (!strcmp(a, "--time-limit") && i + 1 < argc && !parse_double(argv[i + 1], 0, 1e7, &v)) {
            time_limit = v;
            i++;
        } else if (!strcmp(a, "--checkpoint") && i + 1 < argc) {
            checkpoint = argv[++i];
        } else if (!strcmp(a, "--credentials") && i + 1 < argc) {
            cred_path = argv[++i];
        } else if (!strcmp(a, "--export-dataset") && i + 2 < argc && !parse_double(argv[i + 1], 1, 1e7, &v)) {
            export_n = (int)v;
            export_dir = argv[i + 2];
            i += 2;
        } else {
            usage();
            return 2;
        }
    }

    duet_config_t cfg;
    config_load_or_exit(config_path ? config_path : config_default_path(), &cfg);
    log_init("duet-sim", (log_level_t)cfg.log.level);

    if (export_dir) {
        uint64_t s = seed >= 0 ? (uint64_t)seed : 1;
        int rc = dataset_export(&cfg, export_n, export_dir, s);
        if (rc == 0)
            log_info("dataset: %d scenes written to %s", export_n, export_dir);
        return rc == 0 ? 0 : 1;
    }

    if (speed < 0)
        speed = cfg.sim.speed;
    if (time_limit < 0)
        time_limit = cfg.sim.time_limit;

    /* The scene. */
    static scenario_t sc;
    char err[512];
    /* --checkpoint FILE: a restarted simulator (the launcher restarts a crashed one)
     * resumes from the last checkpoint instead of starting the scenario afresh. */
    if (checkpoint && access(checkpoint, R_OK) == 0) {
        if (scenario_load(checkpoint, &sc, err, sizeof err) != 0 || !sc.resume) {
            log_error("checkpoint %s is unusable (%s); remove it to start the scenario afresh", checkpoint,
                      sc.resume ? err : "no resume block");
            return 2;
        }
        log_info("resuming from %s at t = %.2f s (%d parts, %d contacts so far)", checkpoint, sc.t0, sc.n,
                 sc.contacts0);
    } else if (scenario_path || (seed < 0 && cfg.sim.scenario[0])) {
        const char *p = scenario_path ? scenario_path : cfg.sim.scenario;
        if (scenario_load(p, &sc, err, sizeof err) != 0) {
            log_error("%s", err);
            return 2;
        }
    } else {
        scenario_region_t r;
        scenario_region_default(&r);
        int n = objects >= 0 ? objects : cfg.sim.random_objects;
        if (scenario_random(seed >= 0 ? (uint64_t)seed : 1, n, &r, &sc) != 0) {
            log_error("cannot place %d random parts without overlap (try fewer --objects)", n);
            return 2;
        }
    }

    /* Credentials the simulated arms accept. */
    char user[KORTEX_NAME_LEN], pass[KORTEX_NAME_LEN];
    const char *cp = cred_path ? cred_path : cfg.kortex.credentials_file;
    if (kortex_credentials_load(cp, user, sizeof user, pass, sizeof pass, err, sizeof err) != 0) {
        log_error("credentials for the simulated arms (arms.credentials_file or --credentials): %s", err);
        return 2;
    }

    static simloop_t sim;
    if (simloop_init(&sim, &cfg, &sc, camera, err, sizeof err) != 0) {
        log_error("%s", err);
        return 2;
    }
    static sim_kortex_t kx[WORLD_NARMS];
    for (int a = 0; a < WORLD_NARMS; a++) {
        if (sim_kortex_start(&kx[a], cfg.arm[a].host, cfg.arm[a].port, user, pass, &sim.fw[a], sim.world, a, err,
                             sizeof err) != 0) {
            log_error("%s arm: %s", bus_arm_name(a), err);
            for (int b = 0; b < a; b++)
                sim_kortex_stop(&kx[b]);
            simloop_free(&sim);
            return 2;
        }
    }
    lcm_t *lcm = bus_open(cfg.lcm.url);
    if (!lcm) {
        for (int a = 0; a < WORLD_NARMS; a++)
            sim_kortex_stop(&kx[a]);
        simloop_free(&sim);
        return 2;
    }
    static cam_sink_t sink;
    sink.lcm = lcm;
    if (sim.cam && sim_camera_start_worker(sim.cam, publish_frame, &sink) != 0) {
        log_error("cannot start the camera encoder thread");
        return 2;
    }
    bus_heartbeat_t hb;
    bus_heartbeat_init(&hb, lcm, "duet-sim");
    proc_install_signals();
    log_info("scenario %s: %d parts; kortex on %s:%d and %s:%d; speed %s%.3g; time limit %.0f s; camera %s",
             sc.name, sc.n, cfg.arm[0].host, cfg.arm[0].port, cfg.arm[1].host, cfg.arm[1].port,
             speed > 0 ? "x" : "max ", speed, time_limit, sim.cam ? "on" : "off");
    bus_heartbeat_set(&hb, DUET_HEARTBEAT_T_OK, "%d parts, speed %g", sc.n, speed);
    proc_ready("duet-sim");

    const double hz = cfg.sim.physics_hz;
    const double truth_period = 1.0 / cfg.sim.truth_hz;
    double next_truth = 0;
    const int64_t start_us = clock_mono_us(), epoch0 = clock_wall_us();
    int64_t wall0 = start_us; /* pacing origin: moves forward when the sim falls behind */
    int64_t steps = 0, frames = 0, lag_logged = 0;
    const char *result = "stopped";
    int all_sorted = 0;
    log_limit_t srv_lim = { 0, 0 }, ckpt_lim = { 0, 0 };
    double next_checkpoint = 0;

    while (!proc_should_stop()) {
        int64_t now = clock_mono_us();
        int64_t due;
        if (speed > 0) {
            due = (int64_t)((double)(now - wall0) * 1e-6 * speed * hz) - steps;
            if (due > 200) {
                /* Cannot keep up (or the process was stalled): drop the backlog rather
                 * than burst through it, and report it once. Sim time then runs
                 * slower than speed x wall time; the summary's rtf shows by how much. */
                if (!lag_logged) {
                    log_warn("cannot keep up with speed x%g (sim time falls behind)", speed);
                    lag_logged = 1;
                }
                wall0 += (int64_t)((double)(due - 200) / (speed * hz) * 1e6);
                due = 200;
            }
        } else {
            due = 20;
        }
        for (int64_t i = 0; i < due; i++) {
            int began = simloop_step(&sim);
            steps++;
            double t = simloop_time(&sim);
            if (began)
                log_warn("collision between the arms at t = %.3f s: both arms faulted (%d so far)", t,
                         world_arm_contacts(sim.world));
            if (simloop_camera_due(&sim) &&
                sim_camera_submit(sim.cam, epoch0 + (int64_t)llround(t * 1e6), sim.camera_seq) == 0)
                frames++;
            if (t + 1e-9 >= next_truth) {
                next_truth += truth_period;
                publish_truth(lcm, &sim, kx);
            }
            /* Within a run of steps (as fast as possible, or catching up after a
             * stall) the arms still take commands every 5 ms of sim time: a Stop must
             * not wait for the end of the run. */
            if ((i % 5) == 4)
                for (int a = 0; a < WORLD_NARMS; a++)
                    sim_kortex_poll(&kx[a], 0, t);
        }
        double t = simloop_time(&sim);
        if (checkpoint && t >= next_checkpoint) {
            next_checkpoint = t + 0.5;
            if (simloop_checkpoint(&sim, checkpoint) != 0 && log_every(&ckpt_lim, 10000000))
                log_warn("cannot write the checkpoint %s: %s", checkpoint, strerror(errno));
        }
        if (simloop_all_sorted(&sim)) {
            result = "all_sorted";
            all_sorted = 1;
            break;
        }
        if (time_limit > 0 && t >= time_limit) {
            result = "time_limit";
            break;
        }
        /* Serve the endpoints; at a finite speed, wait for the next step on them. */
        int wait_ms = 0;
        if (speed > 0) {
            int64_t next_us = wall0 + (int64_t)((double)(steps + 1) / (speed * hz) * 1e6);
            int64_t left = next_us - clock_mono_us();
            wait_ms = left >= 1000 ? (int)(left / 1000) : 0;
            if (wait_ms > 10)
                wait_ms = 10;
        }
        struct pollfd fds[2 * (KORTEX_SERVER_MAX_CONN + 1)];
        int nf = 0;
        for (int a = 0; a < WORLD_NARMS; a++)
            nf += kortex_server_pollfds(kx[a].srv, fds + nf, (int)(sizeof fds / sizeof fds[0]) - nf);
        if (wait_ms > 0)
            poll(fds, (nfds_t)nf, wait_ms);
        for (int a = 0; a < WORLD_NARMS; a++)
            if (sim_kortex_poll(&kx[a], 0, t) < 0 && log_every(&srv_lim, 5000000))
                log_error("%s arm: kortex listening socket failed", bus_arm_name(a));
        if (speed > 0 && wait_ms == 0) {
            int64_t next_us = wall0 + (int64_t)((double)(steps + 1) / (speed * hz) * 1e6);
            if (next_us > clock_mono_us())
                clock_sleep_until_us(next_us);
        }
        bus_heartbeat_poll(&hb);
        proc_watchdog();
    }

    sim_camera_flush(sim.cam);
    publish_truth(lcm, &sim, kx); /* the final state, so listeners see how the run ended */
    double t = simloop_time(&sim);
    double wall = (double)(clock_mono_us() - start_us) * 1e-6;
    int sorted, remaining;
    world_sort_counts(sim.world, &sorted, &remaining);
    bus_heartbeat_set(&hb, DUET_HEARTBEAT_T_STOPPING, "%s", result);
    proc_stopping();
    printf("duet-sim: result=%s sorted=%d remaining=%d contacts=%d sim_time_s=%.2f wall_s=%.2f rtf=%.2f frames=%lld\n",
           result, sorted, remaining, simloop_contacts(&sim), t, wall, wall > 0 ? t / wall : 0.0,
           (long long)frames);
    fflush(stdout);
    for (int a = 0; a < WORLD_NARMS; a++)
        sim_kortex_stop(&kx[a]);
    lcm_destroy(lcm);
    simloop_free(&sim);
    return all_sorted ? 0 : 1;
}
