/* bus: see bus.h. */
#include "common/bus.h"

#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <unistd.h>

#include "common/auth.h"
#include "common/clock.h"
#include "common/log.h"

const char *bus_effective_url(const char *url)
{
    static char buf[512];
    const char *env = getenv("LCM_DEFAULT_URL");
    const char *u = (env && env[0]) ? env : url;
    snprintf(buf, sizeof buf, "%s", (u && u[0]) ? u : "udpm://239.255.76.67:7667?ttl=0");
    return buf;
}

/* 1 if the kernel has a route covering 224.0.0.0/4 (read from /proc/net/route). */
static int has_multicast_route(void)
{
    FILE *f = fopen("/proc/net/route", "r");
    if (!f)
        return -1;
    char line[256];
    int found = 0;
    while (fgets(line, sizeof line, f)) {
        char ifname[64];
        unsigned dest, gw, flags, refcnt, use, metric, mask;
        if (sscanf(line, "%63s %x %x %x %u %u %u %x", ifname, &dest, &gw, &flags, &refcnt, &use,
                   &metric, &mask) != 8)
            continue;
        /* /proc/net/route is in host (little-endian) order: 224.0.0.0/4 = 0x000000E0 / 0x000000F0,
         * the default route 0/0 covers it too. */
        if ((0x000000E0u & mask) == (dest & mask))
            found = 1;
    }
    fclose(f);
    return found;
}

lcm_t *bus_open(const char *url)
{
    const char *u = bus_effective_url(url);
    lcm_t *lcm = lcm_create(u);
    if (lcm)
        return lcm;
    if (strncmp(u, "udpm://", 7) == 0 && has_multicast_route() == 0)
        log_error("cannot open LCM at %s: no multicast route; fix: 'ip route add 224.0.0.0/4 dev lo' "
                  "(as root, or run inside test/netns), or set LCM_DEFAULT_URL", u);
    else
        log_error("cannot open LCM at %s (%s); fix: check lcm.url in the config or LCM_DEFAULT_URL "
                  "(udpm://GROUP:PORT?ttl=0, file://PATH, memq://)", u, errno ? strerror(errno) : "no detail");
    return NULL;
}

int bus_handle_for(lcm_t *lcm, int64_t timeout_us)
{
    if (timeout_us < 0)
        timeout_us = 0;
    int fd = lcm_get_fileno(lcm);
    if (fd < 0) {
        /* Providers without a file descriptor (file:// replay) handle synchronously. */
        return lcm_handle(lcm) == 0 ? 1 : -1;
    }
    int handled = 0;
    int64_t deadline = clock_mono_us() + timeout_us;
    for (;;) {
        int64_t left = deadline - clock_mono_us();
        if (left < 0)
            left = 0;
        fd_set fds;
        FD_ZERO(&fds);
        FD_SET(fd, &fds);
        struct timeval tv;
        tv.tv_sec = (time_t)(left / 1000000);
        tv.tv_usec = (suseconds_t)(left % 1000000);
        int rc = select(fd + 1, &fds, NULL, NULL, &tv);
        if (rc < 0)
            return errno == EINTR ? handled : -1;
        if (rc == 0)
            return handled;
        if (lcm_handle(lcm) != 0)
            return -1;
        handled++;
        /* After the first message drain what is queued without waiting again. */
        deadline = clock_mono_us();
    }
}

void bus_heartbeat_init(bus_heartbeat_t *hb, lcm_t *lcm, const char *process)
{
    memset(hb, 0, sizeof *hb);
    hb->lcm = lcm;
    snprintf(hb->process, sizeof hb->process, "%s", process);
    hb->start_us = clock_mono_us();
    hb->state = DUET_HEARTBEAT_T_STARTING;
    snprintf(hb->message, sizeof hb->message, "starting");
}

static void heartbeat_publish(bus_heartbeat_t *hb)
{
    duet_heartbeat_t m;
    memset(&m, 0, sizeof m);
    m.utime = clock_wall_us();
    m.process = hb->process;
    m.pid = (int32_t)getpid();
    m.state = hb->state;
    m.message = hb->message;
    m.uptime_us = clock_mono_us() - hb->start_us;
    m.rx_messages = hb->rx_messages;
    m.rx_rejected = hb->rx_rejected;
    hb->last_us = clock_mono_us();
    if (hb->lcm)
        duet_heartbeat_t_publish(hb->lcm, BUS_CH_HEARTBEAT, &m);
}

void bus_heartbeat_set(bus_heartbeat_t *hb, int8_t state, const char *fmt, ...)
{
    char msg[sizeof hb->message];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    int changed = state != hb->state || strcmp(msg, hb->message) != 0;
    int state_changed = state != hb->state;
    hb->state = state;
    memcpy(hb->message, msg, sizeof msg);
    if (changed && state_changed)
        heartbeat_publish(hb);
}

void bus_heartbeat_poll(bus_heartbeat_t *hb)
{
    if (clock_mono_us() - hb->last_us >= 1000000)
        heartbeat_publish(hb);
}

struct bus_sub {
    lcm_subscription_t    *lsub;
    const lcm_type_info_t *ti;
    bus_typed_fn           fn;
    void                  *user;
    bus_heartbeat_t       *hb;
    log_limit_t            lim;
    void                  *msg;   /* decode target, struct_size() bytes */
};

static auth_t g_auth;
static log_limit_t g_auth_lim;

int bus_auth_init(const char *key_file, int self, char *err, int err_len)
{
    if (auth_load_key(&g_auth, key_file, err, err_len) != 0)
        return -1;
    auth_set_self(&g_auth, (auth_sender_t)self, clock_wall_us());
    return 0;
}

const int64_t *bus_auth_rejected(void) { return g_auth.rejected; }

int bus_auth_check(const char *channel, const void *data, int *len, bus_heartbeat_t *hb)
{
    int safety = 0;
    for (int s = 1; s < AUTH_SENDER_COUNT && !safety; s++)
        safety = auth_allowed(channel, (auth_sender_t)s);
    if (!safety)
        return 0;
    int n;
    auth_sender_t who;
    auth_verdict_t v = auth_open(&g_auth, channel, data, *len, &n, &who);
    if (v == AUTH_OK) {
        *len = n;
        return 0;
    }
    if (hb)
        hb->rx_rejected++;
    if (log_every(&g_auth_lim, 5000000))
        log_warn("refused %s: %s (%lld unsealed, %lld bad tag, %lld wrong sender, %lld replayed so far)", channel,
                 auth_verdict_name(v), (long long)g_auth.rejected[AUTH_REJ_UNSEALED],
                 (long long)g_auth.rejected[AUTH_REJ_TAG], (long long)g_auth.rejected[AUTH_REJ_SENDER],
                 (long long)g_auth.rejected[AUTH_REJ_REPLAY]);
    return -1;
}

int bus_publish_sealed(lcm_t *lcm, const char *channel, const void *buf, int len)
{
    static uint8_t out[1 << 16];
    if (len < 0 || len > (int)sizeof out - AUTH_TRAILER_BYTES)
        return -1;
    memcpy(out, buf, (size_t)len);
    int n = auth_seal(&g_auth, channel, out, len, (int)sizeof out);
    return n > 0 ? lcm_publish(lcm, channel, out, (unsigned)n) : -1;
}

static void on_typed(const lcm_recv_buf_t *rb, const char *channel, void *user)
{
    bus_sub_t *s = user;
    int len = (int)rb->data_size;
    if (bus_auth_check(channel, rb->data, &len, s->hb) != 0)
        return;
    memset(s->msg, 0, (size_t)s->ti->struct_size());
    if (s->ti->decode(rb->data, 0, len, s->msg) < 0) {
        if (s->hb)
            s->hb->rx_rejected++;
        if (log_every(&s->lim, 5000000))
            log_warn("rejected an undecodable message on %s (%u bytes; %lld more since the last line)",
                     channel, rb->data_size, (long long)s->lim.suppressed);
        s->lim.suppressed = 0;
        return;
    }
    s->fn(channel, s->msg, s->user);
    s->ti->decode_cleanup(s->msg);
}

bus_sub_t *bus_subscribe_typed(lcm_t *lcm, const char *channel, const lcm_type_info_t *ti, bus_typed_fn fn,
                               void *user, bus_heartbeat_t *hb, int queue_capacity)
{
    bus_sub_t *s = calloc(1, sizeof *s);
    if (!s)
        return NULL;
    s->msg = calloc(1, (size_t)ti->struct_size());
    s->ti = ti;
    s->fn = fn;
    s->user = user;
    s->hb = hb;
    s->lsub = s->msg ? lcm_subscribe(lcm, channel, on_typed, s) : NULL;
    if (!s->lsub) {
        free(s->msg);
        free(s);
        return NULL;
    }
    if (queue_capacity > 0)
        lcm_subscription_set_queue_capacity(s->lsub, queue_capacity);
    return s;
}

void bus_unsubscribe(lcm_t *lcm, bus_sub_t *s)
{
    if (!s)
        return;
    lcm_unsubscribe(lcm, s->lsub);
    free(s->msg);
    free(s);
}

static const char *const k_arm_names[2] = {"left", "right"};

#define BUS_ARM_CHANNEL(fn, prefix)                                   \
    const char *fn(int arm)                                           \
    {                                                                 \
        return arm == 1 ? prefix "_RIGHT" : prefix "_LEFT";           \
    }
BUS_ARM_CHANNEL(bus_ch_arm_state, "ARM_STATE")
BUS_ARM_CHANNEL(bus_ch_arm_twist, "ARM_TWIST")
BUS_ARM_CHANNEL(bus_ch_arm_gripper, "ARM_GRIPPER")
BUS_ARM_CHANNEL(bus_ch_arm_action, "ARM_ACTION")

int bus_arm_parse(const char *name)
{
    for (int i = 0; i < 2; i++)
        if (name && strcmp(name, k_arm_names[i]) == 0)
            return i;
    return -1;
}

const char *bus_arm_name(int arm) { return (arm == 1) ? "right" : "left"; }
