/* The engine's driver (fuzzyhinf/engine/native.py): loops over the steps of runs of a closed loop.
 *
 * Compiled once (not per closed loop) and loaded next to the model libraries; a model library
 * (fuzzyhinf/engine/cstep.py) holds all the arithmetic of a step, this file none: it loops over the
 * steps, calls the model's step and point functions (abi.h), keeps the trajectory or the requested
 * signals, checks for divergence, computes the metrics of docs/equations.md §9 (the one hand mirror of NumPy
 * here: its pairwise summation, pinned by tests/test_metrics_kernel.py), draws a run's noise and
 * arrivals with NumPy's own C distributions when asked (pinned by tests/test_batch.py), and runs
 * batches of runs on POSIX threads, blocks of FZH_LANES runs at a time in the model's lane functions.
 *
 * Every entry point takes one struct (fzh_job); the structs are declared in the header put in at the
 * @ABI@ mark below, generated with native.Job and native.ModelDescriptor from one table (abi.py).
 */
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#if defined(_WIN32)
#define FZH_API __declspec(dllexport)
#else
#define FZH_API __attribute__((visibility("default")))
#endif

#ifdef FZH_NPYRANDOM
/* NumPy's C distributions (numpy/random/lib/libnpyrandom.a, linked into this library): the functions
 * behind Generator.standard_normal and Generator.random, on a bit generator's bitgen_t */
struct bitgen;
extern void random_standard_normal_fill(struct bitgen* state, intptr_t cnt, double* out);
extern void random_standard_uniform_fill(struct bitgen* state, intptr_t cnt, double* out);
#endif

#define FZH_NMETRICS 8 /* outputs of fzh_metrics */
#define FZH_LANE_MIN 3 /* a block of lanes costs about as much as this many single runs */
#define FZH_BLOCK 32    /* grid points per block of a thread's signal ring */
#define L FZH_LANES

/* @ABI@ */
/* ---- the metrics of docs/equations.md §9 on the grid ------------------------------------------------------ */

/* Σ w_i², i < n, with NumPy's pairwise summation (pairwise_sum_DOUBLE in numpy/_core/src/umath/
 * loops_utils.h.src: blocks of at most 128 terms summed in 8 interleaved partial sums, halves split at
 * a multiple of 8): the same additions in the same order, so 0. + the result equals
 * numpy.sum(w**2) of a contiguous array bit for bit (tests/test_metrics_kernel.py checks it).
 * W(i) is the term w_i: fzh_pairwise_sq sums a_i², fzh_pairwise_sqdiff (a_i − b_i)². */
#define FZH_PAIRWISE(NAME, PARAMS, ARGS, W)                                                 \
  static double NAME PARAMS {                                                                  \
    long long i;                                                                                   \
    double w;                                                                                  \
    if (n < 8) {                                                                                    \
      double res = 0.;                                                                         \
      for (i = 0; i < n; ++i) res += (w = W(i), w * w);                                             \
      return res;                                                                                   \
    }                                                                                               \
    if (n <= 128) {                                                                                 \
      double r0, r1, r2, r3, r4, r5, r6, r7, res;                                              \
      r0 = (w = W(0), w * w); r1 = (w = W(1), w * w); r2 = (w = W(2), w * w); r3 = (w = W(3), w * w); \
      r4 = (w = W(4), w * w); r5 = (w = W(5), w * w); r6 = (w = W(6), w * w); r7 = (w = W(7), w * w); \
      for (i = 8; i < n - (n % 8); i += 8) {                                                        \
        r0 += (w = W(i), w * w); r1 += (w = W(i + 1), w * w);                                       \
        r2 += (w = W(i + 2), w * w); r3 += (w = W(i + 3), w * w);                                   \
        r4 += (w = W(i + 4), w * w); r5 += (w = W(i + 5), w * w);                                   \
        r6 += (w = W(i + 6), w * w); r7 += (w = W(i + 7), w * w);                                   \
      }                                                                                             \
      res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7));                                      \
      for (; i < n; ++i) res += (w = W(i), w * w);                                                  \
      return res;                                                                                   \
    }                                                                                               \
    i = n / 2;                                                                                      \
    i -= i % 8;                                                                                     \
    return NAME(ARGS(0, i)) + NAME(ARGS(i, n - i));                                                 \
  }
#define FZH_SQ_ARGS(from, count) a + (from), count
#define FZH_SQ_TERM(i) a[i]
#define FZH_SQDIFF_ARGS(from, count) a + (from), b + (from), count
#define FZH_SQDIFF_TERM(i) (a[i] - b[i])
FZH_PAIRWISE(fzh_pairwise_sq, (const double* a, long long n), FZH_SQ_ARGS, FZH_SQ_TERM)
FZH_PAIRWISE(fzh_pairwise_sqdiff, (const double* a, const double* b, long long n), FZH_SQDIFF_ARGS,
             FZH_SQDIFF_TERM)

/* max |a_i| (NaN when any a_i is NaN, as numpy.max): in 8 independent lanes (the maximum does not
 * depend on the order) that gcc can vectorise */
static double fzh_max_abs(const double* a, long long n) {
  double m[8] = {0., 0., 0., 0., 0., 0., 0., 0.}, v, best = 0.;
  long long i, j;
  int nan = 0;
  for (i = 0; i + 8 <= n; i += 8)
    for (j = 0; j < 8; ++j) {
      v = fabs(a[i + j]);
      nan |= v != v;
      m[j] = v > m[j] ? v : m[j];
    }
  for (; i < n; ++i) {
    v = fabs(a[i]);
    nan |= v != v;
    best = v > best ? v : best;
  }
  for (j = 0; j < 8; ++j) best = m[j] > best ? m[j] : best;
  return nan ? NAN : best;
}

/* The §9 metrics of one run from its n = N + 1 grid values (t_i = i dt) into out:
 *   out[0] MSE = mean((y_d − y)²)       out[1] MSEhat = mean(ê1²)    out[2] MSEtilde = mean(ẽ1²)
 *   out[3] J1 = dt Σ u²                 out[4] J2 = dt Σ v²
 *   out[5] Ts: the first t_i after which |y_d − y| <= 0.02 |y_d| at every later point (NaN when the
 *          last point is outside the band)
 *   out[6] max |u|, out[7] max |v|
 * Each equals what fuzzyhinf.metrics computes with NumPy from the same arrays, bit for bit. */
static void fzh_metrics(long long n, double dt, const double* y, const double* yd,
                        const double* ehat1, const double* etilde1, const double* u,
                        const double* v, double* out) {
  long long i = n;
  out[0] = (0. + fzh_pairwise_sqdiff(yd, y, n)) / (double)n;
  out[1] = (0. + fzh_pairwise_sq(ehat1, n)) / (double)n;
  out[2] = (0. + fzh_pairwise_sq(etilde1, n)) / (double)n;
  out[3] = dt * (0. + fzh_pairwise_sq(u, n));
  out[4] = dt * (0. + fzh_pairwise_sq(v, n));
  while (i > 0 && fabs(yd[i - 1] - y[i - 1]) <= 0.02 * fabs(yd[i - 1])) --i; /* i: first of the inside tail */
  out[5] = i == n ? NAN : dt * (double)i;
  out[6] = fzh_max_abs(u, n);
  out[7] = fzh_max_abs(v, n);
}

/* fzh_metrics of R runs: each argument (R x n, one run per row; ehat1, etilde1 the signals ê1 = y_d − x̂1
 * and ẽ1 = x̂1 − y), out R x FZH_NMETRICS.  Returns 0. */
FZH_API int fzh_grid_metrics(long long R, long long n, double dt, const double* y,
                                          const double* yd, const double* ehat1,
                                          const double* etilde1, const double* u,
                                          const double* v, double* out) {
  long long r;
  for (r = 0; r < R; ++r)
    fzh_metrics(n, dt, y + r * n, yd + r * n, ehat1 + r * n, etilde1 + r * n, u + r * n, v + r * n,
                out + r * FZH_NMETRICS);
  return 0;
}


/* ---- a job's outputs --------------------------------------------------------------------------- */

/* what the threads of one fzh_run share: the job, where the metrics find their six signals, the next run */
typedef struct {
  const fzh_job* job;
  long long kept[6]; /* metric signal j: its row among the kept signals, or -1 (then a thread's msig row j) */
  int own;           /* 1 when some metric signal is not kept (the threads keep it in msig) */
  long long next;    /* the next run nobody claimed (under lock) */
  pthread_mutex_t lock;
} fzh_shared;

/* the largest finite bound: |s_i| <= it fails for NaN and ±inf only */
static double fzh_limit(double bound) { return bound < 1.7976931348623157e308 ? bound : 1.7976931348623157e308; }

/* Signals stream: the model writes grid point k's signals as one contiguous row k % FZH_BLOCK of a
 * thread's ring (nsig x w doubles a row: w = 1, or FZH_LANES entry-major in the lane code); every
 * FZH_BLOCK points the block is transposed into the kept signal rows and the metric rows (each written
 * contiguously).  Points k0 .. k0 + count of run r, lane l of the ring: */
static void fzh_flush(const fzh_shared* sh, const double* ring, double* msig, long long r, int l, int w,
                      long long k0, long long count) {
  const fzh_job* b = sh->job;
  const long long n = b->steps + 1, row = b->model->nsig * w;
  long long j, i;
  for (j = 0; j < b->signal_count; ++j) {
    double* out = b->signals + (j * b->runs + r) * n + k0;
    const double* in = ring + b->signal_index[j] * w + l;
    for (i = 0; i < count; ++i) out[i] = in[i * row];
  }
  for (j = 0; msig && j < 6; ++j)
    if (sh->kept[j] < 0) {
      double* out = msig + j * n + k0;
      const double* in = ring + b->metric_index[j] * w + l;
      for (i = 0; i < count; ++i) out[i] = in[i * row];
    }
}

/* the trajectory's row k of run r: the kept state entries (a copy; none when the step wrote the row
 * in place) and the held measurement */
static void fzh_keep_state(const fzh_job* b, long long r, long long k, const double* s, long long stride,
                           double held) {
  const long long n = b->steps + 1;
  long long j;
  if (b->states && b->state_index) {
    double* row = b->states + (r * n + k) * b->state_count;
    for (j = 0; j < b->state_count; ++j) row[j] = s[b->state_index[j] * stride];
  }
  if (b->held) b->held[r * n + k] = held;
}

/* the end of run r: NaN signals after point `from`, its metrics (when it ran all steps), final state */
static void fzh_finish(const fzh_shared* sh, double* msig, long long r, long long from, int complete,
                       const double* s, long long stride, double guard, int status) {
  const fzh_job* b = sh->job;
  const long long n = b->steps + 1, ns = b->model->ns;
  long long k, j;
  for (j = 0; j < b->signal_count; ++j)
    for (k = from; k < n; ++k) b->signals[(j * b->runs + r) * n + k] = NAN;
  if (b->metric_index) {
    if (complete) {
      const double* row[6];
      for (j = 0; j < 6; ++j) row[j] = sh->kept[j] >= 0 ? b->signals + (sh->kept[j] * b->runs + r) * n : msig + j * n;
      fzh_metrics(n, b->dt, row[0], row[1], row[2], row[3], row[4], row[5], b->metrics + r * FZH_NMETRICS);
    } else {
      for (j = 0; j < FZH_NMETRICS; ++j) b->metrics[r * FZH_NMETRICS + j] = NAN;
    }
  }
  for (j = 0; j < ns; ++j) b->final_state[r * ns + j] = s[j * stride];
  b->last_guard[r] = guard;
  b->status[r] = status;
}

/* the step inputs of run r: its rows of nu and arrival, or drawn into buf (2 x (N+1)) as
 * Scenario.sample draws them: N + 1 standard normal z whenever anything is drawn, then with data loss
 * N + 1 uniform u, from the run's generator; nu = σ z (0 without noise), arrival = u < p (1 without) */
static void fzh_inputs(const fzh_job* b, long long r, double* buf, const double** nu, const double** arrival) {
#ifdef FZH_NPYRANDOM
  if (b->bitgen) {
    const long long n = b->steps + 1;
    const double sigma = b->sigma[r], prob = b->prob[r];
    struct bitgen* g = (struct bitgen*)(intptr_t)b->bitgen[r];
    double *z = buf, *a = buf + n;
    long long k;
    random_standard_normal_fill(g, (intptr_t)n, z);
    for (k = 0; k < n; ++k) z[k] = sigma == sigma ? sigma * z[k] : 0.;
    if (prob == prob) {
      random_standard_uniform_fill(g, (intptr_t)n, a);
      for (k = 0; k < n; ++k) a[k] = a[k] < prob ? 1. : 0.;
    } else {
      for (k = 0; k < n; ++k) a[k] = 1.;
    }
    *nu = z;
    *arrival = a;
    return;
  }
#endif
  (void)buf;
  *nu = b->nu + r * b->input_stride;
  *arrival = b->arrival + r * b->input_stride;
}

/* ---- one run at a time ------------------------------------------------------------------------ */

typedef struct {
  double *s, *s_next, *work, *ring, *sig, *msig, *draws; /* sig: the signal ring, FZH_BLOCK rows */
} fzh_mem;

static void* fzh_alloc(size_t count) { /* 64-byte aligned doubles (the lane code reads vectors) */
  void* p = 0;
  return posix_memalign(&p, 64, (count + 1) * sizeof(double) * L) ? 0 : p;
}

static void fzh_mem_free(fzh_mem* m) {
  free(m->s);
  free(m->s_next);
  free(m->work);
  free(m->ring);
  free(m->sig);
  free(m->msig);
  free(m->draws);
}

/* work memory of one thread (for one run, or L runs in lanes); 0 on failure (then nothing is held) */
static int fzh_mem_alloc(const fzh_shared* sh, fzh_mem* m) {
  const fzh_job* b = sh->job;
  const fzh_model* md = b->model;
  const long long n = b->steps + 1, work = md->work > md->lane_work ? md->work : md->lane_work;
  const int msig = b->metric_index && sh->own;
  memset(m, 0, sizeof *m);
  m->s = fzh_alloc(md->ns);
  m->s_next = fzh_alloc(md->ns);
  m->work = fzh_alloc(work);
  m->ring = fzh_alloc(md->ring);
  m->sig = fzh_alloc(FZH_BLOCK * md->nsig);
  m->msig = msig ? fzh_alloc(6 * n) : 0;
  m->draws = b->bitgen ? fzh_alloc(2 * n) : 0;
  if (m->s && m->s_next && m->work && m->ring && m->sig && (m->msig || !msig) && (m->draws || !b->bitgen))
    return 1;
  fzh_mem_free(m);
  return 0;
}

/* run r: N steps from s0 (keeping the trajectory when b->states), then its last grid point.  With every
 * state entry kept the step reads row k of the trajectory and writes row k + 1 (no copy). */
static void fzh_run_one(const fzh_shared* sh, fzh_mem* m, long long r) {
  const fzh_job* b = sh->job;
  const fzh_model* md = b->model;
  const long long N = b->steps, ns = md->ns, n = N + 1, nsig = md->nsig;
  const double limit = fzh_limit(b->bound), *nu, *arrival;
  const int want = b->signal_count > 0 || b->metric_index != 0;
  double* const rows = b->states && !b->state_index ? b->states + r * n * ns : 0;
  double held, held_next, guard = NAN, *s = rows ? rows : m->s, *s_next = m->s_next, *tmp;
  double* msig = m->msig;
  fzh_step_io io;
  long long k, i;
  int bad = 0;
  fzh_inputs(b, r, m->draws, &nu, &arrival);
  memcpy(s, b->s0 + r * ns, (size_t)ns * sizeof(double));
  held = b->held0[r];
  if (md->ring) md->delay_init(s, b->q + r * md->nq, m->ring);
  io.h = b->dt;
  io.q = b->q + r * md->nq;
  io.ring = m->ring;
  io.work = m->work;
  io.held = &held;
  io.held_next = &held_next;
  io.guard = &guard;
  for (k = 0; k < N; ++k) {
    if (rows) s = rows + k * ns, s_next = s + ns;
    io.k = k;
    io.t = b->t0 + b->dt * (double)k;
    io.s = s;
    io.s_next = s_next;
    io.nu = nu + k;
    io.arrival = arrival + k;
    io.sig = want ? m->sig + (k % FZH_BLOCK) * nsig : 0;
    md->step(&io);
    fzh_keep_state(b, r, k, s, 1, held); /* row k: the state the step started from (after its sample) */
    if (b->guards) b->guards[r * N + k] = guard;
    if (want && k % FZH_BLOCK == FZH_BLOCK - 1) fzh_flush(sh, m->sig, msig, r, 0, 1, k + 1 - FZH_BLOCK, FZH_BLOCK);
    bad = !(guard > 0);
    for (i = 0; i < ns; ++i) bad |= !(fabs(s_next[i]) <= limit);
    tmp = s, s = s_next, s_next = tmp;
    held = held_next;
    if (bad) break;
  }
  if (bad) {
    fzh_keep_state(b, r, k + 1, s, 1, held);
    b->stop_step[r] = k;
    if (want) fzh_flush(sh, m->sig, msig, r, 0, 1, k - k % FZH_BLOCK, k % FZH_BLOCK + 1);
    fzh_finish(sh, msig, r, k + 1, 0, s, 1, guard, 1);
    return;
  }
  io.k = N; /* the last grid point: its sample, then its signals */
  io.t = b->t0 + b->dt * (double)N;
  io.s = s;
  io.nu = nu + N;
  io.arrival = arrival + N;
  io.sig = want ? m->sig + (N % FZH_BLOCK) * nsig : 0;
  md->point(&io);
  fzh_keep_state(b, r, N, s, 1, held);
  if (want) fzh_flush(sh, m->sig, msig, r, 0, 1, N - N % FZH_BLOCK, N % FZH_BLOCK + 1);
  fzh_finish(sh, msig, r, n, 1, s, 1, guard, 0);
}

/* ---- blocks of runs in the model's lane functions ---------------------------------------------- */

/* lane l of a block takes over what lane from holds (a stopped run's lane then repeats a live run) */
static void fzh_lane_copy(const fzh_model* md, fzh_mem* m, double* q, double* held, const double** nu,
                          const double** arrival, int l, int from) {
  long long i;
  for (i = 0; i < md->ns; ++i) m->s[i * L + l] = m->s[i * L + from];
  for (i = 0; i < md->nq; ++i) q[i * L + l] = q[i * L + from];
  for (i = 0; i < md->ring; ++i) m->ring[i * L + l] = m->ring[i * L + from];
  held[l] = held[from];
  nu[l] = nu[from];
  arrival[l] = arrival[from];
}

/* runs[0..count) (FZH_LANE_MIN <= count <= L, all to be run) as one block: what fzh_run_one does for each
 * (no trajectory: batches keep signals only) */
static void fzh_run_lanes(const fzh_shared* sh, fzh_mem* m, double* q, const long long* runs, int count) {
  const fzh_job* b = sh->job;
  const fzh_model* md = b->model;
  const long long N = b->steps, ns = md->ns, n = N + 1, row = md->nsig * L;
  const double limit = fzh_limit(b->bound);
  const int want = b->signal_count > 0 || b->metric_index != 0;
  double held[L], held_next[L], guard[L], nuv[L], arv[L], *tmp, *msig[L];
  const double *nu[L], *arrival[L];
  long long k, i;
  int l, live[L], source[L], n_live = count;
  fzh_step_io io;
  for (l = 0; l < L; ++l) { /* lanes beyond count repeat lane 0 */
    const long long r = runs[l < count ? l : 0];
    for (i = 0; i < ns; ++i) m->s[i * L + l] = b->s0[r * ns + i];
    for (i = 0; i < md->nq; ++i) q[i * L + l] = b->q[r * md->nq + i];
    held[l] = b->held0[r];
    if (l < count) fzh_inputs(b, r, m->draws ? m->draws + l * 2 * n : 0, nu + l, arrival + l);
    else nu[l] = nu[0], arrival[l] = arrival[0]; /* (drawing again would advance run 0's generator) */
    live[l] = l < count;
    source[l] = l < count ? l : 0;
    msig[l] = m->msig ? m->msig + l * 6 * n : 0;
  }
  if (md->ring) md->lane_delay_init(m->s, q, m->ring);
  io.h = b->dt, io.q = q, io.ring = m->ring, io.work = m->work;
  io.held = held, io.held_next = held_next, io.guard = guard, io.nu = nuv, io.arrival = arv;
  for (k = 0; k <= N && n_live > 0; ++k) {
    int stopped = 0;
    io.k = k;
    io.t = b->t0 + b->dt * (double)k;
    io.s = m->s;
    io.s_next = m->s_next;
    io.sig = want ? m->sig + (k % FZH_BLOCK) * row : 0;
    for (l = 0; l < L; ++l) nuv[l] = nu[l][k], arv[l] = arrival[l][k];
    if (k == N) { /* the last grid point: its sample and signals */
      md->lane_point(&io);
      for (l = 0; l < count; ++l)
        if (live[l]) {
          if (want) fzh_flush(sh, m->sig, msig[l], runs[l], l, L, N - N % FZH_BLOCK, N % FZH_BLOCK + 1);
          fzh_finish(sh, msig[l], runs[l], n, 1, m->s + l, L, guard[l], 0);
        }
      break;
    }
    md->lane_step(&io);
    for (l = 0; l < count; ++l) {
      int bad;
      if (!live[l]) continue;
      bad = !(guard[l] > 0);
      for (i = 0; i < ns; ++i) bad |= !(fabs(m->s_next[i * L + l]) <= limit);
      if (!bad) continue;
      b->stop_step[runs[l]] = k;
      if (want) fzh_flush(sh, m->sig, msig[l], runs[l], l, L, k - k % FZH_BLOCK, k % FZH_BLOCK + 1);
      fzh_finish(sh, msig[l], runs[l], k + 1, 0, m->s_next + l, L, guard[l], 1);
      live[l] = 0;
      stopped = 1;
      --n_live;
    }
    if (want && k % FZH_BLOCK == FZH_BLOCK - 1)
      for (l = 0; l < count; ++l)
        if (live[l]) fzh_flush(sh, m->sig, msig[l], runs[l], l, L, k + 1 - FZH_BLOCK, FZH_BLOCK);
    tmp = m->s, m->s = m->s_next, m->s_next = tmp;
    for (l = 0; l < L; ++l) held[l] = held_next[l];
    for (l = 0; stopped && n_live > 0 && l < L; ++l) /* lanes of stopped runs repeat a live run */
      if (!live[source[l]]) {
        int from = 0;
        while (!live[from]) ++from;
        fzh_lane_copy(md, m, q, held, nu, arrival, l, from);
        source[l] = from;
      }
  }
}

/* ---- a batch: threads over runs ---------------------------------------------------------------- */

static long long fzh_claim(fzh_shared* sh, long long* runs, int want) {
  long long c = 0;
  pthread_mutex_lock(&sh->lock);
  while (c < want && sh->next < sh->job->runs) runs[c++] = sh->next++;
  pthread_mutex_unlock(&sh->lock);
  return c;
}

static void fzh_skip(const fzh_shared* sh, long long r) { /* a run not to be run: NaN signals, final state s0 */
  const fzh_job* b = sh->job;
  fzh_finish(sh, 0, r, 0, 0, b->s0 + r * b->model->ns, 1, NAN, b->status[r]);
}

/* one thread: its own memory, blocks of runs claimed one after the other */
static void* fzh_worker(void* arg) {
  fzh_shared* sh = (fzh_shared*)arg;
  const fzh_job* b = sh->job;
  const fzh_model* md = b->model;
  const int lanes = b->lanes && md->lanes && !b->states && !b->held && !b->guards;
  fzh_mem m;
  double* q = 0;
  long long runs[L], todo[L], c, i, count;
  if (!fzh_mem_alloc(sh, &m)) return 0; /* the other threads take the runs */
  if (lanes && !(q = fzh_alloc(md->nq))) {
    fzh_mem_free(&m);
    return 0;
  }
  while ((c = fzh_claim(sh, runs, lanes ? L : 1)) > 0) {
    for (i = count = 0; i < c; ++i) {
      if (b->status[runs[i]] == 0) todo[count++] = runs[i];
      else fzh_skip(sh, runs[i]);
    }
    if (count >= FZH_LANE_MIN) fzh_run_lanes(sh, &m, q, todo, (int)count);
    else for (i = 0; i < count; ++i) fzh_run_one(sh, &m, todo[i]);
  }
  free(q);
  fzh_mem_free(&m);
  return 0;
}

/* The runs of a job (see fzh_job).  Returns 0, -1 for a model of another ABI, -2 when no thread could
 * allocate its memory (runs left undone), -3 for draws without NumPy's distributions, -4 for a model of
 * another lane width. */
FZH_API int fzh_run(const fzh_job* b) {
  fzh_shared sh;
  pthread_t* threads;
  long long i, j, started = 0, nthreads = b->threads;
  if (b->model->abi != FZH_ABI) return -1;
  if (b->model->lane_width != FZH_LANES) return -4;
#ifndef FZH_NPYRANDOM
  if (b->bitgen) return -3;
#endif
  sh.job = b;
  sh.next = 0;
  sh.own = 0;
  for (j = 0; j < 6; ++j) { /* a metric signal that is kept is read from its row, else the thread keeps it */
    sh.kept[j] = -1;
    for (i = 0; b->metric_index && i < b->signal_count; ++i)
      if (b->signal_index[i] == b->metric_index[j]) sh.kept[j] = i;
    sh.own |= b->metric_index && sh.kept[j] < 0;
  }
  if (pthread_mutex_init(&sh.lock, 0)) return -2;
  if (nthreads > b->runs) nthreads = b->runs;
  if (nthreads < 1) nthreads = 1;
  threads = nthreads > 1 ? (pthread_t*)malloc((size_t)(nthreads - 1) * sizeof(pthread_t)) : 0;
  for (i = 0; threads && i < nthreads - 1; ++i) /* a thread that cannot start leaves its share to the others */
    if (pthread_create(threads + started, 0, fzh_worker, &sh) == 0) ++started;
  fzh_worker(&sh);
  for (i = 0; i < started; ++i) pthread_join(threads[i], 0);
  free(threads);
  pthread_mutex_destroy(&sh.lock);
  return sh.next < b->runs ? -2 : 0;
}

/* Whether this library draws with NumPy's distributions (fzh_job.bitgen). */
FZH_API int fzh_draws(void) {
#ifdef FZH_NPYRANDOM
  return 1;
#else
  return 0;
#endif
}

/* The model's signals at N points: t (N), states (N x ns), p (N x np), q (nq); out (nsig x N, one row per
 * signal).  Returns 0, -1 for a model of another ABI, -2 without memory. */
FZH_API int fzh_signals_at(const fzh_model* md, long long N, const double* t, const double* states,
                           const double* p, const double* q, double* out) {
  double* sig;
  long long k, j;
  if (md->abi != FZH_ABI) return -1;
  if (!(sig = (double*)malloc((size_t)(md->nsig + 1) * sizeof(double)))) return -2;
  for (k = 0; k < N; ++k) {
    md->signals(t[k], states + k * md->ns, p + k * md->np, q, sig);
    for (j = 0; j < md->nsig; ++j) out[j * N + k] = sig[j];
  }
  free(sig);
  return 0;
}

/* (y_d, ..., y_d^(n)) at t_k = t0 + k dt, k < N, into out (nr x N, one row per derivative): the
 * model's reference Function.  Returns 0, -1 without one (or for another ABI), -2 without memory. */
FZH_API int fzh_reference_grid(const fzh_model* md, long long N, double t0, double dt, const double* q,
                               double* out) {
  double* yd;
  long long k, i;
  if (md->abi != FZH_ABI || !md->reference) return -1;
  if (!(yd = (double*)malloc((size_t)(md->nr + 1) * sizeof(double)))) return -2;
  for (k = 0; k < N; ++k) {
    md->reference(t0 + dt * (double)k, q, yd);
    for (i = 0; i < md->nr; ++i) out[i * N + k] = yd[i];
  }
  free(yd);
  return 0;
}
