/* main.c: example use of the generated controller (see mrm_aci.h); generated. */
#include <math.h>
#include <stdio.h>

#include "mrm_aci.h"

/* the spec's reference (E23): q_d = offset + amplitude sin(2 pi t / period) */
static const double amplitude[MRM_N_JOINTS] = {-0.5235987755982988, 0.7853981633974483};
static const double offset[MRM_N_JOINTS] = {0.0, 0.0};
static const double period = 40.0;

static void reference(double t, double q[], double qd[], double qdd[])
{
    const double w = 6.283185307179586 / period;
    int i;
    for (i = 0; i < MRM_N_JOINTS; ++i) {
        q[i] = offset[i] + amplitude[i] * sin(w * t);
        qd[i] = amplitude[i] * w * cos(w * t);
        qdd[i] = -amplitude[i] * w * w * sin(w * t);
    }
}

int main(void)
{
    mrm_params params;
    mrm_state state;
    mrm_meas meas;
    mrm_ref ref;
    mrm_output out;
    double q[MRM_N_JOINTS], qd[MRM_N_JOINTS], qdd[MRM_N_JOINTS];
    double u_last[MRM_N_JOINTS] = {0.0};
    int k;
    int status;

    mrm_default_params(&params);
    for (k = 0; k < 8; ++k) {
        const double t = k * params.f.T;
        reference(t, q, qd, qdd);
        ref.f.j1_q_d = q[0];
        ref.f.j1_qd_d = qd[0];
        ref.f.j1_qdd_d = qdd[0];
        meas.f.j1_q_link = q[0];
        meas.f.j1_theta_motor = params.f.j1_gear * q[0];
        meas.f.j1_tau_motor = u_last[0];
        ref.f.j2_q_d = q[1];
        ref.f.j2_qd_d = qd[1];
        ref.f.j2_qdd_d = qdd[1];
        meas.f.j2_q_link = q[1];
        meas.f.j2_theta_motor = params.f.j2_gear * q[1];
        meas.f.j2_tau_motor = u_last[1];
        if (k == 0) {
            status = mrm_aci_init(&params, &meas, &ref, &state);
            if (status != MRM_OK) {
                printf("init: %s\n", mrm_status_message(status));
                return 1;
            }
        }
        status = mrm_aci_step(&params, &state, &meas, &ref, &out);
        if (status != MRM_OK) {
            printf("step %d: %s\n", k, mrm_status_message(status));
            return 1;
        }
        printf("t = %.6f s", t);
        u_last[0] = out.f.j1_u;
        printf("  u1 = %+.6e Nm", out.f.j1_u);
        u_last[1] = out.f.j2_u;
        printf("  u2 = %+.6e Nm", out.f.j2_u);
        printf("\n");
    }
    return 0;
}
