/* duet-probe: a small real process for bus and configuration checks.
 *
 *   duet-probe --check-config FILE   validate FILE; exit 0, or 2 with a one-line error
 *   duet-probe --echo [--config F]   republish every PROBE_<type> message as ECHO_<type>
 *                                    after decoding and re-encoding it with its type
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/args.h"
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

int main(int argc, char **argv)
{
    log_init("duet-probe", LOG_INFO);
    const char *cfg_path = NULL, *check = NULL;
    int echo = 0, status;
    const args_opt_t opts[] = {
        { "--check-config", ARGS_STRING, &check, "FILE", "validate a configuration file and exit", 0, 0, NULL, NULL },
        { "--echo", ARGS_FLAG, &echo, NULL, "print every duet message on the bus", 0, 0, NULL, NULL },
        { "--config", ARGS_STRING, &cfg_path, "FILE", "configuration file (for --echo)", 0, 0, NULL, NULL },
        ARGS_END
    };
    const args_spec_t spec = { "duet-probe", "usage: duet-probe --check-config FILE | --echo [--config FILE]\n",
                               opts, 0, NULL, NULL, 0 };
    if (args_parse(&spec, argc, argv, &status))
        return status;
    if (check) {
        duet_config_t cfg;
        config_load_or_exit(check, &cfg);
        printf("%s: ok\n", check);
        return 0;
    }
    if (!echo)
        return args_error(&spec, "nothing to do: give --check-config FILE or --echo");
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
