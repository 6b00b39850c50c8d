/* The engine's driver (fuzzyhinf/engine/native.py): loops over the steps of runs of a closed loop.
 *
 * Compiled once (not per closed loop) and loaded next to the model libraries; a model library
 * (fuzzyhinf/engine/cstep.py) holds all the arithmetic of a step, this file none: it loops over the
 * steps, calls the model's step and point functions (abi.h), keeps the trajectory or the requested
 * signals, checks for divergence, computes the metrics of spec §9 (the one hand mirror of NumPy
 * here: its pairwise summation, pinned by tests/test_metrics_kernel.py), draws a run's noise and
 * arrivals with NumPy's own C distributions when asked (pinned by tests/test_batch.py), and runs
 * batches of runs on POSIX threads, blocks of FZH_LANES runs at a time in the model's lane functions.
 *
 * Every entry point takes one struct (fzh_job, mirrored by native.Job).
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
#define L FZH_LANES

/* @ABI@ */
/* ---- the metrics of spec §9 on the grid ------------------------------------------------------ */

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


/* ---- the job: what every entry point reads and writes ------------------------------------------ */

typedef struct {
  const fzh_model* model;
  long long runs, steps;       /* R, N */
  double t0, dt, bound;        /* s, s; divergence bound on |s_i| */
  const double* s0;            /* R x ns */
  const double* held0;         /* R */
  const double* nu;            /* R x (N+1), or one row for all (input_stride 0): entry N read for the signals */
  const double* arrival;
  long long input_stride;      /* N + 1, or 0 */
  const double* q;             /* R x nq */
  const long long* signal_index; /* K indices into the model's signals: the ones kept */
  long long signal_count;      /* K */
  double* signals;             /* K x R x (N+1), or NULL: NaN after the step at which a run stopped */
  const long long* metric_index; /* 6 indices (y, y_d, ê1, ẽ1, u, v) into the signals, or NULL */
  double* metrics;             /* R x FZH_NMETRICS: fzh_metrics of the runs that ran all steps, else NaN */
  double* states;              /* R x (N+1) x ns, or NULL: the trajectory (row k after a sample at k) */
  double* held;                /* R x (N+1), or NULL: the held measurement at each grid point */
  double* guards;              /* R x N, or NULL: each step's smallest stage guard */
  double* final_state;         /* R x ns: after the last step run (for a stopped run, its stop step) */
  double* last_guard;          /* R: the guard of the last step run (NaN when none ran) */
  int* status;                 /* R: on entry 0 to run the run, else skip it; on return 0 (all steps ran),
                                  1 (stopped at stop_step: non-finite or beyond bound, or guard not > 0) */
  long long* stop_step;        /* R */
  long long threads;           /* threads to use, the calling one included (at most R) */
  int lanes;                   /* nonzero: blocks of runs in the model's lane functions (when it has them) */
  const int64_t* bitgen;       /* NULL, or R addresses of NumPy bitgen_t: run r draws its own nu, arrival */
  const double* sigma;         /* R: σ of the noise (NaN: no noise) */
  const double* prob;          /* R: arrival probability (NaN: no data loss) */
} fzh_job;

/* what the threads of one fzh_run share */
typedef struct {
  const fzh_job* job;
  long long next; /* the next run nobody claimed (under lock) */
  pthread_mutex_t lock;
} fzh_shared;

/* the largest finite bound: |s_i| <= it fails for NaN and ±inf only */
static double fzh_limit(double bound) { return bound < 1.7976931348623157e308 ? bound : 1.7976931348623157e308; }

/* what a run keeps of grid point k: the requested signals (NaN when sig is 0) and the metrics' six */
static void fzh_keep(const fzh_job* b, double* msig, long long r, long long k, const double* sig, long long stride) {
  const long long n = b->steps + 1;
  long long j;
  if (b->signal_count) {
    double* out = b->signals + r * n + k;
    for (j = 0; j < b->signal_count; ++j) out[j * b->runs * n] = sig ? sig[b->signal_index[j] * stride] : NAN;
  }
  if (msig && sig)
    for (j = 0; j < 6; ++j) msig[j * n + k] = sig[b->metric_index[j] * stride];
}

/* the end of run r: NaN signals after point `from`, its metrics (when it ran all steps), final state */
static void fzh_finish(const fzh_job* b, double* msig, long long r, long long from, int complete, const double* s,
                       long long stride, double guard, int status) {
  const long long n = b->steps + 1, ns = b->model->ns;
  long long k, j;
  for (k = from; b->signal_count && k < n; ++k) fzh_keep(b, 0, r, k, 0, 1);
  if (b->metric_index) {
    if (complete)
      fzh_metrics(n, b->dt, msig, msig + n, msig + 2 * n, msig + 3 * n, msig + 4 * n, msig + 5 * n,
                  b->metrics + r * FZH_NMETRICS);
    else
      for (j = 0; j < FZH_NMETRICS; ++j) b->metrics[r * FZH_NMETRICS + j] = NAN;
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
  double *s, *s_next, *work, *ring, *sig, *msig, *draws;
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
static int fzh_mem_alloc(const fzh_job* b, fzh_mem* m) {
  const fzh_model* md = b->model;
  const long long n = b->steps + 1, work = md->work > md->lane_work ? md->work : md->lane_work;
  memset(m, 0, sizeof *m);
  m->s = fzh_alloc(md->ns);
  m->s_next = fzh_alloc(md->ns);
  m->work = fzh_alloc(work);
  m->ring = fzh_alloc(md->ring);
  m->sig = fzh_alloc(md->nsig);
  m->msig = b->metric_index ? fzh_alloc(6 * n) : 0;
  m->draws = b->bitgen ? fzh_alloc(2 * n) : 0;
  if (m->s && m->s_next && m->work && m->ring && m->sig && (m->msig || !b->metric_index) &&
      (m->draws || !b->bitgen))
    return 1;
  fzh_mem_free(m);
  return 0;
}

/* run r: N steps from s0 (keeping the trajectory when b->states), then its last grid point */
static void fzh_run_one(const fzh_job* b, fzh_mem* m, long long r) {
  const fzh_model* md = b->model;
  const long long N = b->steps, ns = md->ns, n = N + 1;
  const double limit = fzh_limit(b->bound), *nu, *arrival;
  const int want = b->signal_count > 0 || b->metric_index != 0;
  double held, held_next, guard = NAN, *s = m->s, *s_next = m->s_next, *tmp;
  double* msig = (b->metric_index ? m->msig : 0);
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
    io.k = k;
    io.t = b->t0 + b->dt * (double)k;
    io.s = s;
    io.s_next = s_next;
    io.nu = nu + k;
    io.arrival = arrival + k;
    io.sig = want ? m->sig : 0;
    md->step(&io);
    if (b->states) { /* row k: the state the step started from (after its sample) */
      memcpy(b->states + (r * n + k) * ns, s, (size_t)ns * sizeof(double));
      b->held[r * n + k] = held;
      b->guards[r * N + k] = guard;
    }
    if (want) fzh_keep(b, msig, r, k, m->sig, 1);
    bad = !(guard > 0);
    for (i = 0; i < ns; ++i) bad |= !(fabs(s_next[i]) <= limit);
    tmp = s, s = s_next, s_next = tmp;
    held = held_next;
    if (bad) break;
  }
  if (bad) {
    if (b->states) {
      memcpy(b->states + (r * n + k + 1) * ns, s, (size_t)ns * sizeof(double));
      b->held[r * n + k + 1] = held;
    }
    b->stop_step[r] = k;
    fzh_finish(b, msig, r, k + 1, 0, s, 1, guard, 1);
    return;
  }
  io.k = N; /* the last grid point: its sample, then its signals */
  io.t = b->t0 + b->dt * (double)N;
  io.s = s;
  io.nu = nu + N;
  io.arrival = arrival + N;
  io.sig = want ? m->sig : 0;
  md->point(&io);
  if (b->states) {
    memcpy(b->states + (r * n + N) * ns, s, (size_t)ns * sizeof(double));
    b->held[r * n + N] = held;
  }
  if (want) fzh_keep(b, msig, r, N, m->sig, 1);
  fzh_finish(b, msig, r, n, 1, s, 1, guard, 0);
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

/* runs[0..count) (FZH_LANE_MIN <= count <= L, all to be run) as one block: what fzh_run_one does for each */
static void fzh_run_lanes(const fzh_job* b, fzh_mem* m, double* q, const long long* runs, int count) {
  const fzh_model* md = b->model;
  const long long N = b->steps, ns = md->ns, n = N + 1;
  const double limit = fzh_limit(b->bound);
  const int want = b->signal_count > 0 || b->metric_index != 0;
  double held[L], held_next[L], guard[L], nuv[L], arv[L], *tmp;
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
    io.sig = want ? m->sig : 0;
    for (l = 0; l < L; ++l) nuv[l] = nu[l][k], arv[l] = arrival[l][k];
    if (k == N) { /* the last grid point: its sample and signals */
      md->lane_point(&io);
      for (l = 0; l < count; ++l)
        if (live[l]) {
          if (want) fzh_keep(b, m->msig ? m->msig + l * 6 * n : 0, runs[l], N, m->sig + l, L);
          fzh_finish(b, m->msig ? m->msig + l * 6 * n : 0, runs[l], n, 1, m->s + l, L, guard[l], 0);
        }
      break;
    }
    md->lane_step(&io);
    for (l = 0; l < count; ++l) {
      int bad;
      if (!live[l]) continue;
      if (want) fzh_keep(b, m->msig ? m->msig + l * 6 * n : 0, runs[l], k, m->sig + l, L);
      bad = !(guard[l] > 0);
      for (i = 0; i < ns; ++i) bad |= !(fabs(m->s_next[i * L + l]) <= limit);
      if (!bad) continue;
      b->stop_step[runs[l]] = k;
      fzh_finish(b, 0, runs[l], k + 1, 0, m->s_next + l, L, guard[l], 1);
      live[l] = 0;
      stopped = 1;
      --n_live;
    }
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

static void fzh_skip(const fzh_job* b, long long r) { /* a run not to be run: NaN signals, final state s0 */
  fzh_finish(b, 0, r, 0, 0, b->s0 + r * b->model->ns, 1, NAN, b->status[r]);
}

/* one thread: its own memory, blocks of runs claimed one after the other */
static void* fzh_worker(void* arg) {
  fzh_shared* sh = (fzh_shared*)arg;
  const fzh_job* b = sh->job;
  const fzh_model* md = b->model;
  const int lanes = b->lanes && md->lanes;
  fzh_mem m;
  double* q = 0;
  long long runs[L], todo[L], c, i, count;
  if (!fzh_mem_alloc(b, &m)) return 0; /* the other threads take the runs */
  if (lanes && !(q = fzh_alloc(md->nq))) {
    fzh_mem_free(&m);
    return 0;
  }
  while ((c = fzh_claim(sh, runs, lanes ? L : 1)) > 0) {
    for (i = count = 0; i < c; ++i) {
      if (b->status[runs[i]] == 0) todo[count++] = runs[i];
      else fzh_skip(b, runs[i]);
    }
    if (count >= FZH_LANE_MIN) fzh_run_lanes(b, &m, q, todo, (int)count);
    else for (i = 0; i < count; ++i) fzh_run_one(b, &m, todo[i]);
  }
  free(q);
  fzh_mem_free(&m);
  return 0;
}

/* The runs of a job (see fzh_job).  Returns 0, -1 for a model of another ABI, -2 when no thread could
 * allocate its memory (runs left undone), -3 for draws without NumPy's distributions. */
FZH_API int fzh_run(const fzh_job* b) {
  fzh_shared sh;
  pthread_t* threads;
  long long i, started = 0, nthreads = b->threads;
  if (b->model->abi != FZH_ABI) return -1;
#ifndef FZH_NPYRANDOM
  if (b->bitgen) return -3;
#endif
  sh.job = b;
  sh.next = 0;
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
