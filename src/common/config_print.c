/* config_print: a loaded config's values as text, by the schema's rows (config.h:
 * config_value_text, config_write_json), for duet-config and whoever needs a value
 * as the processes resolve it; and config_set_enum, an enum key set by its name. */
#include "common/config.h"
#include "common/config_schema.h"

#include <stdio.h>
#include <string.h>

/* The idx-th name of choices "a|b|c" into out. */
static void enum_name(const char *choices, int idx, char *out, size_t n)
{
    const char *p = choices;
    for (int i = 0; i < idx && p; i++) {
        p = strchr(p, '|');
        p = p ? p + 1 : NULL;
    }
    if (!p) {
        snprintf(out, n, "%d", idx);
        return;
    }
    const char *bar = strchr(p, '|');
    snprintf(out, n, "%.*s", (int)(bar ? (size_t)(bar - p) : strlen(p)), p);
}

/* s as a JSON string (quoted, escaped) into out. */
static void json_string(const char *s, char *out, size_t n)
{
    size_t o = 0;
    if (n < 3) {
        if (n)
            out[0] = '\0';
        return;
    }
    out[o++] = '"';
    for (; *s && o + 8 < n; s++) {
        unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\')
            o += (size_t)snprintf(out + o, n - o, "\\%c", c);
        else if (c < 0x20)
            o += (size_t)snprintf(out + o, n - o, "\\u%04x", c);
        else
            out[o++] = (char)c;
    }
    out[o++] = '"';
    out[o] = '\0';
}

static void key_text(const cfg_key_t *k, const duet_config_t *cfg, int json, char *out, size_t n)
{
    const char *base = (const char *)cfg + k->offset;
    char name[CONFIG_STR];
    switch (k->type) {
    case CFG_INT:
        snprintf(out, n, "%d", *(const int *)base);
        return;
    case CFG_DOUBLE:
        snprintf(out, n, "%.17g", *(const double *)base);
        return;
    case CFG_BOOL:
        snprintf(out, n, "%s", *(const int *)base ? "true" : "false");
        return;
    case CFG_STRING:
    case CFG_ENUM:
        if (k->type == CFG_ENUM)
            enum_name(k->choices, *(const int *)base, name, sizeof name);
        else
            snprintf(name, sizeof name, "%s", base);
        if (json)
            json_string(name, out, n);
        else
            snprintf(out, n, "%s", name);
        return;
    case CFG_VEC3: {
        const v3_t *v = (const v3_t *)base;
        snprintf(out, n, "[%.17g, %.17g, %.17g]", v->x, v->y, v->z);
        return;
    }
    case CFG_POSE: {
        const tf_t *t = (const tf_t *)base;
        const double r2d = 180.0 / M3D_PI;
        v3_t e = m3_to_euler(t->R);
        snprintf(out, n, "[%.17g, %.17g, %.17g, %.17g, %.17g, %.17g]", t->t.x, t->t.y, t->t.z, e.x * r2d,
                 e.y * r2d, e.z * r2d);
        return;
    }
    }
    snprintf(out, n, "?");
}

static const cfg_key_t *find_key(const char *key)
{
    size_t ns;
    const cfg_section_t *const *sec = config_sections(&ns);
    for (size_t j = 0; j < ns; j++)
        for (size_t i = 0; i < sec[j]->n; i++)
            if (strcmp(sec[j]->keys[i].path, key) == 0)
                return &sec[j]->keys[i];
    return NULL;
}

int config_value_text(const duet_config_t *cfg, const char *key, char *out, size_t n)
{
    const cfg_key_t *k = find_key(key);
    if (!k) {
        if (n)
            out[0] = '\0';
        return -1;
    }
    key_text(k, cfg, 0, out, n);
    return 0;
}

int config_set_enum(duet_config_t *cfg, const char *key, const char *name)
{
    const cfg_key_t *k = find_key(key);
    int idx = k && k->type == CFG_ENUM && name ? config_enum_index(k->choices, name) : -1;
    if (idx < 0)
        return -1;
    *(int *)((char *)cfg + k->offset) = idx;
    return 0;
}

void config_write_json(const duet_config_t *cfg, FILE *f)
{
    size_t ns;
    const cfg_section_t *const *sec = config_sections(&ns);
    const char *sep = "{\n";
    for (size_t j = 0; j < ns; j++)
        for (size_t i = 0; i < sec[j]->n; i++) {
            char value[2 * CONFIG_STR + 16];
            key_text(&sec[j]->keys[i], cfg, 1, value, sizeof value);
            fprintf(f, "%s  \"%s\": %s", sep, sec[j]->keys[i].path, value);
            sep = ",\n";
        }
    fprintf(f, "%s}\n", ns ? "\n" : "{");
}
