/*
 * leak_canary.c: loads an engine and forgets to free it, on purpose. scripts/test-c.sh expects
 * LeakSanitizer and valgrind to report the leak, which shows that the leak checks of the other runs
 * really see the library's allocations (the handle registry hides its addresses from leak checkers
 * so that a forgotten handle counts as leaked).
 *
 * The engine is made on a thread that has exited before the leak check runs, so no stale copy of
 * the pointer is left on a stack the checker scans.
 *
 *   leak_canary MODEL.tmw
 */
#include <pthread.h>
#include <stdio.h>

#include "tmnet_lite.h"

static int status = 2;

static void *load_and_forget(void *path) {
    tmnet_engine *e = NULL;
    tmnet_result r = tmnet_engine_new_from_path((const char *)path, NULL, &e);
    status = r == TMNET_RESULT_OK && e != NULL ? 0 : 2;
    return NULL;
}

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s MODEL.tmw\n", argv[0]);
        return 2;
    }
    pthread_t t;
    if (pthread_create(&t, NULL, load_and_forget, argv[1]) != 0 || pthread_join(t, NULL) != 0) return 2;
    return status;
}
