/* harness_f32.c: the fuzz properties (harness_body.h) for the single-precision controller. */
#include <float.h>

#include "mrm_aci_f32.h"

#define R float
#define API(name) mrm_f32_##name
#define K(name) MRM_F32_##name
#define HNAME mrm_fuzz_f32
#define HLONG mrm_fuzz_long_f32
#define R_MAX FLT_MAX
#define R_MIN FLT_MIN
#define R_SUBNORMAL_BITS 23
#define R_MAX_EXP10 38
#define FMIN fminf
#define FMAX fmaxf
#define R_EPS FLT_EPSILON
#define IS_F32 1

#include "harness_body.h"
