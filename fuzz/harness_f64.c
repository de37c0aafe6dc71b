/* harness_f64.c: the fuzz properties (harness_body.h) for the double-precision controller. */
#include <float.h>

#include "mrm_aci.h"

#define R double
#define API(name) mrm_##name
#define K(name) MRM_##name
#define HNAME mrm_fuzz_f64
#define HLONG mrm_fuzz_long_f64
#define R_MAX DBL_MAX
#define R_MIN DBL_MIN
#define R_SUBNORMAL_BITS 52
#define R_MAX_EXP10 308
#define FMIN fmin
#define FMAX fmax
#define R_EPS DBL_EPSILON
#define IS_F32 0

#include "harness_body.h"
