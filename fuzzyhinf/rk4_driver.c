/* Fixed-step RK4 driver of fuzzyhinf (see fuzzyhinf/integrator.py).
 *
 * This file is appended to the C that CasADi generates for a closed loop, in
 * the same translation unit; integrator.py defines, before it,
 *
 *   FZH_NS      closed-loop state size
 *   FZH_NQ      length of the parameter column q (0: the stage has no q input)
 *   FZH_NSIG    number of output signals of the stage (0: none)
 *   FZH_STAGE   stage function  (t, s, p[, q]) -> (ds, guard[, signals])
 *   FZH_HELD    held update     (s, p) -> held'
 *   FZH_PROJECT_ON  1 when the step projection of spec §6 is applied after every step
 *   FZH_PROJECT step projection (s, q) -> s'                  (when FZH_PROJECT_ON)
 *   FZH_NP      length of the step input p = (nu, arrival, held[, delayed actuator values])
 *   FZH_SAMPLE_Q  RK4 steps per sample period of a sampled-data controller (spec §14; 0: continuous)
 *   FZH_SAMPLE  sample update   (t, s, p, q) -> (s', held'), applied before every step k with
 *               k % FZH_SAMPLE_Q == 0 (and at the last grid point when N % FZH_SAMPLE_Q == 0)
 *   FZH_DELAY_Q input delay of case J in steps (0: none); the stage then has one more output,
 *               the FZH_NA actuator values of the stage, and reads the values of the same stage
 *               FZH_DELAY_Q steps earlier in p[3..] (a ring buffer of 4 FZH_DELAY_Q FZH_NA values)
 *   FZH_NA      actuator values per stage (m + 1)
 *   FZH_DELAY_INIT  (s, q) -> the actuator values the plant sees before t = tau (u(0) held)
 *
 * and the *_work size functions CasADi writes next to each of them.  Nothing
 * about the closed loop is written here: every right-hand side, signal and
 * guard comes from the generated functions.  The RK4 arithmetic repeats,
 * operation for operation, the CasADi step of integrator.rk4_step_sx, so that
 * the compiled and the virtual-machine runs give the same numbers (compiled
 * without FMA contraction).
 */
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#ifdef FZH_NPYRANDOM
/* NumPy's C distributions (numpy/random/lib/libnpyrandom.a, linked into the library): the functions
 * behind Generator.standard_normal and Generator.random, on a bit generator's bitgen_t */
struct bitgen;
extern void random_standard_normal_fill(struct bitgen* state, intptr_t cnt, double* out);
extern void random_standard_uniform_fill(struct bitgen* state, intptr_t cnt, double* out);
#endif

#ifndef FZH_NP
#define FZH_NP 3
#endif
#ifndef FZH_SAMPLE_Q
#define FZH_SAMPLE_Q 0
#endif
#ifndef FZH_DELAY_Q
#define FZH_DELAY_Q 0
#endif
#if FZH_DELAY_Q > 0
#define FZH_RING (4 * FZH_DELAY_Q * FZH_NA)
#else
#undef FZH_NA
#define FZH_NA 0
#define FZH_RING 0
#endif

#define FZH_NMETRICS 8 /* outputs of fzh_metrics */
#ifdef FZH_LANES
#define FZH_BLOCK FZH_L /* runs a batch thread claims at a time, at most */
#define FZH_LANE_MIN 3  /* fewer runs than this go one at a time */
#else
#define FZH_BLOCK 1
#endif

#define FZH_CAT(a, b) a##b
#define FZH_XCAT(a, b) FZH_CAT(a, b)

typedef struct {
  const casadi_real** arg;
  casadi_real** res;
  casadi_int* iw;
  casadi_real* w;
  casadi_real* v;   /* 7 x FZH_NS scratch vectors of the RK4 step */
  casadi_real* sig; /* FZH_NSIG signals of one point */
  casadi_real* ring; /* FZH_RING actuator values of the last FZH_DELAY_Q steps (case J) */
  casadi_real* act;  /* 4 x FZH_NA actuator values of the current step's stages */
} fzh_mem;

/* signal j of point k goes to out[j * stride + k] (one contiguous row per signal) */
static void fzh_scatter(const casadi_real* sig, casadi_real* out, casadi_int stride, casadi_int k) {
  casadi_int j;
  for (j = 0; j < FZH_NSIG; ++j) out[j * stride + k] = sig[j];
}

static void fzh_free(fzh_mem* m) {
  free(m->arg);
  free(m->res);
  free(m->iw);
  free(m->w);
  free(m->v);
  free(m->sig);
  free(m->ring);
  free(m->act);
}

/* raise (na, nr, niw, nw) to the work sizes one generated function reports */
static void fzh_need(int (*work)(casadi_int*, casadi_int*, casadi_int*, casadi_int*), casadi_int* na,
                     casadi_int* nr, casadi_int* niw, casadi_int* nw) {
  casadi_int a = 0, r = 0, i = 0, w = 0;
  work(&a, &r, &i, &w);
  if (a > *na) *na = a;
  if (r > *nr) *nr = r;
  if (i > *niw) *niw = i;
  if (w > *nw) *nw = w;
}

/* work memory for every generated function; on failure everything is freed and 0 returned */
static int fzh_alloc(fzh_mem* m) {
  casadi_int na = 0, nr = 0, niw = 0, nw = 0;
  fzh_need(FZH_XCAT(FZH_STAGE, _work), &na, &nr, &niw, &nw);
  fzh_need(FZH_XCAT(FZH_HELD, _work), &na, &nr, &niw, &nw);
#if FZH_PROJECT_ON
  fzh_need(FZH_XCAT(FZH_PROJECT, _work), &na, &nr, &niw, &nw);
#endif
#if FZH_SAMPLE_Q > 0
  fzh_need(FZH_XCAT(FZH_SAMPLE, _work), &na, &nr, &niw, &nw);
#endif
#if FZH_DELAY_Q > 0
  fzh_need(FZH_XCAT(FZH_DELAY_INIT, _work), &na, &nr, &niw, &nw);
#endif
#ifdef FZH_REFERENCE
  fzh_need(FZH_XCAT(FZH_REFERENCE, _work), &na, &nr, &niw, &nw);
#endif
  m->arg = (const casadi_real**)malloc((size_t)(na + 1) * sizeof(casadi_real*));
  m->res = (casadi_real**)malloc((size_t)(nr + 1) * sizeof(casadi_real*));
  m->iw = (casadi_int*)malloc((size_t)(niw + 1) * sizeof(casadi_int));
  m->w = (casadi_real*)malloc((size_t)(nw + 1) * sizeof(casadi_real));
  m->v = (casadi_real*)malloc((size_t)(7 * FZH_NS + 1) * sizeof(casadi_real));
  m->sig = (casadi_real*)malloc((size_t)(FZH_NSIG + 1) * sizeof(casadi_real));
  m->ring = (casadi_real*)malloc((size_t)(FZH_RING + 1) * sizeof(casadi_real));
  m->act = (casadi_real*)malloc((size_t)(4 * FZH_NA + 1) * sizeof(casadi_real));
  if (m->arg && m->res && m->iw && m->w && m->v && m->sig && m->ring && m->act) return 1;
  fzh_free(m);
  return 0;
}

/* ds (and the guard, and the signals when sig != 0, and the actuator values when act != 0)
 * at (t, s, p, q) */
static int fzh_stage(fzh_mem* m, casadi_real t, const casadi_real* s, const casadi_real* p,
                     const casadi_real* q, casadi_real* ds, casadi_real* guard, casadi_real* sig,
                     casadi_real* act) {
  m->arg[0] = &t;
  m->arg[1] = s;
  m->arg[2] = p;
#if FZH_NQ > 0
  m->arg[3] = q;
#else
  (void)q;
#endif
  m->res[0] = ds;
  m->res[1] = guard;
#if FZH_NSIG > 0
  m->res[2] = sig;
#else
  (void)sig;
#endif
#if FZH_DELAY_Q > 0
  m->res[FZH_NSIG > 0 ? 3 : 2] = act;
#else
  (void)act;
#endif
  return FZH_STAGE(m->arg, m->res, m->iw, m->w, 0);
}

/* p[3..] = the actuator values of stage j of step k - FZH_DELAY_Q (case J; nothing without a delay) */
static void fzh_delayed(const fzh_mem* m, casadi_int k, int j, casadi_real* p) {
#if FZH_DELAY_Q > 0
  memcpy(p + 3, m->ring + (k % FZH_DELAY_Q) * 4 * FZH_NA + j * FZH_NA, FZH_NA * sizeof(casadi_real));
#else
  (void)m;
  (void)k;
  (void)j;
  (void)p;
#endif
}

/* case J: every ring entry = the actuator values of the initial state s0 held (u(0), zero derivatives) */
static int fzh_delay_init(fzh_mem* m, const casadi_real* s0, const casadi_real* q) {
#if FZH_DELAY_Q > 0
  casadi_int i;
  m->arg[0] = s0;
  m->arg[1] = q;
  m->res[0] = m->act;
  if (FZH_DELAY_INIT(m->arg, m->res, m->iw, m->w, 0)) return -1;
  for (i = 0; i < 4 * FZH_DELAY_Q; ++i) memcpy(m->ring + i * FZH_NA, m->act, FZH_NA * sizeof(casadi_real));
#else
  (void)m;
  (void)s0;
  (void)q;
#endif
  return 0;
}

/* Spec §14: at a sample (k % FZH_SAMPLE_Q == 0) the controller reads y_m, y_d and its derivatives
 * and computes v_k; cur's held block and p[2] (the held measurement) are updated.  Returns 1 when
 * step k is a sample, 0 when not (or without sampling), -1 when the generated function failed. */
static int fzh_sample(fzh_mem* m, casadi_int k, casadi_real t, casadi_real* cur, casadi_real* p,
                      const casadi_real* q) {
#if FZH_SAMPLE_Q > 0
  casadi_real* out = m->v + 4 * FZH_NS; /* tmp of the RK4 step, free here */
  casadi_real held;
  if (k % FZH_SAMPLE_Q != 0) return 0;
  fzh_delayed(m, k, 0, p);
  m->arg[0] = &t;
  m->arg[1] = cur;
  m->arg[2] = p;
#if FZH_NQ > 0
  m->arg[3] = q;
#endif
  m->res[0] = out;
  m->res[1] = &held;
  if (FZH_SAMPLE(m->arg, m->res, m->iw, m->w, 0)) return -1;
  memcpy(cur, out, FZH_NS * sizeof(casadi_real));
  p[2] = held;
  return 1;
#else
  (void)m;
  (void)k;
  (void)t;
  (void)cur;
  (void)p;
  (void)q;
  return 0;
#endif
}

/* One RK4 step at t from cur, which it overwrites with the step's result
 * (after the step projection when FZH_PROJECT_ON); p = (nu_k, arrival_k,
 * held_k) is held over the step.  With sig != 0 the signals of the step's grid
 * point (from the first stage) go to sig.  *hnext is the held measurement after
 * the step, *guard the smallest guard met at the four stages.
 *
 * With an input delay (FZH_DELAY_Q > 0) p[3..] is set, stage by stage, to the
 * ring buffer's values of stage j of step k - FZH_DELAY_Q, which the step then
 * replaces by its own; a sample of step k (fzh_sample) comes before the call.
 *
 * This is the one RK4 step of the driver (fzh_rk4_run and fzh_rk4_batch both
 * call it): the operations of integrator.rk4_step_sx in the same order.
 * Returns 0, 1 when the result is non-finite or beyond limit or the guard is
 * not > 0, -1 when a generated function failed.
 */
static int fzh_step(fzh_mem* m, casadi_int k, casadi_real t, casadi_real dt, casadi_real* cur,
                    casadi_real* p, const casadi_real* q, casadi_real limit, casadi_real* sig,
                    casadi_real* hnext, casadi_real* guard) {
  casadi_real *restrict k1 = m->v, *restrict k2 = k1 + FZH_NS, *restrict k3 = k2 + FZH_NS,
              *restrict k4 = k3 + FZH_NS, *restrict tmp = k4 + FZH_NS, *restrict acc = tmp + FZH_NS;
  casadi_real g1, g2, g3, g4;
  const casadi_real h2 = dt / 2, h6 = dt / 6;
  casadi_int i;
  int bad;
  casadi_real* act = FZH_DELAY_Q > 0 ? m->act : 0;
  fzh_delayed(m, k, 0, p);
  if (fzh_stage(m, t, cur, p, q, k1, &g1, sig, act)) return -1;
  for (i = 0; i < FZH_NS; ++i) tmp[i] = cur[i] + h2 * k1[i];
  fzh_delayed(m, k, 1, p);
  if (fzh_stage(m, h2 + t, tmp, p, q, k2, &g2, 0, act ? act + FZH_NA : 0)) return -1;
  for (i = 0; i < FZH_NS; ++i) {
    acc[i] = k1[i] + 2. * k2[i];
    tmp[i] = cur[i] + h2 * k2[i];
  }
  fzh_delayed(m, k, 2, p);
  if (fzh_stage(m, h2 + t, tmp, p, q, k3, &g3, 0, act ? act + 2 * FZH_NA : 0)) return -1;
  for (i = 0; i < FZH_NS; ++i) {
    acc[i] = acc[i] + 2. * k3[i];
    tmp[i] = cur[i] + dt * k3[i];
  }
  fzh_delayed(m, k, 3, p);
  if (fzh_stage(m, dt + t, tmp, p, q, k4, &g4, 0, act ? act + 3 * FZH_NA : 0)) return -1;
#if FZH_DELAY_Q > 0
  /* this step's stages replace those of step k - FZH_DELAY_Q, read above */
  memcpy(m->ring + (k % FZH_DELAY_Q) * 4 * FZH_NA, m->act, 4 * FZH_NA * sizeof(casadi_real));
#endif
  m->arg[0] = cur;
  m->arg[1] = p;
  m->res[0] = hnext;
  if (FZH_HELD(m->arg, m->res, m->iw, m->w, 0)) return -1;
#if FZH_PROJECT_ON
  /* the step projection of spec §6 on the RK4 result (tmp is free here) */
  for (i = 0; i < FZH_NS; ++i) tmp[i] = cur[i] + h6 * (acc[i] + k4[i]);
  m->arg[0] = tmp;
  m->arg[1] = q;
  m->res[0] = cur;
  if (FZH_PROJECT(m->arg, m->res, m->iw, m->w, 0)) return -1;
#else
  for (i = 0; i < FZH_NS; ++i) cur[i] = cur[i] + h6 * (acc[i] + k4[i]);
#endif
  *guard = fmin(fmin(g1, g2), fmin(g3, g4));
  bad = !(*guard > 0);
  /* |s_i| <= limit fails for NaN, for ±inf and beyond the bound */
  for (i = 0; i < FZH_NS; ++i) bad |= !(fabs(cur[i]) <= limit);
  return bad;
}

/* ---- the metrics of spec §9 on the grid ------------------------------------------------------ */

/* Σ w_i², i < n, with NumPy's pairwise summation (pairwise_sum_DOUBLE in numpy/_core/src/umath/
 * loops_utils.h.src: blocks of at most 128 terms summed in 8 interleaved partial sums, halves split at
 * a multiple of 8): the same additions in the same order, so 0. + the result equals
 * numpy.sum(w**2) of a contiguous array bit for bit (tests/test_metrics_kernel.py checks it).
 * W(i) is the term w_i: fzh_pairwise_sq sums a_i², fzh_pairwise_sqdiff (a_i − b_i)². */
#define FZH_PAIRWISE(NAME, PARAMS, ARGS, W)                                                 \
  static casadi_real NAME PARAMS {                                                                  \
    casadi_int i;                                                                                   \
    casadi_real w;                                                                                  \
    if (n < 8) {                                                                                    \
      casadi_real res = 0.;                                                                         \
      for (i = 0; i < n; ++i) res += (w = W(i), w * w);                                             \
      return res;                                                                                   \
    }                                                                                               \
    if (n <= 128) {                                                                                 \
      casadi_real r0, r1, r2, r3, r4, r5, r6, r7, res;                                              \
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
FZH_PAIRWISE(fzh_pairwise_sq, (const casadi_real* a, casadi_int n), FZH_SQ_ARGS, FZH_SQ_TERM)
FZH_PAIRWISE(fzh_pairwise_sqdiff, (const casadi_real* a, const casadi_real* b, casadi_int n), FZH_SQDIFF_ARGS,
             FZH_SQDIFF_TERM)

/* max |a_i| (NaN when any a_i is NaN, as numpy.max): in 8 independent lanes (the maximum does not
 * depend on the order) that gcc can vectorise */
static casadi_real fzh_max_abs(const casadi_real* a, casadi_int n) {
  casadi_real m[8] = {0., 0., 0., 0., 0., 0., 0., 0.}, v, best = 0.;
  casadi_int i, j;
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
static void fzh_metrics(casadi_int n, casadi_real dt, const casadi_real* y, const casadi_real* yd,
                        const casadi_real* ehat1, const casadi_real* etilde1, const casadi_real* u,
                        const casadi_real* v, casadi_real* out) {
  casadi_int i = n;
  out[0] = (0. + fzh_pairwise_sqdiff(yd, y, n)) / (casadi_real)n;
  out[1] = (0. + fzh_pairwise_sq(ehat1, n)) / (casadi_real)n;
  out[2] = (0. + fzh_pairwise_sq(etilde1, n)) / (casadi_real)n;
  out[3] = dt * (0. + fzh_pairwise_sq(u, n));
  out[4] = dt * (0. + fzh_pairwise_sq(v, n));
  while (i > 0 && fabs(yd[i - 1] - y[i - 1]) <= 0.02 * fabs(yd[i - 1])) --i; /* i: first of the inside tail */
  out[5] = i == n ? NAN : dt * (casadi_real)i;
  out[6] = fzh_max_abs(u, n);
  out[7] = fzh_max_abs(v, n);
}

/* fzh_metrics of R runs: each argument (R x n, one run per row; ehat1, etilde1 the signals ê1 = y_d − x̂1
 * and ẽ1 = x̂1 − y), out R x FZH_NMETRICS.  Returns 0. */
CASADI_SYMBOL_EXPORT int fzh_grid_metrics(casadi_int R, casadi_int n, casadi_real dt, const casadi_real* y,
                                          const casadi_real* yd, const casadi_real* ehat1,
                                          const casadi_real* etilde1, const casadi_real* u,
                                          const casadi_real* v, casadi_real* out) {
  casadi_int r;
  for (r = 0; r < R; ++r)
    fzh_metrics(n, dt, y + r * n, yd + r * n, ehat1 + r * n, etilde1 + r * n, u + r * n, v + r * n,
                out + r * FZH_NMETRICS);
  return 0;
}

/* the largest finite bound: |s_i| <= it fails for NaN and ±inf only */
static casadi_real fzh_limit(casadi_real bound) {
  return bound < 1.7976931348623157e308 ? bound : 1.7976931348623157e308;
}

/* RK4 over N steps from s0 at t0.
 *
 * nu, arrival : N entries (held over each step);  q : FZH_NQ entries
 * states      : (N+1) x FZH_NS, row k = s(t0 + k dt)  (row 0 = s0; at a sample, the state after it)
 * held        : N+1 entries (held[0] = held0)
 * guard       : N entries, smallest guard met at the four stages of step k
 * signals     : FZH_NSIG x (N+1) or NULL, column k = signals at (t_k, s_k, p_k)
 *               (one row per signal); column N is evaluated with nu[N],
 *               arrival[N] (N+1 entries then)
 * stop        : on return 1, the step k whose end state is non-finite or
 *               beyond bound, or whose guard is not > 0 (rows up to k+1 are set)
 * metric_index, metrics : 6 indices into the signals (y, y_d, ê1, ẽ1, u, v) and FZH_NMETRICS outputs,
 *               or NULL: with them (and signals) fzh_metrics of the run, computed after its last point
 *               (set only on return 0)
 *
 * Returns 0 when all steps ran, 1 when stopped (see stop), -1 when a
 * generated function failed, -2 when memory could not be allocated.
 */
CASADI_SYMBOL_EXPORT int fzh_rk4_run(casadi_int N, casadi_real t0, casadi_real dt, const casadi_real* s0,
                                     casadi_real held0, const casadi_real* nu, const casadi_real* arrival,
                                     const casadi_real* q, casadi_real bound, casadi_real* states,
                                     casadi_real* held, casadi_real* guard, casadi_real* signals,
                                     casadi_int* stop, const casadi_int* metric_index, casadi_real* metrics) {
  fzh_mem m;
  casadi_real *cur, p[FZH_NP], hnext;
  const casadi_real limit = fzh_limit(bound);
  casadi_int k;
  int status = 0;
  if (!fzh_alloc(&m)) return -2;
  cur = m.v + 6 * FZH_NS;
  memcpy(cur, s0, FZH_NS * sizeof(casadi_real));
  memcpy(states, s0, FZH_NS * sizeof(casadi_real));
  held[0] = held0;
  if (fzh_delay_init(&m, s0, q)) status = -1;
  for (k = 0; k < N && status == 0; ++k) {
    int bad, sampled;
    p[0] = nu[k];
    p[1] = arrival[k];
    p[2] = held[k];
    sampled = fzh_sample(&m, k, t0 + dt * (casadi_real)k, cur, p, q);
    if (sampled < 0) { status = -1; break; }
    if (sampled) { /* row k is the state the step starts from, after the sample */
      memcpy(states + k * FZH_NS, cur, FZH_NS * sizeof(casadi_real));
      held[k] = p[2];
    }
    bad = fzh_step(&m, k, t0 + dt * (casadi_real)k, dt, cur, p, q, limit, signals ? m.sig : 0, &hnext,
                   guard + k);
    if (bad < 0) { status = -1; break; }
    if (signals) fzh_scatter(m.sig, signals, N + 1, k);
    memcpy(states + (k + 1) * FZH_NS, cur, FZH_NS * sizeof(casadi_real));
    held[k + 1] = hnext;
    if (bad) {
      *stop = k;
      status = 1;
      break;
    }
  }
  if (status == 0) { /* the last grid point: its sample, then its signals */
    int sampled;
    p[0] = nu[N];
    p[1] = arrival[N];
    p[2] = held[N];
    sampled = fzh_sample(&m, N, t0 + dt * (casadi_real)N, cur, p, q);
    if (sampled < 0) status = -1;
    if (sampled > 0) {
      memcpy(states + N * FZH_NS, cur, FZH_NS * sizeof(casadi_real));
      held[N] = p[2];
    }
#if FZH_NSIG > 0
    fzh_delayed(&m, N, 0, p);
    if (status == 0 && signals) {
      if (fzh_stage(&m, t0 + dt * (casadi_real)N, cur, p, q, m.v, &hnext /* unused guard */, m.sig, m.act))
        status = -1;
      else
        fzh_scatter(m.sig, signals, N + 1, N);
    }
    if (status == 0 && signals && metric_index) {
      const casadi_int n = N + 1;
      const casadi_int* j = metric_index;
      fzh_metrics(n, dt, signals + j[0] * n, signals + j[1] * n, signals + j[2] * n, signals + j[3] * n,
                  signals + j[4] * n, signals + j[5] * n, metrics);
    }
#endif
  }
  fzh_free(&m);
  return status;
}

/* ---- a batch of independent runs, threads over runs ---------------------------------------- */

/* The inputs and outputs of fzh_rk4_batch, shared by its threads (next under lock). */
typedef struct {
  casadi_int R, N, K;
  casadi_int input_stride; /* between the rows of nu and arrival: N + 1, or 0 (one row for all runs) */
  casadi_real t0, dt, limit;
  const casadi_real *s0, *held0, *nu, *arrival, *q;
  const casadi_int* signal_index;
  const casadi_int* metric_index; /* 6 signal indices (y, y_d, ê1, ẽ1, u, v) for fzh_metrics, or 0 */
  casadi_real *signals, *final_state, *last_guard;
  casadi_real* metrics; /* R x FZH_NMETRICS (when metric_index) */
  const int64_t* bitgen;     /* R addresses of bitgen_t: each run draws its own step inputs (or 0) */
  const casadi_real *sigma, *prob; /* R: σ of the noise, arrival probability (NaN: component absent) */
  int* status;
  casadi_int* stop_step;
  casadi_int next; /* the next run nobody has claimed */
  int lanes;          /* run blocks of runs in SIMD lanes (FZH_LANES compiled) */
  pthread_mutex_t lock;
} fzh_batch_job;

/* the K requested signals of run r's point k (from sig), or NaN (sig == 0), into their blocks, and
 * the metrics' six into the thread's scratch msig (6 x (N+1)) */
static void fzh_batch_put(const fzh_batch_job* b, casadi_real* msig, casadi_int r, casadi_int k,
                          const casadi_real* sig) {
  casadi_int j;
  if (b->K) {
    casadi_real* out = b->signals + r * (b->N + 1) + k;
    for (j = 0; j < b->K; ++j) out[j * b->R * (b->N + 1)] = sig ? sig[b->signal_index[j]] : NAN;
  }
  if (msig && sig)
    for (j = 0; j < 6; ++j) msig[j * (b->N + 1) + k] = sig[b->metric_index[j]];
}

/* run r's metrics from the scratch (all N + 1 points set), or NaN (a run that stopped or was skipped) */
static void fzh_batch_metrics(const fzh_batch_job* b, const casadi_real* msig, casadi_int r, int complete) {
  const casadi_int n = b->N + 1;
  casadi_int j;
  if (!b->metric_index) return;
  if (complete)
    fzh_metrics(n, b->dt, msig, msig + n, msig + 2 * n, msig + 3 * n, msig + 4 * n, msig + 5 * n,
                b->metrics + r * FZH_NMETRICS);
  else
    for (j = 0; j < FZH_NMETRICS; ++j) b->metrics[r * FZH_NMETRICS + j] = NAN;
}

/* the step inputs of run r: its rows of nu and arrival, or, with bit generators, drawn into buf (2 x (N+1))
 * as Scenario.sample draws them: N + 1 standard normal z, then with data loss N + 1 uniform u, from the
 * run's generator; nu = σ z (0 without noise), arrival = u < p ? 1 : 0 (1 without data loss) */
static void fzh_batch_inputs(const fzh_batch_job* b, casadi_int r, casadi_real* buf, const casadi_real** nu,
                             const casadi_real** arrival) {
#ifdef FZH_NPYRANDOM
  if (b->bitgen) {
    const casadi_int n = b->N + 1;
    const casadi_real sigma = b->sigma[r], prob = b->prob[r];
    struct bitgen* g = (struct bitgen*)(intptr_t)b->bitgen[r];
    casadi_real *z = buf, *a = buf + n;
    casadi_int k;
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

/* run r of the batch, exactly the steps of fzh_rk4_run (without keeping the trajectory); dbuf: the
 * thread's buffer for drawn step inputs */
static void fzh_batch_one(fzh_mem* m, casadi_real* msig, casadi_real* dbuf, const fzh_batch_job* b,
                          casadi_int r) {
  const casadi_int N = b->N, K = b->K + (msig != 0); /* K > 0: the stage's signals are needed */
  const casadi_real *nu, *arrival, *q = FZH_NQ > 0 ? b->q + r * FZH_NQ : 0;
  casadi_real *cur = m->v + 6 * FZH_NS, p[FZH_NP], held = b->held0[r], hnext, g = NAN;
  casadi_int k = 0, nan_from;
  int status = 0;
  fzh_batch_inputs(b, r, dbuf, &nu, &arrival);
  memcpy(cur, b->s0 + r * FZH_NS, FZH_NS * sizeof(casadi_real));
  if (fzh_delay_init(m, cur, q)) status = -1;
  for (; k < N && status == 0; ++k) {
    int bad;
    p[0] = nu[k];
    p[1] = arrival[k];
    p[2] = held;
    if (fzh_sample(m, k, b->t0 + b->dt * (casadi_real)k, cur, p, q) < 0) { status = -1; break; }
    bad = fzh_step(m, k, b->t0 + b->dt * (casadi_real)k, b->dt, cur, p, q, b->limit, K ? m->sig : 0, &hnext,
                   &g);
    if (bad < 0) { status = -1; break; }
    if (K) fzh_batch_put(b, msig, r, k, m->sig);
    held = hnext;
    if (bad) {
      status = 1;
      b->stop_step[r] = k;
      break;
    }
  }
  nan_from = status == 1 ? k + 1 : k; /* the stop step's point is set, a failed step's is not */
  if (status == 0) { /* the last grid point: its sample (as fzh_rk4_run), then its signals */
    p[0] = nu[N];
    p[1] = arrival[N];
    p[2] = held;
    if (fzh_sample(m, N, b->t0 + b->dt * (casadi_real)N, cur, p, q) < 0) status = -1;
    fzh_delayed(m, N, 0, p);
    if (status == 0 && K) {
      if (fzh_stage(m, b->t0 + b->dt * (casadi_real)N, cur, p, q, m->v, &hnext /* unused guard */, m->sig,
                    m->act))
        status = -1;
      else
        fzh_batch_put(b, msig, r, N, m->sig);
    }
    if (K) nan_from = status == 0 ? N + 1 : N;
  }
  for (k = nan_from; b->K && k <= N; ++k) fzh_batch_put(b, 0, r, k, 0);
  fzh_batch_metrics(b, msig, r, status == 0 && nan_from == N + 1);
  memcpy(b->final_state + r * FZH_NS, cur, FZH_NS * sizeof(casadi_real));
  b->last_guard[r] = g;
  b->status[r] = status;
}

#ifdef FZH_LANES
/* ---- blocks of FZH_L runs in SIMD lanes ------------------------------------------------------
 *
 * integrator.py puts before this file, with fuzzyhinf.lanes.LANE_PRELUDE, the lane versions of the
 * stage (FZH_LSTAGE), the held update (FZH_LHELD) and the step projection (FZH_LPROJECT): every
 * operation of CasADi's scalar code on a vector of FZH_L doubles, one run per lane, so a lane's
 * numbers are its scalar run's to the last bit.  Only for loops without sampling and input delay. */

typedef struct {
  fzh_v* v;   /* 7 x FZH_NS: k1, k2, k3, k4, tmp, acc, cur */
  fzh_v* sig; /* FZH_NSIG + 1 */
  fzh_v* q;   /* FZH_NQ + 1 */
} fzh_lane_mem;

static int fzh_lane_alloc(fzh_lane_mem* m) {
  void *v = 0, *sig = 0, *q = 0;
  if (posix_memalign(&v, 64, (size_t)(7 * FZH_NS) * sizeof(fzh_v)) ||
      posix_memalign(&sig, 64, (size_t)(FZH_NSIG + 1) * sizeof(fzh_v)) ||
      posix_memalign(&q, 64, (size_t)(FZH_NQ + 1) * sizeof(fzh_v))) {
    free(v);
    free(sig);
    free(q);
    return 0;
  }
  m->v = (fzh_v*)v;
  m->sig = (fzh_v*)sig;
  m->q = (fzh_v*)q;
  return 1;
}

static void fzh_lane_free(fzh_lane_mem* m) {
  free(m->v);
  free(m->sig);
  free(m->q);
}

static void fzh_lane_stage(fzh_lane_mem* m, casadi_real t, const fzh_v* s, const fzh_v* p, fzh_v* ds,
                           fzh_v* guard, int with_signals) {
  const fzh_v tv = fzh_splat(t);
  const fzh_vm* arg[4];
  fzh_vm* res[3];
  arg[0] = (const fzh_vm*)&tv;
  arg[1] = (const fzh_vm*)s;
  arg[2] = (const fzh_vm*)p;
  arg[3] = (const fzh_vm*)m->q;
  res[0] = (fzh_vm*)ds;
  res[1] = (fzh_vm*)guard;
  res[2] = with_signals && FZH_NSIG > 0 ? (fzh_vm*)m->sig : 0;
  FZH_LSTAGE(arg, res);
}

/* fzh_step on every lane (its operations in the same order); bad[l] as fzh_step's return 1 */
static void fzh_lane_step(fzh_lane_mem* m, casadi_real t, casadi_real dt, const fzh_v* p, casadi_real limit,
                          int with_signals, fzh_v* hnext, fzh_v* guard, int* bad) {
  fzh_v *k1 = m->v, *k2 = k1 + FZH_NS, *k3 = k2 + FZH_NS, *k4 = k3 + FZH_NS, *tmp = k4 + FZH_NS,
        *acc = tmp + FZH_NS, *cur = acc + FZH_NS;
  fzh_v g1, g2, g3, g4;
  const casadi_real h2 = dt / 2, h6 = dt / 6;
  const fzh_v h2v = fzh_splat(h2), h6v = fzh_splat(h6), dtv = fzh_splat(dt), two = fzh_splat(2.);
  const fzh_vm* arg[2];
  fzh_vm* res[1];
  casadi_int i;
  int l;
  fzh_lane_stage(m, t, cur, p, k1, &g1, with_signals);
  for (i = 0; i < FZH_NS; ++i) tmp[i] = cur[i] + h2v * k1[i];
  fzh_lane_stage(m, h2 + t, tmp, p, k2, &g2, 0);
  for (i = 0; i < FZH_NS; ++i) {
    acc[i] = k1[i] + two * k2[i];
    tmp[i] = cur[i] + h2v * k2[i];
  }
  fzh_lane_stage(m, h2 + t, tmp, p, k3, &g3, 0);
  for (i = 0; i < FZH_NS; ++i) {
    acc[i] = acc[i] + two * k3[i];
    tmp[i] = cur[i] + dtv * k3[i];
  }
  fzh_lane_stage(m, dt + t, tmp, p, k4, &g4, 0);
  arg[0] = (const fzh_vm*)cur;
  arg[1] = (const fzh_vm*)p;
  res[0] = (fzh_vm*)hnext;
  FZH_LHELD(arg, res);
#if FZH_PROJECT_ON
  for (i = 0; i < FZH_NS; ++i) tmp[i] = cur[i] + h6v * (acc[i] + k4[i]);
  arg[0] = (const fzh_vm*)tmp;
  arg[1] = (const fzh_vm*)m->q;
  res[0] = (fzh_vm*)cur;
  FZH_LPROJECT(arg, res);
#else
  for (i = 0; i < FZH_NS; ++i) cur[i] = cur[i] + h6v * (acc[i] + k4[i]);
#endif
  for (l = 0; l < FZH_L; ++l) {
    (*guard)[l] = fmin(fmin(g1[l], g2[l]), fmin(g3[l], g4[l]));
    bad[l] = !((*guard)[l] > 0);
  }
  for (i = 0; i < FZH_NS; ++i)
    for (l = 0; l < FZH_L; ++l) bad[l] |= !(fabs(cur[i][l]) <= limit);
}

/* lane l of the block takes over what lane from holds (a stopped run's lane then repeats a live one) */
static void fzh_lane_copy(fzh_lane_mem* m, fzh_v* p, const casadi_real** nu, const casadi_real** ar, int l,
                          int from) {
  fzh_v* cur = m->v + 6 * FZH_NS;
  casadi_int i;
  for (i = 0; i < FZH_NS; ++i) cur[i][l] = cur[i][from];
  for (i = 0; i < FZH_NQ; ++i) m->q[i][l] = m->q[i][from];
  p[2][l] = p[2][from];
  nu[l] = nu[from];
  ar[l] = ar[from];
}

/* the signals (and metric scratch) of lane l's run r at point k, from the lanes' signals */
static void fzh_lane_put(const fzh_batch_job* b, const fzh_lane_mem* m, casadi_real* msig, casadi_int r,
                         casadi_int k, int l) {
  casadi_real sig[FZH_NSIG + 1];
  casadi_int j;
  for (j = 0; j < FZH_NSIG; ++j) sig[j] = m->sig[j][l];
  fzh_batch_put(b, msig, r, k, sig);
}

/* after a block: NaN signals after each stopped run's stop step, the metrics, final states and guards of
 * the runs that ran all steps (a stopped run's were set when it stopped) */
static void fzh_lane_finish(const fzh_lane_mem* m, casadi_real* msig, const fzh_batch_job* b,
                            const casadi_int* runs, int nl, const int* live, const casadi_int* nan_from,
                            const fzh_v* g, int want) {
  const casadi_int N = b->N, n6 = 6 * (N + 1);
  const fzh_v* cur = m->v + 6 * FZH_NS;
  casadi_int i, k;
  int l;
  for (l = 0; l < nl; ++l) {
    const casadi_int r = runs[l];
    for (k = nan_from[l]; b->K && k <= N; ++k) fzh_batch_put(b, 0, r, k, 0);
    fzh_batch_metrics(b, msig ? msig + l * n6 : 0, r, live[l] && want);
    if (!live[l]) continue;
    for (i = 0; i < FZH_NS; ++i) b->final_state[r * FZH_NS + i] = cur[i][l];
    b->last_guard[r] = (*g)[l];
    b->status[r] = 0;
  }
}

/* runs[0..nl-1] (2 <= nl <= FZH_L, all to be run) as one block: what fzh_batch_one does for each;
 * msig holds FZH_L scratches of 6 x (N+1) (or is 0), dbuf FZH_L buffers of drawn inputs (or is 0) */
static void fzh_lane_block(fzh_lane_mem* m, casadi_real* msig, casadi_real* dbuf, const fzh_batch_job* b,
                           const casadi_int* runs, int nl) {
  const casadi_int N = b->N, n6 = 6 * (N + 1);
  const int want = b->K > 0 || msig != 0;
  fzh_v p[FZH_NP], hnext, g = fzh_splat(NAN), *cur = m->v + 6 * FZH_NS;
  const casadi_real *nu[FZH_L], *ar[FZH_L];
  casadi_int i, k, nan_from[FZH_L];
  int l, bad[FZH_L], live[FZH_L], source[FZH_L], n_live = nl, stopped;
  for (l = 0; l < FZH_L; ++l) { /* lanes beyond nl repeat lane 0 */
    const casadi_int r = runs[l < nl ? l : 0];
    for (i = 0; i < FZH_NS; ++i) cur[i][l] = b->s0[r * FZH_NS + i];
    for (i = 0; i < FZH_NQ; ++i) m->q[i][l] = b->q[r * FZH_NQ + i];
    p[2][l] = b->held0[r];
    if (l < nl)
      fzh_batch_inputs(b, r, dbuf ? dbuf + l * 2 * (N + 1) : 0, nu + l, ar + l);
    else { /* (drawing again would advance run 0's generator) */
      nu[l] = nu[0];
      ar[l] = ar[0];
    }
    live[l] = l < nl;
    source[l] = l < nl ? l : 0; /* the lane whose numbers lane l computes */
    nan_from[l] = N + 1;
  }
  for (k = 0; k < N && n_live > 0; ++k) {
    for (l = 0; l < FZH_L; ++l) {
      p[0][l] = nu[l][k];
      p[1][l] = ar[l][k];
    }
    fzh_lane_step(m, b->t0 + b->dt * (casadi_real)k, b->dt, p, b->limit, want, &hnext, &g, bad);
    for (l = stopped = 0; l < nl; ++l) {
      if (!live[l]) continue;
      if (want) fzh_lane_put(b, m, msig ? msig + l * n6 : 0, runs[l], k, l);
      if (!bad[l]) continue;
      stopped = 1;
      b->status[runs[l]] = 1;
      b->stop_step[runs[l]] = k;
      for (i = 0; i < FZH_NS; ++i) b->final_state[runs[l] * FZH_NS + i] = cur[i][l];
      b->last_guard[runs[l]] = g[l];
      live[l] = 0;
      nan_from[l] = k + 1;
      --n_live;
    }
    for (l = 0; l < FZH_L; ++l) p[2][l] = hnext[l];
    for (l = 0; stopped && n_live > 0 && l < FZH_L; ++l) /* lanes of stopped runs repeat a live run */
      if (!live[source[l]]) {
        int from = 0;
        while (!live[from]) ++from;
        fzh_lane_copy(m, p, nu, ar, l, from);
        source[l] = from;
      }
  }
  if (n_live > 0 && want) { /* the last grid point's signals */
    for (l = 0; l < FZH_L; ++l) {
      p[0][l] = nu[l][N];
      p[1][l] = ar[l][N];
    }
    fzh_lane_stage(m, b->t0 + b->dt * (casadi_real)N, cur, p, m->v, &hnext /* unused guard */, 1);
    for (l = 0; l < nl; ++l)
      if (live[l]) fzh_lane_put(b, m, msig ? msig + l * n6 : 0, runs[l], N, l);
  }
  fzh_lane_finish(m, msig, b, runs, nl, live, nan_from, &g, want);
}
#endif

/* runs claimed together: up to FZH_L with lanes, else one; returns how many were put in runs (0: none
 * left) */
static casadi_int fzh_batch_claim_block(fzh_batch_job* b, casadi_int* runs) {
  casadi_int c = 0, want = 1;
  pthread_mutex_lock(&b->lock);
#ifdef FZH_LANES
  if (b->lanes) want = FZH_L;
#endif
  while (c < want && b->next < b->R) runs[c++] = b->next++;
  pthread_mutex_unlock(&b->lock);
  return c;
}

/* the outputs of a run that is skipped (status != 0 on entry): NaN signals and metrics, final state s0 */
static void fzh_batch_skip(const fzh_batch_job* b, casadi_int r) {
  casadi_int k;
  for (k = 0; b->K && k <= b->N; ++k) fzh_batch_put(b, 0, r, k, 0);
  fzh_batch_metrics(b, 0, r, 0);
  memcpy(b->final_state + r * FZH_NS, b->s0 + r * FZH_NS, FZH_NS * sizeof(casadi_real));
}

/* one thread: its own work memory (and metric scratch, draw buffers), blocks of runs claimed one after the
 * other; a thread that cannot allocate them leaves the runs to the others */
static void* fzh_batch_worker(void* arg) {
  fzh_batch_job* b = (fzh_batch_job*)arg;
  fzh_mem m;
  casadi_real *msig = 0, *dbuf = 0;
  casadi_int runs[FZH_BLOCK], todo[FZH_BLOCK], c, i, n;
  const int have_m = fzh_alloc(&m);
  int ok = have_m;
#ifdef FZH_LANES
  fzh_lane_mem lm;
  const int have_lanes = ok && b->lanes && fzh_lane_alloc(&lm);
  if (b->lanes && !have_lanes) ok = 0;
#endif
  if (ok && b->metric_index)
    ok = (msig = (casadi_real*)malloc((size_t)(FZH_BLOCK * 6 * (b->N + 1)) * sizeof(casadi_real))) != 0;
  if (ok && b->bitgen)
    ok = (dbuf = (casadi_real*)malloc((size_t)(FZH_BLOCK * 2 * (b->N + 1)) * sizeof(casadi_real))) != 0;
  while (ok && (c = fzh_batch_claim_block(b, runs)) > 0) {
    for (i = n = 0; i < c; ++i) {
      if (b->status[runs[i]] == 0)
        todo[n++] = runs[i];
      else
        fzh_batch_skip(b, runs[i]);
    }
#ifdef FZH_LANES
    if (n >= FZH_LANE_MIN) { /* a block costs about 2.7 single runs, however many lanes it fills */
      fzh_lane_block(&lm, msig, dbuf, b, todo, (int)n);
      continue;
    }
#endif
    for (i = 0; i < n; ++i) fzh_batch_one(&m, msig, dbuf, b, todo[i]);
  }
  free(msig);
  free(dbuf);
  if (have_m) fzh_free(&m);
#ifdef FZH_LANES
  if (have_lanes) fzh_lane_free(&lm);
#endif
  return 0;
}

/* R independent runs of N steps from t0, each the steps of fzh_rk4_run.
 *
 * s0 (R x FZH_NS), held0 (R), nu and arrival (R x (N+1), entry N read only
 * for the signals; with input_stride 0 one row of N+1 for every run, else input_stride = N+1),
 * q (R x FZH_NQ, or NULL when FZH_NQ = 0): row r is run r.
 * signal_index : K indices into the stage's FZH_NSIG signals
 * signals      : K x R x (N+1) (or NULL when K = 0): signals[j][r][k] =
 *                signal signal_index[j] of run r at grid point k (one
 *                contiguous R x (N+1) block per signal); NaN after the step
 *                at which a run stopped
 * metric_index : 6 indices into the signals (y, y_d, ê1, ẽ1, u, v), or NULL: with them each thread keeps
 *                its run's six on the grid (a 6 x (N+1) scratch) and writes fzh_metrics of every run
 *                that ran all N steps to metrics (R x FZH_NMETRICS; NaN for the others)
 * final_state  : R x FZH_NS, the state after the last step run (for a
 *                stopped run, the state at the end of its stop step)
 * last_guard   : R, the guard of the last step run (NaN when none ran)
 * status       : R; on entry 0 to run the run, anything else to skip it
 *                (kept; NaN signals, final state s0); on return 0 (all steps
 *                ran), 1 (stopped, see stop_step) or -1 (a generated
 *                function failed)
 * stop_step    : R; for status 1 the step as in fzh_rk4_run's stop
 * nthreads     : threads to use (the calling thread is one of them), at
 *                least 1, at most R
 * lanes        : nonzero: blocks of FZH_L runs in SIMD lanes (when compiled with FZH_LANES)
 * bitgen, sigma, prob : NULL, or R addresses of NumPy bitgen_t and R values each: run r then draws
 *                its step inputs itself (fzh_batch_inputs; nu and arrival are not read), in its thread
 *                (needs FZH_NPYRANDOM, else -3 is returned)
 *
 * Returns 0, or -2 when no thread could allocate its work memory (some runs
 * not run).
 */
CASADI_SYMBOL_EXPORT int fzh_rk4_batch(casadi_int R, casadi_int N, casadi_real t0, casadi_real dt,
                                       const casadi_real* s0, const casadi_real* held0, const casadi_real* nu,
                                       const casadi_real* arrival, casadi_int input_stride, const casadi_real* q,
                                       casadi_real bound, const casadi_int* signal_index, casadi_int K, casadi_real* signals,
                                       const casadi_int* metric_index, casadi_real* metrics,
                                       casadi_real* final_state, casadi_real* last_guard, int* status,
                                       casadi_int* stop_step, casadi_int nthreads, int lanes, const int64_t* bitgen,
                                       const casadi_real* sigma, const casadi_real* prob) {
  fzh_batch_job b;
  pthread_t* threads;
  casadi_int i, started = 0;
  b.R = R;
  b.N = N;
  b.K = K;
  b.t0 = t0;
  b.dt = dt;
  b.limit = fzh_limit(bound);
  b.s0 = s0;
  b.held0 = held0;
  b.nu = nu;
  b.arrival = arrival;
  b.input_stride = input_stride;
  b.q = q;
  b.signal_index = signal_index;
  b.signals = signals;
  b.metric_index = metric_index;
  b.metrics = metrics;
#ifdef FZH_NPYRANDOM
  b.bitgen = bitgen;
#else
  b.bitgen = 0;
  if (bitgen) return -3; /* no NumPy distributions in this library */
#endif
  b.sigma = sigma;
  b.prob = prob;
  b.final_state = final_state;
  b.last_guard = last_guard;
  b.status = status;
  b.stop_step = stop_step;
  b.next = 0;
  if (pthread_mutex_init(&b.lock, 0)) return -2;
  if (nthreads > R) nthreads = R;
  if (nthreads < 1) nthreads = 1;
#ifdef FZH_LANES
  b.lanes = lanes != 0;
#else
  b.lanes = 0;
  (void)lanes;
#endif
  threads = nthreads > 1 ? (pthread_t*)malloc((size_t)(nthreads - 1) * sizeof(pthread_t)) : 0;
  for (i = 0; threads && i < nthreads - 1; ++i) /* a thread that cannot start leaves its share to the others */
    if (pthread_create(threads + started, 0, fzh_batch_worker, &b) == 0) ++started;
  fzh_batch_worker(&b);
  for (i = 0; i < started; ++i) pthread_join(threads[i], 0);
  free(threads);
  pthread_mutex_destroy(&b.lock);
  return b.next < R ? -2 : 0;
}

/* The stage outputs at N given points: ds (N x FZH_NS, or NULL), guard (N, or
 * NULL) and the signals (FZH_NSIG x N, one row per signal, or NULL); t (N), states (N x FZH_NS),
 * p (N x FZH_NP) row-major.  Returns 0, or -1 / -2 as fzh_rk4_run. */
CASADI_SYMBOL_EXPORT int fzh_stage_points(casadi_int N, const casadi_real* t, const casadi_real* states,
                                          const casadi_real* p, const casadi_real* q, casadi_real* ds,
                                          casadi_real* guard, casadi_real* signals) {
  fzh_mem m;
  casadi_real g_k;
  casadi_int k;
  int status = 0;
  if (!fzh_alloc(&m)) return -2;
  for (k = 0; k < N; ++k) {
    if (fzh_stage(&m, t[k], states + k * FZH_NS, p + FZH_NP * k, q, ds ? ds + k * FZH_NS : m.v,
                  guard ? guard + k : &g_k, signals ? m.sig : 0, m.act)) {
      status = -1;
      break;
    }
    if (signals) fzh_scatter(m.sig, signals, N, k);
  }
  fzh_free(&m);
  return status;
}

#ifdef FZH_REFERENCE
/* (y_d, ..., y_d^(n)) at t_k = t0 + dt k, k = 0..N-1, into out (FZH_NR x N, one row per
 * derivative): the closed loop's reference Function (t, q) -> Y_d, the numbers it would give in
 * CasADi's virtual machine.  Returns 0, -1 when the generated function failed, -2 without memory. */
CASADI_SYMBOL_EXPORT int fzh_reference_grid(casadi_int N, casadi_real t0, casadi_real dt,
                                            const casadi_real* q, casadi_real* out) {
  fzh_mem m;
  casadi_real t, yd[FZH_NR];
  casadi_int k, i;
  int status = 0;
  if (!fzh_alloc(&m)) return -2;
  for (k = 0; k < N; ++k) {
    t = t0 + dt * (casadi_real)k;
    m.arg[0] = &t;
    m.arg[1] = q;
    m.res[0] = yd;
    if (FZH_REFERENCE(m.arg, m.res, m.iw, m.w, 0)) {
      status = -1;
      break;
    }
    for (i = 0; i < FZH_NR; ++i) out[i * N + k] = yd[i];
  }
  fzh_free(&m);
  return status;
}
#endif
