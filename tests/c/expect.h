/*
 * What the scenario programs (replay.c, head_offset.c, watch.c) share: the
 * includes and the status checks. A failed check names the call, both
 * statuses and the context's last error, then exits: the program's stderr is
 * what tests/c_harness.rs shows. harness.c keeps its own: it is the example
 * that uses nothing but the header (README).
 */
#ifndef VRPARITY_TESTS_EXPECT_H
#define VRPARITY_TESTS_EXPECT_H

/* The programs also check with assert(): never compiled out. */
#undef NDEBUG
#include <assert.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "vrparity.h"

#define EXPECT(ctx, call, expected)                                                    \
    do {                                                                               \
        VrpStatus got_ = (call);                                                       \
        if (got_ != (expected)) {                                                      \
            char msg_[1024] = "";                                                      \
            vrp_last_error((ctx), msg_, sizeof msg_, NULL);                            \
            fprintf(stderr, "%s:%d: %s returned %s, expected %s: %s\n", __FILE__,      \
                    __LINE__, #call, vrp_status_name(got_), vrp_status_name(expected), \
                    msg_);                                                             \
            exit(1);                                                                   \
        }                                                                              \
    } while (0)
#define OK(ctx, call) EXPECT(ctx, call, VRP_STATUS_OK)

#endif
