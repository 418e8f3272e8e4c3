/* config_schema: the rows of the config schema and the sections they come in; private
 * to the loader (config.c) and the section files (config_<owner>.c), never included by
 * a process. See config.h for why the sections live in src/common.
 *
 * A row declares one key: its path in the file, its type, where it goes in
 * duet_config_t, its unit and its valid range. A section is one owner's rows, in file
 * order, and the cross-key checks that owner needs once all its keys are read.
 */
#ifndef DUET_CONFIG_SCHEMA_H
#define DUET_CONFIG_SCHEMA_H

#include <stddef.h>

#include "common/config.h"

typedef enum {
    CFG_INT,    /* int, [min, max] */
    CFG_DOUBLE, /* double, [min, max]; an integer literal is accepted */
    CFG_BOOL,   /* int 0/1 */
    CFG_STRING, /* char[size], non-empty unless min == 0 */
    CFG_ENUM,   /* int index into choices "a|b|c" */
    CFG_VEC3,   /* v3_t from [x, y, z], each in [min, max] */
    CFG_POSE    /* tf_t from [x, y, z, rx, ry, rz]: m, degrees; xyz in [min, max] */
} cfg_type_t;

typedef struct {
    const char *path;
    cfg_type_t  type;
    size_t      offset;
    double      min, max;
    size_t      size;      /* CFG_STRING capacity */
    const char *choices;   /* CFG_ENUM */
    const char *unit;      /* shown in messages */
    int         optional;  /* 1: absent means the default below */
    double      def;       /* default for numbers, enums (index) and bools */
    const char *def_str;   /* default for strings */
    int         file;      /* CFG_STRING: 1 = a file name, resolved after loading */
} cfg_key_t;

/* A section's cross-key check, run once every key of every section is read: 0 when
 * cfg is fine; else nonzero, with the problem (one line, naming the fix) in msg and in
 * *key the key whose group's line the message cites. */
typedef int (*cfg_check_t)(const duet_config_t *cfg, char *msg, size_t n, const char **key);

typedef struct {
    const char      *owner;  /* the module that reads the section (messages, --json) */
    const cfg_key_t *keys;
    size_t           n;
    cfg_check_t      check;  /* NULL: none */
} cfg_section_t;

#define CFG_SECTION(var, owner, rows, check) \
    const cfg_section_t var = {owner, rows, sizeof rows / sizeof rows[0], check}

#define OFF(field) offsetof(duet_config_t, field)
#define STR(field) sizeof(((duet_config_t *)0)->field)
#define K_INT(p, f, lo, hi, u)    {p, CFG_INT, OFF(f), lo, hi, 0, NULL, u, 0, 0, NULL, 0}
#define K_DBL(p, f, lo, hi, u)    {p, CFG_DOUBLE, OFF(f), lo, hi, 0, NULL, u, 0, 0, NULL, 0}
#define K_BOOL(p, f)              {p, CFG_BOOL, OFF(f), 0, 1, 0, NULL, "", 0, 0, NULL, 0}
#define K_STR(p, f)               {p, CFG_STRING, OFF(f), 1, 0, STR(f), NULL, "", 0, 0, NULL, 0}
#define K_FILE(p, f)              {p, CFG_STRING, OFF(f), 1, 0, STR(f), NULL, "", 0, 0, NULL, 1}
#define K_ENUM(p, f, ch)          {p, CFG_ENUM, OFF(f), 0, 0, 0, ch, "", 0, 0, NULL, 0}
#define K_VEC3(p, f, lo, hi, u)   {p, CFG_VEC3, OFF(f), lo, hi, 0, NULL, u, 0, 0, NULL, 0}
#define K_POSE(p, f)              {p, CFG_POSE, OFF(f), -10, 10, 0, NULL, "m, deg", 0, 0, NULL, 0}
/* Optional keys (absent: default), for sections only one kind of cell needs. */
#define O_INT(p, f, lo, hi, u, d) {p, CFG_INT, OFF(f), lo, hi, 0, NULL, u, 1, d, NULL, 0}
#define O_DBL(p, f, lo, hi, u, d) {p, CFG_DOUBLE, OFF(f), lo, hi, 0, NULL, u, 1, d, NULL, 0}
#define O_BOOL(p, f, d)           {p, CFG_BOOL, OFF(f), 0, 1, 0, NULL, "", 1, d, NULL, 0}
#define O_STR(p, f, d)            {p, CFG_STRING, OFF(f), 0, 0, STR(f), NULL, "", 1, 0, d, 0}
#define O_FILE(p, f, d)           {p, CFG_STRING, OFF(f), 0, 0, STR(f), NULL, "", 1, 0, d, 1}
#define O_ENUM(p, f, ch, d)       {p, CFG_ENUM, OFF(f), 0, 0, 0, ch, "", 1, d, NULL, 0}
/* An optional pose that, when present, replaces what an earlier row loaded into the same
 * field (absent: the field keeps it): config/calibration.conf over common.conf's nominal. */
#define O_OVER_POSE(p, f)         {p, CFG_POSE, OFF(f), -10, 10, 0, NULL, "m, deg", 1, 1, NULL, 0}

/* Every section, in file order (config.c). */
const cfg_section_t *const *config_sections(size_t *n);
/* The index of value among choices "a|b|c" (an enum key's value), or -1. */
int config_enum_index(const char *choices, const char *value);

/* The sections, one per owner, each in the file named after its owner. */
extern const cfg_section_t config_section_bus;      /* config_cell.c: lcm, bus, log */
extern const cfg_section_t config_section_cell;     /* config_cell.c */
extern const cfg_section_t config_section_camera;   /* config_cell.c */
extern const cfg_section_t config_section_poses;    /* config_cell.c */
extern const cfg_section_t config_section_calibrate; /* config_calibrate.c */
extern const cfg_section_t config_section_limits;   /* config_cell.c */
extern const cfg_section_t config_section_arms;     /* config_kortex.c */
extern const cfg_section_t config_section_kortex;   /* config_kortex.c */
extern const cfg_section_t config_section_sim;      /* config_sim.c */
extern const cfg_section_t config_section_control;  /* config_control.c */
extern const cfg_section_t config_section_operator; /* config_control.c */
extern const cfg_section_t config_section_iapf;     /* config_plan.c */
extern const cfg_section_t config_section_pd;       /* config_plan.c */
extern const cfg_section_t config_section_grasp;    /* config_plan.c */
extern const cfg_section_t config_section_fsm;      /* config_plan.c */
extern const cfg_section_t config_section_alloc;    /* config_plan.c */
extern const cfg_section_t config_section_safety;   /* config_plan.c */
extern const cfg_section_t config_section_detector; /* config_detector.c */

#endif
