/* Timing shared by the peer benches: batches of iterations, the median of the batch means
 * (what criterion reports as its median), and the result as one JSON line on stdout. */
#ifndef TPM_PEERS_TIMING_H
#define TPM_PEERS_TIMING_H

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static inline double peers_now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int peers_cmp(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

#define PEERS_SAMPLES 100

/* Median, min and max of PEERS_SAMPLES batch means, ns per iteration. */
struct peers_result {
  double median_ns, min_ns, max_ns;
  long iterations_per_sample;
};

static inline void peers_print(const char *id, const char *peer, struct peers_result r) {
  printf("{\"id\": \"%s\", \"peer\": \"%s\", \"median_ns\": %.3f, \"min_ns\": %.3f, "
         "\"max_ns\": %.3f, \"samples\": %d, \"iterations_per_sample\": %ld}\n",
         id, peer, r.median_ns, r.min_ns, r.max_ns, PEERS_SAMPLES, r.iterations_per_sample);
}

static inline struct peers_result peers_summarise(double *means) {
  struct peers_result r;
  qsort(means, PEERS_SAMPLES, sizeof means[0], peers_cmp);
  r.median_ns = 0.5 * (means[PEERS_SAMPLES / 2 - 1] + means[PEERS_SAMPLES / 2]);
  r.min_ns = means[0];
  r.max_ns = means[PEERS_SAMPLES - 1];
  r.iterations_per_sample = 0;
  return r;
}

/* Runs BODY (a statement) for WARMUP_S seconds, sizes the batches so that PEERS_SAMPLES of them
 * take about MEASURE_S seconds, measures, and stores the result in RESULT. */
#define PEERS_MEASURE(RESULT, WARMUP_S, MEASURE_S, BODY)                                    \
  do {                                                                                      \
    double peers_t0_ = peers_now_ns();                                                      \
    long peers_warm_ = 0;                                                                   \
    while (peers_now_ns() - peers_t0_ < (WARMUP_S) * 1e9) {                                 \
      BODY;                                                                                 \
      peers_warm_++;                                                                        \
    }                                                                                       \
    double peers_per_ = ((WARMUP_S) * 1e9) / (double)(peers_warm_ ? peers_warm_ : 1);       \
    long peers_batch_ = (long)((MEASURE_S) * 1e9 / PEERS_SAMPLES / peers_per_);             \
    if (peers_batch_ < 1) peers_batch_ = 1;                                                 \
    double peers_means_[PEERS_SAMPLES];                                                     \
    for (int peers_s_ = 0; peers_s_ < PEERS_SAMPLES; peers_s_++) {                          \
      double peers_a_ = peers_now_ns();                                                     \
      for (long peers_i_ = 0; peers_i_ < peers_batch_; peers_i_++) {                        \
        BODY;                                                                               \
      }                                                                                     \
      peers_means_[peers_s_] = (peers_now_ns() - peers_a_) / (double)peers_batch_;          \
    }                                                                                       \
    (RESULT) = peers_summarise(peers_means_);                                               \
    (RESULT).iterations_per_sample = peers_batch_;                                          \
  } while (0)

#endif
