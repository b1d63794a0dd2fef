/*
 * leak_canary.c: loads an engine and forgets to free it, on purpose. scripts/test-c.sh expects
 * LeakSanitizer and valgrind to report the leak, which shows that the leak checks of the other runs
 * really see the library's allocations (the handle registry hides its addresses from leak checkers
 * so that a forgotten handle counts as leaked).
 *
 *   leak_canary MODEL.tmw
 */
#include <stdio.h>

#include "tmnet_lite.h"

__attribute__((noinline)) static int load_and_forget(const char *path) {
    tmnet_engine *e = NULL;
    tmnet_result r = tmnet_engine_new_from_path(path, NULL, &e);
    return r == TMNET_RESULT_OK && e != NULL ? 0 : 2;
}

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s MODEL.tmw\n", argv[0]);
        return 2;
    }
    return load_and_forget(argv[1]);
}
