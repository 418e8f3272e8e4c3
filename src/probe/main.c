/* duet-probe: a small real process for bus and configuration checks.
 *
 *   duet-probe --check-config FILE   validate FILE; exit 0, or 2 with a one-line error
 *   duet-probe --echo [--config F]   republish every PROBE_<type> message as ECHO_<type>
 *                                    after decoding and re-encoding it with its type
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/bus.h"
#include "common/clock.h"
#include "common/config.h"
#include "common/log.h"
#include "common/proc.h"
#include "duet_arm_action_t.h"
#include "duet_operator_cmd_t.h"
#include "duet_arm_plan_t.h"
#include "duet_arm_state_t.h"
#include "duet_detection_list_t.h"
#include "duet_detection_t.h"
#include "duet_gripper_cmd_t.h"
#include "duet_heartbeat_t.h"
#include "duet_image_t.h"
#include "duet_planner_status_t.h"
#include "duet_sim_object_t.h"
#include "duet_sim_truth_t.h"
#include "duet_twist_cmd_t.h"

static bus_heartbeat_t g_hb;

/* One echo handler per type: decode with the type, re-encode, publish on ECHO_<type>. */
#define ECHO(T)                                                                         \
    static void echo_##T(const lcm_recv_buf_t *rb, const char *ch, const duet_##T *m,  \
                         void *user)                                                    \
    {                                                                                   \
        (void)rb;                                                                       \
        lcm_t *lcm = user;                                                              \
        char out[64];                                                                   \
        snprintf(out, sizeof out, "ECHO_%s", ch + 6);                                   \
        duet_##T##_publish(lcm, out, m);                                                \
        g_hb.rx_messages++;                                                             \
    }
ECHO(heartbeat_t)
ECHO(arm_state_t)
ECHO(twist_cmd_t)
ECHO(gripper_cmd_t)
ECHO(arm_action_t)
ECHO(operator_cmd_t)
ECHO(image_t)
ECHO(detection_t)
ECHO(detection_list_t)
ECHO(arm_plan_t)
ECHO(planner_status_t)
ECHO(sim_object_t)
ECHO(sim_truth_t)

#define SUB(T) duet_##T##_subscribe(lcm, "PROBE_" #T, echo_##T, lcm)

static int usage(void)
{
    fprintf(stderr, "usage: duet-probe --check-config FILE | --echo [--config FILE]\n");
    return 2;
}

int main(int argc, char **argv)
{
    log_init("duet-probe", LOG_INFO);
    const char *cfg_path = NULL;
    int echo = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--check-config") == 0 && i + 1 < argc) {
            duet_config_t cfg;
            config_load_or_exit(argv[++i], &cfg);
            printf("%s: ok\n", argv[i]);
            return 0;
        } else if (strcmp(argv[i], "--config") == 0 && i + 1 < argc) {
            cfg_path = argv[++i];
        } else if (strcmp(argv[i], "--echo") == 0) {
            echo = 1;
        } else {
            return usage();
        }
    }
    if (!echo)
        return usage();
    static duet_config_t cfg;
    config_load_or_exit(cfg_path ? cfg_path : config_default_path(), &cfg);
    proc_install_signals();
    lcm_t *lcm = bus_open(cfg.lcm.url);
    if (!lcm)
        return 1;
    bus_heartbeat_init(&g_hb, lcm, "duet-probe");
    SUB(heartbeat_t); SUB(arm_state_t); SUB(twist_cmd_t); SUB(gripper_cmd_t);
    SUB(arm_action_t); SUB(operator_cmd_t); SUB(image_t); SUB(detection_t); SUB(detection_list_t);
    SUB(arm_plan_t); SUB(planner_status_t); SUB(sim_object_t); SUB(sim_truth_t);
    bus_heartbeat_set(&g_hb, DUET_HEARTBEAT_T_OK, "echoing");
    proc_ready("duet-probe");
    while (!proc_should_stop()) {
        if (bus_handle_for(lcm, 100000) < 0) {
            log_error("LCM receive failed; stopping");
            break;
        }
        bus_heartbeat_poll(&g_hb);
    }
    bus_heartbeat_set(&g_hb, DUET_HEARTBEAT_T_STOPPING, "stopping");
    lcm_destroy(lcm);
    return 0;
}
