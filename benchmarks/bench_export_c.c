/* bench_export_c.c: wmr_step of an exported controller, nanoseconds per call.
 *
 * Built by benchmarks/bench_export_c.py against an exported folder (-I DIR):
 * the controller is called once per control period (t = k WMR_PERIOD, as a
 * loop on the robot calls it) with the poses and velocities of the folder's
 * vectors.h, cycling, 10^6 calls in 1,000 batches of 1,000; prints the median, the
 * minimum and the mean of the per-call times of the batches, and a checksum
 * of the torques (so that the calls are not optimised away).
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "vectors.h"
#include "wmrtrack_controller.h"

#define BATCHES 1000
#define PER_BATCH 1000

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(void)
{
    static double per_call[BATCHES];
    wmr_controller c;
    double sum = 0.0, total = 0.0;
    long b, k, v = 0, n = 0;
    wmr_init(&c);
    for (b = 0; b < BATCHES; b++) {
        double t0 = now_ns();
        for (k = 0; k < PER_BATCH; k++) {
            const double *in = wmr_vectors[v];
            double tl, tr;
            wmr_step(&c, (double)n * WMR_PERIOD, in[1], in[2], in[3], in[4], in[5], &tl, &tr);
            sum += tl - tr;
            n++;
            if (++v == WMR_N_VECTORS) v = 0;
        }
        per_call[b] = (now_ns() - t0) / PER_BATCH;
        total += per_call[b];
    }
    qsort(per_call, BATCHES, sizeof per_call[0], cmp);
    printf("{\"median_ns\": %.2f, \"min_ns\": %.2f, \"mean_ns\": %.2f, \"calls\": %d, "
           "\"checksum\": %.17g}\n", per_call[BATCHES / 2], per_call[0], total / BATCHES,
           BATCHES * PER_BATCH, sum);
    return 0;
}
