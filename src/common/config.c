/* config: see config.h. The schema is a list of sections (config_schema.h), each one
 * owner's rows: path in the file, type, place in duet_config_t, unit and valid range.
 * The loader walks the rows for missing keys, wrong types and ranges, then the file
 * for unknown keys, then each section's cross-key check. */
#include "common/config.h"
#include "common/config_schema.h"

#include <ctype.h>
#include <errno.h>
#include <libconfig.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "common/log.h"

/* Every section, in file order (config_schema.h; each owner's rows in its own
 * config_<owner>.c). The loader reads them in this order, so the first problem it
 * reports is the first in this order. */
static const cfg_section_t *const k_sections[] = {
    &config_section_bus,     &config_section_cell,   &config_section_camera, &config_section_poses,
    &config_section_arms,    &config_section_kortex, &config_section_limits, &config_section_sim,
    &config_section_control, &config_section_iapf,   &config_section_pd,     &config_section_grasp,
    &config_section_fsm,     &config_section_alloc,  &config_section_safety, &config_section_detector,
    &config_section_operator, &config_section_calibrate,
};
#define N_SECTIONS (sizeof k_sections / sizeof k_sections[0])

const cfg_section_t *const *config_sections(size_t *n)
{
    *n = N_SECTIONS;
    return k_sections;
}

static void put_err(char *err, int len, const char *file, int line, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 5, 6)))
#endif
    ;

static void put_err(char *err, int len, const char *file, int line, const char *fmt, ...)
{
    char msg[384];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (line > 0)
        snprintf(err, (size_t)len, "%s:%d: %s", file, line, msg);
    else
        snprintf(err, (size_t)len, "%s: %s", file, msg);
}

static const char *type_name(const cfg_key_t *k)
{
    switch (k->type) {
    case CFG_INT: return "an integer";
    case CFG_DOUBLE: return "a number";
    case CFG_BOOL: return "true or false";
    case CFG_STRING: return "a string";
    case CFG_ENUM: return "one of the quoted names";
    case CFG_VEC3: return "[x, y, z]";
    case CFG_POSE: return "[x, y, z, rx, ry, rz] (m, deg)";
    }
    return "?";
}

static int setting_is_number(const config_setting_t *s)
{
    int t = config_setting_type(s);
    return t == CONFIG_TYPE_INT || t == CONFIG_TYPE_INT64 || t == CONFIG_TYPE_FLOAT;
}

static double setting_number(const config_setting_t *s)
{
    int t = config_setting_type(s);
    if (t == CONFIG_TYPE_FLOAT)
        return config_setting_get_float(s);
    if (t == CONFIG_TYPE_INT64)
        return (double)config_setting_get_int64(s);
    return (double)config_setting_get_int(s);
}

/* A file name as libconfig reports it, as a path the user can open: @include'd
 * files are relative to the include directory (that of the main file). */
static const char *user_path(const char *f, const char *fallback)
{
    static char buf[2 * CONFIG_STR];
    if (!f)
        return fallback;
    const char *slash = strrchr(fallback, '/');
    if (f[0] == '/' || !slash || strcmp(f, fallback) == 0 || strncmp(f, fallback, (size_t)(slash - fallback)) == 0)
        return f;
    snprintf(buf, sizeof buf, "%.*s/%s", (int)(slash - fallback), fallback, f);
    return buf;
}

static const char *src_file(const config_setting_t *s, const char *fallback)
{
    return user_path(config_setting_source_file(s), fallback);
}

/* Reads a numeric array of n elements into out; returns 0 or writes err. */
static int read_numbers(const config_setting_t *s, const cfg_key_t *k, double *out, int n,
                        const char *file, char *err, int len)
{
    int t = config_setting_type(s);
    if ((t != CONFIG_TYPE_ARRAY && t != CONFIG_TYPE_LIST) || config_setting_length(s) != n) {
        put_err(err, len, src_file(s, file), config_setting_source_line(s),
                "%s: wrong type (expected %s)", k->path, type_name(k));
        return -1;
    }
    for (int i = 0; i < n; i++) {
        const config_setting_t *e = config_setting_get_elem(s, (unsigned)i);
        if (!e || !setting_is_number(e)) {
            put_err(err, len, src_file(s, file), config_setting_source_line(s),
                    "%s[%d]: wrong type (expected a number in %s)", k->path, i, type_name(k));
            return -1;
        }
        out[i] = setting_number(e);
        if (!isfinite(out[i])) {
            put_err(err, len, src_file(s, file), config_setting_source_line(s),
                    "%s[%d]: not a finite number", k->path, i);
            return -1;
        }
    }
    return 0;
}

int config_enum_index(const char *choices, const char *value)
{
    size_t vlen = strlen(value);
    int idx = 0;
    const char *p = choices;
    while (*p) {
        const char *bar = strchr(p, '|');
        size_t n = bar ? (size_t)(bar - p) : strlen(p);
        if (n == vlen && strncmp(p, value, n) == 0)
            return idx;
        idx++;
        if (!bar)
            break;
        p = bar + 1;
    }
    return -1;
}

static void set_default(const cfg_key_t *k, duet_config_t *cfg)
{
    char *base = (char *)cfg + k->offset;
    switch (k->type) {
    case CFG_INT: case CFG_BOOL: case CFG_ENUM: *(int *)base = (int)k->def; break;
    case CFG_DOUBLE: *(double *)base = k->def; break;
    case CFG_STRING: snprintf(base, k->size, "%s", k->def_str ? k->def_str : ""); break;
    case CFG_VEC3: *(v3_t *)base = v3(0, 0, 0); break;
    case CFG_POSE:
        if (k->def == 0) /* O_OVER_POSE (def 1) keeps the earlier row's value */
            *(tf_t *)base = tf_identity();
        break;
    }
}

/* The nearest existing parent group of a missing key (NULL when none). */
static const config_setting_t *parent_of(config_t *c, const char *path)
{
    char buf[128];
    snprintf(buf, sizeof buf, "%s", path);
    for (char *dot = strrchr(buf, '.'); dot; dot = strrchr(buf, '.')) {
        *dot = '\0';
        config_setting_t *s = config_lookup(c, buf);
        if (s)
            return s;
    }
    return NULL;
}

static int parent_line(config_t *c, const char *path)
{
    const config_setting_t *s = parent_of(c, path);
    return s ? config_setting_source_line(s) : 0;
}

static void range_text(const cfg_key_t *k, char *out, size_t n)
{
    if (k->type == CFG_ENUM)
        snprintf(out, n, "one of %s", k->choices);
    else if (k->type == CFG_STRING || k->type == CFG_BOOL)
        snprintf(out, n, "%s", type_name(k));
    else
        snprintf(out, n, "%s in %g .. %g%s%s", type_name(k), k->min, k->max, k->unit[0] ? " " : "", k->unit);
}

/* The integer written for key `path` on line `line` of `file`, read from the text with
 * strtoll (libconfig silently wraps integers beyond 32 bits that lack an L suffix).
 * Returns 0, or -1 when the text cannot be found (then libconfig's value stands). */
static int raw_integer(const char *file, int line, const char *path, long long *out)
{
    FILE *f = line > 0 ? fopen(file, "r") : NULL;
    if (!f)
        return -1;
    char text[1024];
    int n = 0, found = -1;
    while (n < line && fgets(text, sizeof text, f))
        n++;
    fclose(f);
    if (n != line)
        return -1;
    const char *leaf = strrchr(path, '.') ? strrchr(path, '.') + 1 : path;
    size_t ll = strlen(leaf);
    for (const char *p = strstr(text, leaf); p && found != 0; p = strstr(p + 1, leaf)) {
        if (p > text && (isalnum((unsigned char)p[-1]) || p[-1] == '_'))
            continue;
        const char *q = p + ll;
        while (*q == ' ' || *q == '\t')
            q++;
        if (*q != '=' && *q != ':')
            continue;
        q++;
        errno = 0;
        char *end;
        while (*q == ' ' || *q == '\t')
            q++;
        int hex = (q[0] == '-' || q[0] == '+') ? (q[1] == '0' && (q[2] == 'x' || q[2] == 'X'))
                                               : (q[0] == '0' && (q[1] == 'x' || q[1] == 'X'));
        long long v = strtoll(q, &end, hex ? 16 : 10);
        if (end == q)
            continue;
        *out = errno == ERANGE ? (v < 0 ? LLONG_MIN : LLONG_MAX) : v;
        found = 0;
    }
    return found;
}

/* The value of setting s (file sf, line) for key k into base, checked against the
 * schema; range is k's range as text, for the messages. 0, or -1 with err. */
typedef struct {
    const config_setting_t *s;
    const cfg_key_t *k;
    char *base;
    const char *sf, *file, *range;
    int line;
} key_site_t;

static int load_int(const key_site_t *q, char *err, int len)
{
    const cfg_key_t *k = q->k;
    int t = config_setting_type(q->s);
    if (t != CONFIG_TYPE_INT && t != CONFIG_TYPE_INT64) {
        put_err(err, len, q->sf, q->line, "%s: wrong type (expected %s)", k->path, q->range);
        return -1;
    }
    double v = setting_number(q->s);
    long long raw;
    if (raw_integer(q->sf, q->line, k->path, &raw) == 0 && (double)raw != v) {
        /* libconfig keeps the low 32 bits of an integer without an L suffix. */
        put_err(err, len, q->sf, q->line, "%s: %lld is out of range (expected %s)", k->path, raw, q->range);
        return -1;
    }
    if (v < k->min || v > k->max) {
        put_err(err, len, q->sf, q->line, "%s: %g is out of range (expected %s)", k->path, v, q->range);
        return -1;
    }
    *(int *)q->base = (int)v;
    return 0;
}

static int load_double(const key_site_t *q, char *err, int len)
{
    const cfg_key_t *k = q->k;
    if (!setting_is_number(q->s)) {
        put_err(err, len, q->sf, q->line, "%s: wrong type (expected %s)", k->path, q->range);
        return -1;
    }
    double v = setting_number(q->s);
    if (!isfinite(v) || v < k->min || v > k->max) {
        put_err(err, len, q->sf, q->line, "%s: %g is out of range (expected %s)", k->path, v, q->range);
        return -1;
    }
    *(double *)q->base = v;
    return 0;
}

static int load_text(const key_site_t *q, char *err, int len)
{
    const cfg_key_t *k = q->k;
    const char *v = config_setting_get_string(q->s);
    if (k->type == CFG_ENUM) {
        int idx = v ? config_enum_index(k->choices, v) : -1;
        if (idx < 0) {
            put_err(err, len, q->sf, q->line, "%s: %s%s%s is not allowed (expected one of \"%s\")", k->path,
                    v ? "\"" : "", v ? v : "a non-string", v ? "\"" : "", k->choices);
            return -1;
        }
        *(int *)q->base = idx;
        return 0;
    }
    if (!v) {
        put_err(err, len, q->sf, q->line, "%s: wrong type (expected a quoted string)", k->path);
        return -1;
    }
    if (strlen(v) >= k->size || (k->min > 0 && v[0] == '\0')) {
        put_err(err, len, q->sf, q->line, "%s: string must be 1 .. %zu characters", k->path, k->size - 1);
        return -1;
    }
    snprintf(q->base, k->size, "%s", v);
    return 0;
}

static int load_vec3(const key_site_t *q, char *err, int len)
{
    const cfg_key_t *k = q->k;
    double a[3];
    if (read_numbers(q->s, k, a, 3, q->file, err, len))
        return -1;
    for (int i = 0; i < 3; i++)
        if (a[i] < k->min || a[i] > k->max) {
            put_err(err, len, q->sf, q->line, "%s[%d]: %g is out of range (expected %s)", k->path, i, a[i],
                    q->range);
            return -1;
        }
    *(v3_t *)q->base = v3(a[0], a[1], a[2]);
    return 0;
}

static int load_pose(const key_site_t *q, char *err, int len)
{
    const cfg_key_t *k = q->k;
    double a[6];
    if (read_numbers(q->s, k, a, 6, q->file, err, len))
        return -1;
    for (int i = 0; i < 3; i++)
        if (a[i] < k->min || a[i] > k->max) {
            put_err(err, len, q->sf, q->line, "%s[%d]: %g m is out of range (expected %g .. %g m)", k->path, i,
                    a[i], k->min, k->max);
            return -1;
        }
    for (int i = 3; i < 6; i++)
        if (a[i] < -360.0 || a[i] > 360.0) {
            put_err(err, len, q->sf, q->line, "%s[%d]: %g deg is out of range (expected -360 .. 360 deg)",
                    k->path, i, a[i]);
            return -1;
        }
    const double d2r = M3D_PI / 180.0;
    *(tf_t *)q->base = tf_from_xyz_euler(v3(a[0], a[1], a[2]), v3(a[3] * d2r, a[4] * d2r, a[5] * d2r));
    return 0;
}

static int load_key(config_t *c, const cfg_key_t *k, duet_config_t *cfg, const char *file, char *err, int len)
{
    char range[160];
    range_text(k, range, sizeof range);
    config_setting_t *s = config_lookup(c, k->path);
    if (!s) {
        if (k->optional) {
            set_default(k, cfg);
            return 0;
        }
        const config_setting_t *parent = parent_of(c, k->path);
        put_err(err, len, parent ? src_file(parent, file) : file, parent ? config_setting_source_line(parent) : 0,
                "missing key %s (expected %s)", k->path, range);
        return -1;
    }
    const key_site_t q = { s, k, (char *)cfg + k->offset, src_file(s, file), file, range,
                           config_setting_source_line(s) };
    switch (k->type) {
    case CFG_INT:
        return load_int(&q, err, len);
    case CFG_DOUBLE:
        return load_double(&q, err, len);
    case CFG_BOOL:
        if (config_setting_type(s) != CONFIG_TYPE_BOOL) {
            put_err(err, len, q.sf, q.line, "%s: wrong type (expected true or false)", k->path);
            return -1;
        }
        *(int *)q.base = config_setting_get_bool(s);
        return 0;
    case CFG_STRING:
    case CFG_ENUM:
        return load_text(&q, err, len);
    case CFG_VEC3:
        return load_vec3(&q, err, len);
    case CFG_POSE:
        return load_pose(&q, err, len);
    }
    return -1;
}

/* 1 if path is a key of the schema, 2 if it is a prefix group of one, else 0. */
static int schema_knows(const char *path)
{
    size_t n = strlen(path);
    int group = 0;
    for (size_t j = 0; j < N_SECTIONS; j++)
        for (size_t i = 0; i < k_sections[j]->n; i++) {
            const char *p = k_sections[j]->keys[i].path;
            if (strcmp(p, path) == 0)
                return 1;
            if (strncmp(p, path, n) == 0 && p[n] == '.')
                group = 2;
        }
    return group;
}

/* Top-level groups that belong to a process outside this schema, which checks them as
 * strictly itself: realsense, duet-camera's capture settings (src/camera/camconfig.py). */
static const char *const k_foreign_groups[] = {"realsense"};

static int foreign_group(const config_setting_t *e, const char *prefix)
{
    if (prefix[0] || config_setting_type(e) != CONFIG_TYPE_GROUP)
        return 0;
    for (size_t i = 0; i < sizeof k_foreign_groups / sizeof k_foreign_groups[0]; i++)
        if (strcmp(config_setting_name(e), k_foreign_groups[i]) == 0)
            return 1;
    return 0;
}

static int check_unknown(const config_setting_t *s, const char *prefix, const char *file, char *err, int len)
{
    int n = config_setting_length(s);
    for (int i = 0; i < n; i++) {
        const config_setting_t *e = config_setting_get_elem(s, (unsigned)i);
        const char *name = config_setting_name(e);
        if (!name || foreign_group(e, prefix))
            continue;
        char path[256];
        snprintf(path, sizeof path, "%s%s%s", prefix, prefix[0] ? "." : "", name);
        int known = schema_knows(path);
        int is_group = config_setting_type(e) == CONFIG_TYPE_GROUP;
        if (known == 0 || (known == 1 && is_group) || (known == 2 && !is_group)) {
            put_err(err, len, src_file(e, file), config_setting_source_line(e),
                    "unknown key %s (check the spelling against config/common.conf)", path);
            return -1;
        }
        if (is_group && check_unknown(e, path, file, err, len))
            return -1;
    }
    return 0;
}

/* A relative file name from the config, as a path that exists when one does: relative
 * to the working directory (a checkout), to the config file's folder, or to the data
 * folder installed beside the binary (<bindir>/../share/duet, as `make install` lays it
 * out, also under DESTDIR): a service started from / finds its model. Left as written
 * when none exists, so that the error names the path the user wrote. */
static void resolve_path(char *name, size_t size, const char *config_dir)
{
    if (!name[0] || name[0] == '/' || access(name, F_OK) == 0)
        return;
    char cand[2 * CONFIG_STR + 64];
    if (config_dir[0]) {
        snprintf(cand, sizeof cand, "%s/%s", config_dir, name);
        if (access(cand, F_OK) == 0 && strlen(cand) < size) {
            snprintf(name, size, "%s", cand);
            return;
        }
    }
    char exe[CONFIG_STR];
    ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
    if (n <= 0)
        return;
    exe[n] = '\0';
    char *slash = strrchr(exe, '/');
    if (!slash)
        return;
    *slash = '\0';
    snprintf(cand, sizeof cand, "%s/../share/duet/%s", exe, name);
    if (access(cand, F_OK) == 0 && strlen(cand) < size)
        snprintf(name, size, "%s", cand);
}

/* Every file name of the schema (K_FILE, O_FILE rows). */
static void resolve_paths(duet_config_t *cfg, const char *config_dir)
{
    for (size_t j = 0; j < N_SECTIONS; j++)
        for (size_t i = 0; i < k_sections[j]->n; i++) {
            const cfg_key_t *k = &k_sections[j]->keys[i];
            if (k->file)
                resolve_path((char *)cfg + k->offset, k->size, config_dir);
        }
}

/* Every key of every section into cfg; then the unknown keys; then each section's
 * cross-key check. 0, or -1 with err. */
static int load_sections(config_t *c, duet_config_t *cfg, const char *path, char *err, int len)
{
    for (size_t j = 0; j < N_SECTIONS; j++)
        for (size_t i = 0; i < k_sections[j]->n; i++)
            if (load_key(c, &k_sections[j]->keys[i], cfg, path, err, len))
                return -1;
    if (check_unknown(config_root_setting(c), "", path, err, len))
        return -1;
    for (size_t j = 0; j < N_SECTIONS; j++) {
        char msg[384];
        const char *key = "";
        if (k_sections[j]->check && k_sections[j]->check(cfg, msg, sizeof msg, &key)) {
            put_err(err, len, path, parent_line(c, key), "%s", msg);
            return -1;
        }
    }
    return 0;
}

int config_load(const char *path, duet_config_t *cfg, char *err, int err_len)
{
    memset(cfg, 0, sizeof *cfg);
    snprintf(cfg->source_path, sizeof cfg->source_path, "%s", path);
    config_t c;
    config_init(&c);
    /* @include paths are relative to the including file's directory. */
    char dir[CONFIG_STR];
    snprintf(dir, sizeof dir, "%s", path);
    char *slash = strrchr(dir, '/');
    if (slash) {
        *slash = '\0';
        config_set_include_dir(&c, dir);
    } else {
        dir[0] = '\0';
    }
    int rc = -1;
    if (!config_read_file(&c, path)) {
        if (config_error_type(&c) == CONFIG_ERR_FILE_IO)
            put_err(err, err_len, path, 0, "cannot read the file (check the path, or set DUET_CONFIG / --config)");
        else
        {
            const char *text = config_error_text(&c) ? config_error_text(&c) : "";
            int plain = strcmp(text, "syntax error") == 0;
            put_err(err, err_len, user_path(config_error_file(&c), path), config_error_line(&c),
                    "syntax error%s%s (fix the line; see config/common.conf for the format)", plain ? "" : ": ",
                    plain ? "" : text);
        }
        goto done;
    }
    if (load_sections(&c, cfg, path, err, err_len))
        goto done;
    resolve_paths(cfg, dir);
    rc = 0;
done:
    config_destroy(&c);
    return rc;
}

void config_load_or_exit(const char *path, duet_config_t *cfg)
{
    char err[512];
    if (config_load(path, cfg, err, sizeof err) != 0) {
        log_error("config: %s", err);
        exit(2);
    }
    if (!getenv("DUET_LOG_LEVEL"))
        log_set_level((log_level_t)cfg->log.level);
}

const char *config_default_path(void)
{
    /* A checkout's simulated cell, else an installed cell (make install), else the
     * checkout's name again so that the error says which file is missing. */
    const char *env = getenv("DUET_CONFIG");
    if (env && env[0])
        return env;
    if (access("config/sim.conf", F_OK) != 0 && access("/etc/duet/cell.conf", F_OK) == 0)
        return "/etc/duet/cell.conf";
    return "config/sim.conf";
}

tf_t config_world_from_base(const duet_config_t *cfg, int arm)
{
    if (arm == 1)
        return tf_mul(cfg->cell.world_from_left, cfg->cell.left_from_right);
    return cfg->cell.world_from_left;
}
