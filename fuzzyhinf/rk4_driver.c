/* Fixed-step RK4 driver of fuzzyhinf (see fuzzyhinf/integrator.py).
 *
 * This file is appended to the C that CasADi generates for a closed loop, in
 * the same translation unit; integrator.py defines, before it,
 *
 *   FZH_NS      closed-loop state size
 *   FZH_NQ      length of the parameter column q (0: the stage has no q input)
 *   FZH_NSIG    number of output signals of the stage (0: none)
 *   FZH_NREF    length of the reference column (0: no reference function)
 *   FZH_STAGE   stage function  (t, s, p[, q]) -> (ds, guard[, signals])
 *   FZH_HELD    held update     (s, p) -> held'
 *   FZH_REF     reference       t -> (y_d, ..., y_d^(n))   (when FZH_NREF > 0)
 *   FZH_PROJECT_ON  1 when the step projection of spec §6 is applied after every step
 *   FZH_PROJECT step projection (s, q) -> s'                  (when FZH_PROJECT_ON)
 *
 * and the *_work size functions CasADi writes next to each of them.  Nothing
 * about the closed loop is written here: every right-hand side, signal and
 * guard comes from the generated functions.  The RK4 arithmetic repeats,
 * operation for operation, the CasADi step of integrator.rk4_step_sx, so that
 * the compiled and the virtual-machine runs give the same numbers (compiled
 * without FMA contraction).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define FZH_CAT(a, b) a##b
#define FZH_XCAT(a, b) FZH_CAT(a, b)

typedef struct {
  const casadi_real** arg;
  casadi_real** res;
  casadi_int* iw;
  casadi_real* w;
  casadi_real* v;   /* 7 x FZH_NS scratch vectors of the RK4 step */
  casadi_real* sig; /* FZH_NSIG signals of one point */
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
#if FZH_NREF > 0
  fzh_need(FZH_XCAT(FZH_REF, _work), &na, &nr, &niw, &nw);
#endif
#if FZH_PROJECT_ON
  fzh_need(FZH_XCAT(FZH_PROJECT, _work), &na, &nr, &niw, &nw);
#endif
  m->arg = (const casadi_real**)malloc((size_t)(na + 1) * sizeof(casadi_real*));
  m->res = (casadi_real**)malloc((size_t)(nr + 1) * sizeof(casadi_real*));
  m->iw = (casadi_int*)malloc((size_t)(niw + 1) * sizeof(casadi_int));
  m->w = (casadi_real*)malloc((size_t)(nw + 1) * sizeof(casadi_real));
  m->v = (casadi_real*)malloc((size_t)(7 * FZH_NS + 1) * sizeof(casadi_real));
  m->sig = (casadi_real*)malloc((size_t)(FZH_NSIG + 1) * sizeof(casadi_real));
  if (m->arg && m->res && m->iw && m->w && m->v && m->sig) return 1;
  fzh_free(m);
  return 0;
}

/* ds (and the guard, and the signals when sig != 0) at (t, s, p, q) */
static int fzh_stage(fzh_mem* m, casadi_real t, const casadi_real* s, const casadi_real* p,
                     const casadi_real* q, casadi_real* ds, casadi_real* guard, casadi_real* sig) {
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
  return FZH_STAGE(m->arg, m->res, m->iw, m->w, 0);
}

/* RK4 over N steps from s0 at t0.
 *
 * nu, arrival : N entries (held over each step);  q : FZH_NQ entries
 * states      : (N+1) x FZH_NS, row k = s(t0 + k dt)  (row 0 = s0)
 * held        : N+1 entries (held[0] = held0)
 * guard       : N entries, smallest guard met at the four stages of step k
 * signals     : FZH_NSIG x (N+1) or NULL, column k = signals at (t_k, s_k, p_k)
 *               (one row per signal); column N is evaluated with nu[N],
 *               arrival[N] (N+1 entries then)
 * stop        : on return 1, the step k whose end state is non-finite or
 *               beyond bound, or whose guard is not > 0 (rows up to k+1 are set)
 *
 * Returns 0 when all steps ran, 1 when stopped (see stop), -1 when a
 * generated function failed, -2 when memory could not be allocated.
 */
CASADI_SYMBOL_EXPORT int fzh_rk4_run(casadi_int N, casadi_real t0, casadi_real dt, const casadi_real* s0,
                                     casadi_real held0, const casadi_real* nu, const casadi_real* arrival,
                                     const casadi_real* q, casadi_real bound, casadi_real* states,
                                     casadi_real* held, casadi_real* guard, casadi_real* signals,
                                     casadi_int* stop) {
  fzh_mem m;
  casadi_real *restrict k1, *restrict k2, *restrict k3, *restrict k4, *restrict tmp, *restrict acc,
      *restrict cur, p[3];
  casadi_real g1, g2, g3, g4, hnext;
  const casadi_real h2 = dt / 2, h6 = dt / 6;
  /* |s_i| <= limit fails for NaN, for ±inf and beyond the bound */
  const casadi_real limit = bound < 1.7976931348623157e308 ? bound : 1.7976931348623157e308;
  casadi_int k, i;
  int status = 0;
  if (!fzh_alloc(&m)) return -2;
  k1 = m.v;
  k2 = k1 + FZH_NS;
  k3 = k2 + FZH_NS;
  k4 = k3 + FZH_NS;
  tmp = k4 + FZH_NS;
  acc = tmp + FZH_NS;
  cur = acc + FZH_NS;
  memcpy(cur, s0, FZH_NS * sizeof(casadi_real));
  memcpy(states, s0, FZH_NS * sizeof(casadi_real));
  held[0] = held0;
  for (k = 0; k < N; ++k) {
    const casadi_real t = t0 + dt * (casadi_real)k;
    int bad;
    p[0] = nu[k];
    p[1] = arrival[k];
    p[2] = held[k];
    /* k1 (and the signals of grid point k) */
    if (fzh_stage(&m, t, cur, p, q, k1, &g1, signals ? m.sig : 0)) { status = -1; break; }
    if (signals) fzh_scatter(m.sig, signals, N + 1, k);
    for (i = 0; i < FZH_NS; ++i) tmp[i] = cur[i] + h2 * k1[i];
    if (fzh_stage(&m, h2 + t, tmp, p, q, k2, &g2, 0)) { status = -1; break; }
    for (i = 0; i < FZH_NS; ++i) {
      acc[i] = k1[i] + 2. * k2[i];
      tmp[i] = cur[i] + h2 * k2[i];
    }
    if (fzh_stage(&m, h2 + t, tmp, p, q, k3, &g3, 0)) { status = -1; break; }
    for (i = 0; i < FZH_NS; ++i) {
      acc[i] = acc[i] + 2. * k3[i];
      tmp[i] = cur[i] + dt * k3[i];
    }
    if (fzh_stage(&m, dt + t, tmp, p, q, k4, &g4, 0)) { status = -1; break; }
    m.arg[0] = cur;
    m.arg[1] = p;
    m.res[0] = &hnext;
    if (FZH_HELD(m.arg, m.res, m.iw, m.w, 0)) { status = -1; break; }
#if FZH_PROJECT_ON
    /* the step projection of spec §6 on the RK4 result (tmp is free here) */
    for (i = 0; i < FZH_NS; ++i) tmp[i] = cur[i] + h6 * (acc[i] + k4[i]);
    m.arg[0] = tmp;
    m.arg[1] = q;
    m.res[0] = cur;
    if (FZH_PROJECT(m.arg, m.res, m.iw, m.w, 0)) { status = -1; break; }
#else
    for (i = 0; i < FZH_NS; ++i) cur[i] = cur[i] + h6 * (acc[i] + k4[i]);
#endif
    memcpy(states + (k + 1) * FZH_NS, cur, FZH_NS * sizeof(casadi_real));
    held[k + 1] = hnext;
    guard[k] = fmin(fmin(g1, g2), fmin(g3, g4));
    bad = !(guard[k] > 0);
    for (i = 0; i < FZH_NS; ++i) bad |= !(fabs(cur[i]) <= limit);
    if (bad) {
      *stop = k;
      status = 1;
      break;
    }
  }
#if FZH_NSIG > 0
  if (status == 0 && signals) {
    const casadi_real t = t0 + dt * (casadi_real)N;
    p[0] = nu[N];
    p[1] = arrival[N];
    p[2] = held[N];
    if (fzh_stage(&m, t, cur, p, q, k1, &g1, m.sig))
      status = -1;
    else
      fzh_scatter(m.sig, signals, N + 1, N);
  }
#endif
  fzh_free(&m);
  return status;
}

/* The stage outputs at N given points: ds (N x FZH_NS, or NULL), guard (N, or
 * NULL) and the signals (FZH_NSIG x N, one row per signal, or NULL); t (N), states (N x FZH_NS),
 * p (N x 3) row-major.  Returns 0, or -1 / -2 as fzh_rk4_run. */
CASADI_SYMBOL_EXPORT int fzh_stage_points(casadi_int N, const casadi_real* t, const casadi_real* states,
                                          const casadi_real* p, const casadi_real* q, casadi_real* ds,
                                          casadi_real* guard, casadi_real* signals) {
  fzh_mem m;
  casadi_real g_k;
  casadi_int k;
  int status = 0;
  if (!fzh_alloc(&m)) return -2;
  for (k = 0; k < N; ++k) {
    if (fzh_stage(&m, t[k], states + k * FZH_NS, p + 3 * k, q, ds ? ds + k * FZH_NS : m.v,
                  guard ? guard + k : &g_k, signals ? m.sig : 0)) {
      status = -1;
      break;
    }
    if (signals) fzh_scatter(m.sig, signals, N, k);
  }
  fzh_free(&m);
  return status;
}

#if FZH_NREF > 0
/* The reference column at N times: out (N x FZH_NREF) row-major. */
CASADI_SYMBOL_EXPORT int fzh_reference_points(casadi_int N, const casadi_real* t, casadi_real* out) {
  fzh_mem m;
  casadi_int k;
  int status = 0;
  if (!fzh_alloc(&m)) return -2;
  for (k = 0; k < N; ++k) {
    m.arg[0] = t + k;
    m.res[0] = out + k * FZH_NREF;
    if (FZH_REF(m.arg, m.res, m.iw, m.w, 0)) {
      status = -1;
      break;
    }
  }
  fzh_free(&m);
  return status;
}
#endif
