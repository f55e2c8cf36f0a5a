/* IPOPT's runtime PARDISO interface (the pardiso-project.org >= 4 API that IPOPT loads from
 * the library named by its `pardisolib` option) implemented on Intel MKL PARDISO.
 *
 * Built by worker/ocp/pardiso.py with -DSTARTLAB_MKL_RT="<path of libmkl_rt>"; MKL is opened
 * privately (RTLD_LOCAL, its own pardiso/pardisoinit do not clash with ours) with its
 * sequential threading layer (the OpenMP layer's runtime is not installed: its licence bars
 * service use). What differs between the two APIs:
 * - pardisoinit: MKL takes (pt, mtype, iparm), no solver/dparm/error;
 * - pardiso: MKL has no dparm;
 * - iparm: MKL gets the values IPOPT's own MKL interface (IpPardisoMKLSolverInterface.cpp)
 *   sets, which are the ones its Basel interface passes here for ordering, overwrite-rhs,
 *   refinement steps, pivot perturbation (10^-12), scaling (2), weighted matching (the
 *   pardiso_matching_strategy) and Bunch-Kaufman pivoting (3); not Basel's processor count
 *   (MKL: reserved, 0) nor its iparm[29]; one-based indices. The outputs IPOPT reads
 *   (refinement steps, perturbed pivots, factor size, inertia: iparm[6], [13], [16], [17],
 *   [21], [22]) are copied back.
 */
#include <dlfcn.h>
#include <string.h>

typedef void (*mkl_init_t)(void *, const int *, int *);
typedef void (*mkl_pardiso_t)(void *, const int *, const int *, const int *, const int *,
                              const int *, const double *, const int *, const int *, int *,
                              const int *, int *, const int *, double *, double *, int *);
typedef int (*mkl_layer_t)(int);

#define MKL_THREADING_SEQUENTIAL 1

static mkl_init_t mkl_init;
static mkl_pardiso_t mkl_pardiso;

static int load(void) {
    if (mkl_pardiso) return 0;
    void *h = dlopen(STARTLAB_MKL_RT, RTLD_NOW | RTLD_LOCAL);
    if (!h) return -1;
    mkl_layer_t layer = (mkl_layer_t)dlsym(h, "MKL_Set_Threading_Layer");
    if (layer) layer(MKL_THREADING_SEQUENTIAL);
    mkl_init = (mkl_init_t)dlsym(h, "pardisoinit");
    mkl_pardiso = (mkl_pardiso_t)dlsym(h, "pardiso");
    return (mkl_init && mkl_pardiso) ? 0 : -1;
}

/* IPOPT checks these symbols: the new interface, and a library that reads OMP_NUM_THREADS */
void pardiso_ipopt_newinterface(void) {}
void pardiso_exist_parallel(void) {}

void pardisoinit(void *pt, const int *mtype, const int *solver, int *iparm, double *dparm,
                 int *error) {
    (void)solver;
    (void)dparm;
    if (load() != 0) { /* IPOPT reports a non-zero error as a PARDISO licence problem */
        *error = -10;
        return;
    }
    memset(pt, 0, 64 * sizeof(void *)); /* IPOPT zeroes 64 bytes only; MKL needs 64 pointers */
    int m[64] = {0};
    mkl_init(pt, mtype, m);
    memcpy(iparm, m, sizeof m);
    *error = 0;
}

void pardiso(void *pt, const int *maxfct, const int *mnum, const int *mtype, const int *phase,
             const int *n, const double *a, const int *ia, const int *ja, int *perm,
             const int *nrhs, int *iparm, const int *msglvl, double *b, double *x, int *error,
             double *dparm) {
    (void)dparm;
    int m[64] = {0};
    m[0] = 1;                  /* every value given below */
    m[1] = iparm[1];           /* fill-in ordering (IPOPT's pardiso_order; 2 = METIS) */
    m[5] = iparm[5];           /* the solution overwrites b */
    m[7] = iparm[7];           /* iterative refinement steps */
    m[9] = iparm[9];           /* pivot perturbation 10^-iparm[9] */
    m[10] = iparm[10];         /* scaling */
    m[12] = iparm[12];         /* weighted matching */
    m[20] = iparm[20];         /* Bunch-Kaufman pivoting */
    m[23] = 1;                 /* two-level factorisation, as IPOPT's MKL interface */
    m[34] = 0;                 /* one-based ia, ja (as IPOPT passes them) */
    mkl_pardiso(pt, maxfct, mnum, mtype, phase, n, a, ia, ja, perm, nrhs, m, msglvl, b, x, error);
    iparm[6] = m[6];
    iparm[13] = m[13];
    iparm[16] = m[16];
    iparm[17] = m[17];
    iparm[21] = m[21];
    iparm[22] = m[22];
}
