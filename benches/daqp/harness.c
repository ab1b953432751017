/* DAQP on colift's fig5 QPs (see run.sh): reads the flat file convert.py writes, solves
 * the QPs in run order in one warm-started workspace (each step: the new f and upper
 * bounds, daqp_update_ldp, daqp_solve), and prints median and worst time per step (each
 * step's median over the passes; the first step of a pass is solved cold) and the largest
 * |z_0 - z_0 colift| (z_0 = the first input's pre-stabilized part, so this is |U_0 - U_0|).
 * The soft rows' weights are given per row with daqp_set_soft_weights, which takes them in
 * the scale of the original problem (settings.w_soft and settings.rho_soft are in DAQP's
 * normalized formulation, each row divided by its norm, so a uniform w_soft there is a
 * different L1 weight on every row: the 50 N mismatch of the first version).
 * Usage: harness FILE PASSES PRIMAL_TOL RHO_SOFT */
#include "api.h"
#include "utils.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

static int cmp(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

static void read_doubles(FILE *f, double *v, size_t n) {
  if (fread(v, sizeof(double), n, f) != n) { fprintf(stderr, "short file\n"); exit(1); }
}

int main(int argc, char **argv) {
  if (argc != 5) { fprintf(stderr, "usage: harness FILE PASSES PRIMAL_TOL RHO_SOFT\n"); return 2; }
  FILE *in = fopen(argv[1], "rb");
  if (!in) { perror(argv[1]); return 2; }
  int passes = atoi(argv[2]);
  double hdr[4];
  read_doubles(in, hdr, 4);
  int n = (int)hdr[0], m = (int)hdr[1], steps = (int)hdr[2], nu = (int)hdr[3];
  double *H = malloc(sizeof(double) * n * n), *A = malloc(sizeof(double) * m * n);
  double *w = malloc(sizeof(double) * m);
  double *F = malloc(sizeof(double) * steps * n), *B = malloc(sizeof(double) * steps * m);
  double *Z = malloc(sizeof(double) * steps * nu);
  read_doubles(in, H, (size_t)n * n);
  read_doubles(in, A, (size_t)m * n);
  read_doubles(in, w, m);
  for (int k = 0; k < steps; k++) {
    read_doubles(in, F + (size_t)k * n, n);
    read_doubles(in, B + (size_t)k * m, m);
    read_doubles(in, Z + (size_t)k * nu, nu);
  }
  fclose(in);
  double *f = malloc(sizeof(double) * n), *bu = malloc(sizeof(double) * m);
  double *bl = malloc(sizeof(double) * m);
  int *sense = calloc(m, sizeof(int));
  /* Per-row soft weights in the original scale: w s + s^2 / (2 rho) per violated side (DAQP's
   * rho is a reciprocal weight: a large rho is nearly the exact L1 penalty colift solves). */
  double *wu = calloc(m, sizeof(double)), *rhou = calloc(m, sizeof(double));
  double rho = atof(argv[4]);
  for (int i = 0; i < m; i++) {
    bl[i] = -DAQP_INF;
    if (isfinite(w[i])) { sense[i] = DAQP_SOFT; wu[i] = w[i]; rhou[i] = rho; }
  }
  double *t = malloc(sizeof(double) * steps * passes);
  double worst_dz = 0;
  int not_solved = 0, iters_max = 0;
  for (int pass = 0; pass < passes; pass++) {
    memcpy(f, F, sizeof(double) * n);
    memcpy(bu, B, sizeof(double) * m);
    DAQPProblem qp = {0};
    qp.n = n; qp.m = m; qp.ms = 0; qp.H = H; qp.f = f; qp.A = A;
    qp.bupper = bu; qp.blower = bl; qp.sense = sense;
    DAQPSettings s;
    daqp_default_settings(&s);
    s.primal_tol = atof(argv[3]);
    DAQPWorkspace work;
    memset(&work, 0, sizeof work);
    work.settings = &s;
    if (setup_daqp(&qp, &work, NULL) < 0) { fprintf(stderr, "setup failed\n"); return 1; }
    if (!daqp_set_soft_weights(&work, rhou, rhou, wu, wu)) {
      fprintf(stderr, "DAQP built without individual soft weights\n");
      return 1;
    }
    DAQPResult res;
    double *x = malloc(sizeof(double) * n), *lam = malloc(sizeof(double) * m);
    res.x = x; res.lam = lam;
    for (int k = 0; k < steps; k++) {
      memcpy(f, F + (size_t)k * n, sizeof(double) * n);
      memcpy(bu, B + (size_t)k * m, sizeof(double) * m);
      double t0 = now();
      daqp_update_ldp(DAQP_UPDATE_v | DAQP_UPDATE_d, &work, &qp);
      daqp_solve(&res, &work);
      t[(size_t)k * passes + pass] = now() - t0;
      if (pass == 0) {
        if (res.exitflag <= 0) not_solved++;
        if (res.iter > iters_max) iters_max = res.iter;
        for (int j = 0; j < nu; j++) {
          double dz = fabs(x[j] - Z[(size_t)k * nu + j]);
          if (!(dz <= worst_dz)) worst_dz = dz;
        }
      }
    }
    work.settings = NULL;
    free_daqp_workspace(&work);
    free_daqp_ldp(&work);
    free(x); free(lam);
  }
  double *med = malloc(sizeof(double) * steps);
  for (int k = 0; k < steps; k++) {
    qsort(t + (size_t)k * passes, passes, sizeof(double), cmp);
    med[k] = t[(size_t)k * passes + passes / 2];
  }
  double cold = med[0];
  qsort(med, steps, sizeof(double), cmp);
  printf("daqp primal_tol %s rho_soft %s: %d QPs x %d passes: median %.2f us, p99 %.2f us, "
         "worst %.2f us, cold first %.2f us; max |U0 - U0_colift| %.1e N; not solved %d; "
         "most iterations %d\n",
         argv[3], argv[4], steps, passes, 1e6 * med[steps / 2],
         1e6 * med[(int)((steps - 1) * 0.99 + 0.5)], 1e6 * med[steps - 1], 1e6 * cold,
         worst_dz, not_solved, iters_max);
  return 0;
}
