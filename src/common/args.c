/* The command-line parser: see args.h. */
#include "common/args.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

int args_error(const args_spec_t *spec, const char *fmt, ...)
{
    va_list ap;
    fprintf(stderr, "%s: ", spec->prog);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fprintf(stderr, " (%s --help lists the options)\n", spec->prog);
    return 2;
}

void args_usage(const args_spec_t *spec, FILE *f)
{
    fputs(spec->usage, f);
    for (const args_opt_t *o = spec->opts; o->name; o++) {
        char head[96];
        if (o->kind == ARGS_FLAG)
            snprintf(head, sizeof head, "%s", o->name);
        else
            snprintf(head, sizeof head, "%s %s", o->name, o->meta ? o->meta : "VALUE");
        fprintf(f, "  %-28s %s\n", head, o->help ? o->help : "");
    }
    fprintf(f, "  %-28s %s\n", "--help, -h", "this text");
}

static const args_opt_t *find(const args_spec_t *spec, const char *name)
{
    for (const args_opt_t *o = spec->opts; o->name; o++)
        if (strcmp(o->name, name) == 0)
            return o;
    return NULL;
}

static int has_range(const args_opt_t *o)
{
    return !(o->lo == 0.0 && o->hi == 0.0);
}

/* Is word one of the '|'-separated choices? */
static int is_choice(const char *choices, const char *word)
{
    size_t n = strlen(word);
    for (const char *c = choices; c && *c;) {
        const char *bar = strchr(c, '|');
        size_t len = bar ? (size_t)(bar - c) : strlen(c);
        if (len == n && strncmp(c, word, n) == 0)
            return 1;
        c = bar ? bar + 1 : c + len;
    }
    return 0;
}

static int set_number(const args_spec_t *spec, const args_opt_t *o, const char *v)
{
    char *end = NULL;
    errno = 0;
    double d = o->kind == ARGS_INT ? (double)strtoll(v, &end, 10) : strtod(v, &end);
    if (errno || end == v || *end || !isfinite(d))
        return args_error(spec, "%s '%s' is not %s", o->name, v, o->kind == ARGS_INT ? "a whole number" : "a number");
    if (has_range(o) && (d < o->lo || d > o->hi))
        return args_error(spec, "%s %s is out of range (%g to %g)", o->name, v, o->lo, o->hi);
    if (o->kind == ARGS_INT) {
        if (d < -2147483648.0 || d > 2147483647.0)
            return args_error(spec, "%s %s is out of range", o->name, v);
        *(int *)o->ptr = (int)d;
    } else {
        *(double *)o->ptr = d;
    }
    return 0;
}

/* Stores the value(s) of option o from argv[*i + 1 ...]; advances *i. 0 or 2. */
static int take_value(const args_spec_t *spec, const args_opt_t *o, int argc, char **argv, int *i)
{
    int need = o->then ? 2 : 1;
    if (*i + need >= argc)
        return args_error(spec, "%s needs %s", o->name, o->meta ? o->meta : "a value");
    const char *v = argv[*i + 1];
    int rc = 0;
    switch (o->kind) {
    case ARGS_STRING:
        *(const char **)o->ptr = v;
        break;
    case ARGS_CHOICE:
        if (!is_choice(o->choices, v))
            return args_error(spec, "%s %s: expected one of %s", o->name, v, o->choices);
        *(const char **)o->ptr = v;
        break;
    default:
        rc = set_number(spec, o, v);
        break;
    }
    if (rc)
        return rc;
    if (o->then)
        *o->then = argv[*i + 2];
    *i += need;
    return 0;
}

int args_parse(const args_spec_t *spec, int argc, char **argv, int *exit_status)
{
    int npos = 0, options = 1;
    *exit_status = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (options && (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0)) {
            args_usage(spec, stdout);
            return 1;
        }
        if (!options || a[0] != '-' || a[1] == '\0') {
            if (npos >= spec->max_pos) {
                *exit_status = args_error(spec, "unexpected argument '%s'", a);
                return 1;
            }
            spec->pos[npos++] = a;
            if (spec->npos)
                *spec->npos = npos;
            options = !spec->options_first;
            continue;
        }
        const args_opt_t *o = find(spec, a);
        if (!o) {
            *exit_status = args_error(spec, "unknown option %s", a);
            return 1;
        }
        if (o->kind == ARGS_FLAG) {
            *(int *)o->ptr = 1;
            continue;
        }
        if ((*exit_status = take_value(spec, o, argc, argv, &i)) != 0)
            return 1;
    }
    if (spec->npos)
        *spec->npos = npos;
    return 0;
}
