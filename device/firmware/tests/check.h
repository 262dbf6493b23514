/* A minimal test harness: CHECK counts, and reports every failure with its line. */
#ifndef CHECK_H
#define CHECK_H

#include <stdio.h>

static int checks_run, checks_failed;

#define CHECK(cond, ...)                                                              \
    do {                                                                              \
        checks_run++;                                                                 \
        if (!(cond)) {                                                                \
            checks_failed++;                                                          \
            printf("FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond);                    \
            printf(__VA_ARGS__);                                                      \
            printf("\n");                                                             \
        }                                                                             \
    } while (0)

#define CHECK_EQ(a, b, ctx)                                                           \
    CHECK((long long)(a) == (long long)(b), "%s: %lld != %lld", ctx, (long long)(a),  \
          (long long)(b))

static int check_summary(const char *name)
{
    printf("%s: %d checks, %d failed\n", name, checks_run, checks_failed);
    return checks_failed ? 1 : (checks_run ? 0 : 1); /* no check run is a failure too */
}

#endif
