/* The interface between a generated model library and the engine's driver (fuzzyhinf/engine).
 *
 * A model library (fuzzyhinf.engine.cstep, one per closed-loop structure) exports
 * fzh_model_descriptor(), a pointer to a constant fzh_model; the driver (driver.c, compiled once)
 * calls its functions.  Every per-run value is an array: of one double for the scalar functions,
 * of FZH_LANES doubles (one lane per run) for the lane functions, whose arrays are entry-major
 * (entry j of lane l at [j * FZH_LANES + l]).  The generated functions cannot fail.
 */
#ifndef FZH_ABI_H
#define FZH_ABI_H

#define FZH_ABI 1
#define FZH_LANES 4

typedef struct {
  long long k;          /* the step's index: it starts at t_k = t0 + k dt */
  double t, h;          /* t_k (s) and dt (s) */
  const double* q;      /* the parameter column (nq entries) */
  double* s;            /* in: the state at t_k; out: the state the step starts from (after a sample) */
  double* s_next;       /* out: the state at t_{k+1} (step) */
  double* held;         /* in: the held measurement at t_k; out: after a sample */
  double* held_next;    /* out: after the step (step) */
  const double* nu;     /* the noise sample of step k */
  const double* arrival; /* 1.0 when step k's measurement arrives, else 0.0 */
  double* ring;         /* case J: the delay ring (ring entries), read and written */
  double* work;         /* work entries of scratch */
  double* sig;          /* NULL, or out: the nsig signals of grid point k */
  double* guard;        /* out: the smallest stage guard of the step (step) */
} fzh_step_io;

typedef struct {
  int abi;               /* FZH_ABI */
  int lanes;             /* 1 when the lane_* functions are set */
  long long ns, nq, nsig, np, nr; /* state, parameter, signal, stage input and reference sizes */
  long long ring, work, lane_work; /* entries of ring and of scratch (per run; per block of lanes) */
  long long sample_steps;          /* RK4 steps per sample period (0: continuous control) */
  void (*step)(fzh_step_io* io);   /* one step (fuzzyhinf.engine.step.closed_loop_step) */
  void (*point)(fzh_step_io* io);  /* grid point k without a step (fuzzyhinf.engine.step.grid_point) */
  void (*delay_init)(const double* s0, const double* q, double* ring); /* case J, before t = tau */
  void (*signals)(double t, const double* s, const double* p, const double* q, double* sig);
  void (*reference)(double t, const double* q, double* yd); /* (y_d, ..., y_d^(n)), nr entries */
  void (*lane_step)(fzh_step_io* io);
  void (*lane_point)(fzh_step_io* io);
  void (*lane_delay_init)(const double* s0, const double* q, double* ring);
} fzh_model;

#endif
