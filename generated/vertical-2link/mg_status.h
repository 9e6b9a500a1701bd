/* mg_status.h - status codes shared by every modelgen runtime.
 * Every call returns one of these; on any error the runtime's state and the caller's
 * outputs are left exactly as they were (the few documented exceptions are stated at
 * the function concerned). The codes are plain constants; mg_status_str, the only
 * function declared here, is defined in mg_linalg.c, so a program that calls it compiles
 * runtime_c/mg_linalg.c (every runtime already does). */
#ifndef MG_STATUS_H
#define MG_STATUS_H

#ifdef __cplusplus
extern "C" {
#endif

enum {
    MG_OK = 0,
    MG_E_ARG = 1,         /* null pointer, wrong dimension, parameter out of range */
    MG_E_NONFINITE = 2,   /* an input was NaN or infinite */
    MG_E_SINGULAR = 3,    /* M not positive definite, d or J_r singular */
    MG_E_UNREACHABLE = 4, /* inverse kinematics target outside the workspace */
    MG_E_DIVERGED = 5,    /* the new state would not be finite */
    MG_E_MODEL = 6,       /* a generated model function returned non-zero */
    MG_E_WORKSPACE = 7,   /* the caller's workspace is too small */
    MG_E_ITERATION = 8,   /* an iterative method reached its fixed maximum without
                             converging (eigenvalues, SVD, QR) */
    MG_E_PRECISION = 9    /* the method has no reliable digit in this build's real type:
                             the inner-outer inverse refuses at init in float (mg_mtip.h) */
};

/* A short English name for a status code (never NULL). */
const char *mg_status_str(int status);

#ifdef __cplusplus
}
#endif

#endif /* MG_STATUS_H */
