/* duet-export-dataset: writes rendered training/evaluation scenes (src/render/dataset.h).
 *   duet-export-dataset [--config PATH] [--seed S] N DIR
 * The same export is reachable as `duet-sim --export-dataset N DIR`. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/config.h"
#include "common/log.h"
#include "render/dataset.h"

int main(int argc, char **argv)
{
    const char *cfg_path = config_default_path();
    uint64_t seed = 1;
    const char *pos[2] = {NULL, NULL};
    int np = 0;
    log_init("duet-export-dataset", LOG_INFO);
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--config") && i + 1 < argc)
            cfg_path = argv[++i];
        else if (!strcmp(argv[i], "--seed") && i + 1 < argc)
            seed = strtoull(argv[++i], NULL, 10);
        else if (argv[i][0] != '-' && np < 2)
            pos[np++] = argv[i];
        else {
            fprintf(stderr, "usage: %s [--config PATH] [--seed S] N DIR\n", argv[0]);
            return 2;
        }
    }
    if (np != 2 || atoi(pos[0]) <= 0) {
        fprintf(stderr, "usage: %s [--config PATH] [--seed S] N DIR\n", argv[0]);
        return 2;
    }
    duet_config_t cfg;
    config_load_or_exit(cfg_path, &cfg);
    int n = atoi(pos[0]);
    if (dataset_export(&cfg, n, pos[1], seed))
        return 1;
    log_info("wrote %d scenes to %s (seed %llu)", n, pos[1], (unsigned long long)seed);
    return 0;
}
