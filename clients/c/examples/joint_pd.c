/* A joint PD controller in C over handsim.h: tau = -kp*(q - q_d) - kd*qdot, holding the posture
 * at takeover (q_d = q of the first state after each takeover), in the order of operations of
 * controller/src/baseline.rs's JointPd, so that a run gives `handsim sim`'s trajectory bit for bit.
 *
 *   joint_pd ENDPOINT SESSION ID CREDENTIALS_FILE KP_NM_PER_RAD KD_NMS_PER_RAD
 *
 * (CREDENTIALS_FILE "-": this user's file of the endpoint's port.) Exit status 0 when the plant
 * finished the run, 1 on an error (the message on stderr). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "handsim.h"

static int failed(const char *what, HandsimStatus status) {
    fprintf(stderr, "joint_pd: %s: %s: %s\n", what, handsim_status_name(status), handsim_last_error_message());
    return 1;
}

int main(int argc, char **argv) {
    if (argc != 7) {
        fprintf(stderr, "usage: %s ENDPOINT SESSION ID CREDENTIALS_FILE|- KP KD\n", argv[0]);
        return 1;
    }
    const char *credentials = strcmp(argv[4], "-") == 0 ? NULL : argv[4];
    const double kp_nm_per_rad = strtod(argv[5], NULL);
    const double kd_nms_per_rad = strtod(argv[6], NULL);

    HandsimController *controller = NULL;
    HandsimStatus status = handsim_open(argv[1], NULL, argv[2], argv[3], credentials, 30.0, &controller);
    if (status != HANDSIM_STATUS_OK) {
        return failed("open", status);
    }
    HandsimDescription description;
    status = handsim_describe(controller, &description);
    if (status != HANDSIM_STATUS_OK) {
        handsim_close(controller);
        return failed("describe", status);
    }
    const size_t n = description.joint_count;
    double *target_q_rad = calloc(n, sizeof(double));
    double *torques_nm = calloc(n, sizeof(double));
    if (target_q_rad == NULL || torques_nm == NULL) {
        fprintf(stderr, "joint_pd: out of memory\n");
        handsim_close(controller);
        return 1;
    }

    HandsimState state;
    while ((status = handsim_next_state(controller, -1.0, &state)) == HANDSIM_STATUS_OK) {
        if (state.takeover) {
            memcpy(target_q_rad, state.q_rad, n * sizeof(double));
        }
        for (size_t i = 0; i < n; i++) {
            torques_nm[i] = -kp_nm_per_rad * (state.q_rad[i] - target_q_rad[i]) - kd_nms_per_rad * state.qdot_rad_per_s[i];
        }
        status = handsim_send_command(controller, state.k, torques_nm, n, NULL, NULL, 0);
        if (status != HANDSIM_STATUS_OK) {
            break;
        }
    }
    int exit_status = 0;
    if (status != HANDSIM_STATUS_FINISHED) {
        exit_status = failed("run", status);
    }
    HandsimSummary summary;
    if (handsim_summary(controller, &summary) == HANDSIM_STATUS_OK) {
        fprintf(stderr, "joint_pd: answered %llu states (%llu takeovers)\n", (unsigned long long)summary.answered,
                (unsigned long long)summary.takeovers);
    }
    free(target_q_rad);
    free(torques_nm);
    status = handsim_close(controller);
    if (status != HANDSIM_STATUS_OK && exit_status == 0) {
        exit_status = failed("close", status);
    }
    return exit_status;
}
