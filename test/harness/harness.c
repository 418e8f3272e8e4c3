/* harness: see harness.h. */
#define _GNU_SOURCE
#include "harness/harness.h"

#include "common/auth.h"
#include "common/clock.h"
#include "common/config.h"

#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/select.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#define MAX_PROCS 32
#define MAX_LINES 4096
#define LINE_LEN  512

struct harness_proc {
    pid_t pid;
    int out_fd;
    char name[64];
    pthread_t reader;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    char (*lines)[LINE_LEN];
    int nlines;       /* lines stored (bounded) */
    int cursor;       /* next line harness_wait_line looks at */
    int eof;
    int exited;
    int status;
};

int harness_bus_key(uint8_t key[32]);
static harness_proc_t *g_procs[MAX_PROCS];
static int g_nprocs;
static int g_atexit;
static char g_tmpdir[256];

static int64_t now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}

static void abs_deadline(struct timespec *ts, int64_t us_from_now)
{
    clock_gettime(CLOCK_REALTIME, ts);
    int64_t ns = ts->tv_nsec + (us_from_now % 1000000) * 1000;
    ts->tv_sec += (time_t)(us_from_now / 1000000 + ns / 1000000000);
    ts->tv_nsec = (long)(ns % 1000000000);
}

static void *reader_main(void *arg)
{
    harness_proc_t *p = arg;
    FILE *f = fdopen(p->out_fd, "r");
    char buf[LINE_LEN];
    while (f && fgets(buf, sizeof buf, f)) {
        size_t n = strlen(buf);
        if (n && buf[n - 1] == '\n')
            buf[--n] = '\0';
        fprintf(stderr, "  [%s] %s\n", p->name, buf);
        pthread_mutex_lock(&p->mu);
        if (p->nlines < MAX_LINES) {
            memcpy(p->lines[p->nlines], buf, n + 1);
            p->nlines++;
        }
        pthread_cond_broadcast(&p->cv);
        pthread_mutex_unlock(&p->mu);
    }
    if (f)
        fclose(f);
    pthread_mutex_lock(&p->mu);
    p->eof = 1;
    pthread_cond_broadcast(&p->cv);
    pthread_mutex_unlock(&p->mu);
    return NULL;
}

static void rm_tmpdir(void)
{
    if (g_tmpdir[0] && getenv("DUET_TEST_KEEP")) {
        fprintf(stderr, "harness: DUET_TEST_KEEP is set: %s kept\n", g_tmpdir);
    } else if (g_tmpdir[0]) {
        char cmd[300];
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", g_tmpdir);
        if (system(cmd) != 0)
            fprintf(stderr, "harness: could not remove %s\n", g_tmpdir);
    }
}

static void at_exit(void)
{
    harness_kill_all();
    rm_tmpdir();
}

harness_proc_t *harness_spawn(const char *const argv[], const char *ready, int64_t timeout_us)
{
    uint8_t key[32];
    (void)harness_bus_key(key);   /* the processes under test read it (config/sim.conf) */
    if (!g_atexit) {
        atexit(at_exit);
        g_atexit = 1;
    }
    if (g_nprocs >= MAX_PROCS)
        return NULL;
    int fds[2];
    if (pipe(fds) != 0)
        return NULL;
    harness_proc_t *p = calloc(1, sizeof *p);
    p->lines = calloc(MAX_LINES, LINE_LEN);
    const char *base = strrchr(argv[0], '/');
    snprintf(p->name, sizeof p->name, "%s", base ? base + 1 : argv[0]);
    pthread_mutex_init(&p->mu, NULL);
    pthread_cond_init(&p->cv, NULL);
    pid_t parent = getpid();
    pid_t pid = fork();
    if (pid == 0) {
        prctl(PR_SET_PDEATHSIG, SIGKILL); /* never outlive the test */
        if (getppid() != parent)
            _exit(127);
        dup2(fds[1], STDOUT_FILENO);
        dup2(fds[1], STDERR_FILENO);
        close(fds[0]);
        close(fds[1]);
        execv(argv[0], (char *const *)argv);
        fprintf(stderr, "harness: cannot exec %s: %s\n", argv[0], strerror(errno));
        _exit(127);
    }
    close(fds[1]);
    p->pid = pid;
    p->out_fd = fds[0];
    pthread_create(&p->reader, NULL, reader_main, p);
    g_procs[g_nprocs++] = p;
    if (ready && harness_wait_line(p, ready, timeout_us) != 0) {
        fprintf(stderr, "harness: %s not ready (no line \"%s\") within %lld ms\n", p->name, ready,
                (long long)(timeout_us / 1000));
        harness_signal(p, SIGKILL);
        harness_wait_exit(p, 2000000);
        return NULL;
    }
    return p;
}

int harness_wait_line(harness_proc_t *p, const char *text, int64_t timeout_us)
{
    struct timespec dl;
    abs_deadline(&dl, timeout_us);
    int rc = -1;
    pthread_mutex_lock(&p->mu);
    for (;;) {
        while (p->cursor < p->nlines) {
            if (strstr(p->lines[p->cursor++], text)) {
                rc = 0;
                goto out;
            }
        }
        if (p->eof)
            break;
        if (pthread_cond_timedwait(&p->cv, &p->mu, &dl) == ETIMEDOUT) {
            /* one last look */
            while (p->cursor < p->nlines)
                if (strstr(p->lines[p->cursor++], text)) {
                    rc = 0;
                    goto out;
                }
            break;
        }
    }
out:
    pthread_mutex_unlock(&p->mu);
    return rc;
}

int harness_saw_line(harness_proc_t *p, const char *text)
{
    int seen = 0;
    pthread_mutex_lock(&p->mu);
    for (int i = 0; i < p->nlines && !seen; i++)
        seen = strstr(p->lines[i], text) != NULL;
    pthread_mutex_unlock(&p->mu);
    return seen;
}

int harness_line_with(harness_proc_t *p, const char *text, char *out, int len)
{
    int rc = -1;
    pthread_mutex_lock(&p->mu);
    for (int i = 0; i < p->nlines && rc < 0; i++)
        if (strstr(p->lines[i], text)) {
            snprintf(out, (size_t)len, "%s", p->lines[i]);
            rc = 0;
        }
    pthread_mutex_unlock(&p->mu);
    return rc;
}

void harness_signal(harness_proc_t *p, int sig)
{
    if (p && !p->exited)
        kill(p->pid, sig);
}

int harness_wait_exit(harness_proc_t *p, int64_t timeout_us)
{
    if (p->exited)
        return p->status;
    int64_t deadline = now_us() + timeout_us;
    for (;;) {
        int st;
        pid_t r = waitpid(p->pid, &st, WNOHANG);
        if (r == p->pid) {
            p->exited = 1;
            p->status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
            pthread_join(p->reader, NULL);
            return p->status;
        }
        if (now_us() > deadline) {
            kill(p->pid, SIGKILL);
            waitpid(p->pid, &st, 0);
            p->exited = 1;
            p->status = 128 + SIGKILL;
            pthread_join(p->reader, NULL);
            return -1;
        }
        usleep(2000);
    }
}

int harness_pid(const harness_proc_t *p) { return p ? (int)p->pid : -1; }

void harness_kill_all(void)
{
    for (int i = 0; i < g_nprocs; i++)
        harness_signal(g_procs[i], SIGTERM);
    for (int i = 0; i < g_nprocs; i++)
        if (!g_procs[i]->exited)
            harness_wait_exit(g_procs[i], 2000000);
}

int harness_pump(lcm_t *lcm, int (*done)(void *ctx), void *ctx, int64_t timeout_us)
{
    int64_t deadline = now_us() + timeout_us;
    int fd = lcm_get_fileno(lcm);
    for (;;) {
        if (done && done(ctx))
            return 0;
        int64_t left = deadline - now_us();
        if (left <= 0)
            return done ? -1 : 0;
        fd_set fds;
        FD_ZERO(&fds);
        FD_SET(fd, &fds);
        struct timeval tv = {0, (suseconds_t)(left < 20000 ? left : 20000)};
        if (select(fd + 1, &fds, NULL, NULL, &tv) > 0)
            lcm_handle(lcm);
    }
}

const char *harness_bin(const char *name)
{
    static char buf[512];
    const char *b = getenv("DUET_BUILD");
    snprintf(buf, sizeof buf, "%s/bin/%s", (b && b[0]) ? b : "build", name);
    return buf;
}

int harness_write_file(const char *path, const char *text, int mode)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return -1;
    int bad = fputs(text, f) < 0;
    bad |= fclose(f) != 0;
    return bad || chmod(path, (mode_t)mode) != 0 ? -1 : 0;
}

char *harness_read_file(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    char *b = NULL;
    long n = fseek(f, 0, SEEK_END) == 0 ? ftell(f) : -1;
    if (n >= 0 && fseek(f, 0, SEEK_SET) == 0 && (b = calloc(1, (size_t)n + 1)) != NULL &&
        fread(b, 1, (size_t)n, f) != (size_t)n) {
        free(b);
        b = NULL;
    }
    fclose(f);
    if (b && len)
        *len = (size_t)n;
    return b;
}

int harness_tcp_connect(int port, int nonblocking)
{
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons((uint16_t)port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    if (fd < 0)
        return -1;
    if (connect(fd, (struct sockaddr *)&a, sizeof a) != 0 || (nonblocking && fcntl(fd, F_SETFL, O_NONBLOCK) != 0)) {
        close(fd);
        return -1;
    }
    return fd;
}

int harness_write_config(const char *path, const char *cred, int port_left, int port_right, const char *extra)
{
    char copy[1024], text[4096];
    const char *slash = strrchr(path, '/');
    snprintf(copy, sizeof copy, "%.*s/common.conf", slash ? (int)(slash - path) : 1, slash ? path : ".");
    char *common = harness_read_file("config/common.conf", NULL);
    int rc = common ? harness_write_file(copy, common, 0644) : -1;
    free(common);
    int n = snprintf(text, sizeof text,
                     "@include \"common.conf\"\n"
                     "bus = { key_file = \"%s\"; };\n"
                     "arms = {\n"
                     "  credentials_file = \"%s\";\n"
                     "  left  = { host = \"127.0.0.1\"; port = %d; };\n"
                     "  right = { host = \"127.0.0.1\"; port = %d; };\n"
                     "};\n%s",
                     harness_bus_key_path(), cred, port_left, port_right, extra);
    if (rc != 0 || n < 0 || n >= (int)sizeof text)
        return -1;
    return harness_write_file(path, text, 0644);
}

const char *harness_tmpdir(void)
{
    if (!g_tmpdir[0]) {
        snprintf(g_tmpdir, sizeof g_tmpdir, "/tmp/duet-test-XXXXXX");
        if (!mkdtemp(g_tmpdir))
            g_tmpdir[0] = '\0';
        if (!g_atexit) {
            atexit(at_exit);
            g_atexit = 1;
        }
    }
    return g_tmpdir;
}

/* ------------------------------------------------------------------ sealed publishing */

int harness_bus_key(uint8_t key[32])
{
    static uint8_t k[32];
    static int have;
    if (have) {
        memcpy(key, k, 32);
        return 0;
    }
    duet_config_t cfg;
    char err[512];
    if (config_load("config/sim.conf", &cfg, err, sizeof err) != 0) {
        fprintf(stderr, "harness: %s\n", err);
        return -1;
    }
    /* Created once, as the launcher does: 32 random bytes, owner-only. */
    char dir[sizeof cfg.bus.key_file];
    snprintf(dir, sizeof dir, "%s", cfg.bus.key_file);
    char *slash = strrchr(dir, '/');
    if (slash) {
        *slash = '\0';
        mkdir(dir, 0755);
    }
    int fd = open(cfg.bus.key_file, O_WRONLY | O_CREAT | O_EXCL, 0600);
    if (fd >= 0) {
        uint8_t r[32];
        int ok = getentropy(r, sizeof r) == 0 && write(fd, r, sizeof r) == (ssize_t)sizeof r;
        close(fd);
        if (!ok)
            return -1;
    }
    auth_t a;
    memset(&a, 0, sizeof a);
    if (auth_load_key(&a, cfg.bus.key_file, err, sizeof err) != 0) {
        fprintf(stderr, "harness: %s\n", err);
        return -1;
    }
    memcpy(k, a.key, 32);
    have = 1;
    memcpy(key, k, 32);
    return 0;
}

int harness_publish_sealed(lcm_t *lcm, const char *channel, const void *buf, int len)
{
    static auth_t senders[AUTH_SENDER_COUNT];
    static uint8_t out[1 << 16];
    auth_sender_t who = AUTH_SENDER_NONE;
    for (int s = 1; s < AUTH_SENDER_COUNT && who == AUTH_SENDER_NONE; s++)
        if (auth_allowed(channel, (auth_sender_t)s))
            who = (auth_sender_t)s;
    uint8_t key[32];
    if (who == AUTH_SENDER_NONE || len < 0 || len > (int)sizeof out - AUTH_TRAILER_BYTES ||
        harness_bus_key(key) != 0)
        return -1;
    auth_t *a = &senders[who];
    if (!a->have_key) {
        auth_set_key(a, key);
        auth_set_self(a, who, clock_wall_us());
    }
    memcpy(out, buf, (size_t)len);
    int n = auth_seal(a, channel, out, len, (int)sizeof out);
    return n > 0 ? lcm_publish(lcm, channel, out, (unsigned)n) : -1;
}

const char *harness_bus_key_path(void)
{
    static char path[1024];
    uint8_t key[32];
    duet_config_t cfg;
    char err[512], cwd[512];
    if (harness_bus_key(key) != 0 || config_load("config/sim.conf", &cfg, err, sizeof err) != 0 ||
        !getcwd(cwd, sizeof cwd))
        return "";
    if (cfg.bus.key_file[0] == '/')
        snprintf(path, sizeof path, "%s", cfg.bus.key_file);
    else
        snprintf(path, sizeof path, "%s/%s", cwd, cfg.bus.key_file);
    return path;
}
