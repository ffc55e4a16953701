/* handsim_mex: the MEX gateway of MATLAB and GNU Octave controllers over the handsim C library
 * (clients/c/include/handsim.h). The same source builds with MATLAB's `mex` and Octave's
 * `mkoctfile --mex` (clients/matlab/README.md). Users call it through handsim_run.m; its
 * sub-commands mirror the C API one for one:
 *
 *   h = handsim_mex('open', endpoint, session, id, credentials_file, start_timeout_s)
 *       endpoint: 'tcp/127.0.0.1:7447' (or '' with a Zenoh config file as credentials_file
 *       prefixed 'config:'); credentials_file: '' for this user's file of the port
 *   d = handsim_mex('describe', h)            a struct (joint_count, control_period_ns, …)
 *   [status, obs] = handsim_mex('next_state', h, timeout_s)
 *       status: 'ok', 'finished', 'timeout', 'plant_gone', 'rejected' (with 'ok', obs is the
 *       state: k, time_ns (doubles, exact below 2^53), takeover, q_rad, qdot_rad_per_s
 *       (columns), and each optional sensor value, [] when absent)
 *   handsim_mex('send_command', h, k, torques_nm, signals)   signals: a struct of scalars or []
 *   s = handsim_mex('summary', h)
 *   handsim_mex('close', h)
 *   msg = handsim_mex('last_error')
 *
 * Errors (a bad argument, a failed call) raise `handsim:<status>` with the library's message.
 * The handle is the C pointer in a uint64 scalar: close it exactly once (handsim_run.m does,
 * with onCleanup). */

#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "handsim.h"
#include "mex.h"

/* Raises `handsim:<status>` naming what failed and the library's message. */
static void fail(const char *what, HandsimStatus status) {
    char id[64];
    snprintf(id, sizeof id, "handsim:%s", handsim_status_name(status));
    mexErrMsgIdAndTxt(id, "%s: %s", what, handsim_last_error_message());
}

static void usage(const char *message) { mexErrMsgIdAndTxt("handsim:usage", "handsim_mex: %s", message); }

/* Argument `n` as a string (mxFree it), or NULL for '' / []. */
static char *string_arg(const mxArray *a, const char *name) {
    if (mxIsEmpty(a)) {
        return NULL;
    }
    if (!mxIsChar(a)) {
        mexErrMsgIdAndTxt("handsim:usage", "handsim_mex: %s must be a string", name);
    }
    return mxArrayToString(a);
}

static double scalar_arg(const mxArray *a, const char *name) {
    if (!mxIsDouble(a) || mxIsComplex(a) || mxGetNumberOfElements(a) != 1) {
        mexErrMsgIdAndTxt("handsim:usage", "handsim_mex: %s must be a real scalar", name);
    }
    return mxGetScalar(a);
}

static HandsimController *handle_arg(const mxArray *a) {
    if (!mxIsUint64(a) || mxGetNumberOfElements(a) != 1) {
        usage("the handle must be the uint64 scalar that 'open' returned");
    }
    uint64_t value = *(const uint64_t *)mxGetData(a);
    if (value == 0) {
        usage("the handle is closed");
    }
    return (HandsimController *)(uintptr_t)value;
}

static mxArray *column(const double *values, size_t n) {
    mxArray *a = mxCreateDoubleMatrix(n, 1, mxREAL);
    if (n > 0) {
        memcpy(mxGetPr(a), values, n * sizeof(double));
    }
    return a;
}

/* An optional sensor value: the values when present, [] otherwise. */
static mxArray *optional(bool present, const double *values, size_t n) {
    return present ? column(values, n) : mxCreateDoubleMatrix(0, 0, mxREAL);
}

static mxArray *state_struct(const HandsimState *s) {
    static const char *fields[] = {"k",
                                   "time_ns",
                                   "takeover",
                                   "q_rad",
                                   "qdot_rad_per_s",
                                   "object_position_m",
                                   "object_angle_rad",
                                   "object_angular_velocity_rad_per_s",
                                   "object_position_in_world_m",
                                   "object_velocity_in_world_m_per_s",
                                   "object_orientation_wxyz",
                                   "object_angular_velocity_in_world_rad_per_s"};
    mxArray *o = mxCreateStructMatrix(1, 1, sizeof fields / sizeof fields[0], fields);
    mxSetField(o, 0, "k", mxCreateDoubleScalar((double)s->k));
    mxSetField(o, 0, "time_ns", mxCreateDoubleScalar((double)s->time_ns));
    mxSetField(o, 0, "takeover", mxCreateLogicalScalar(s->takeover));
    mxSetField(o, 0, "q_rad", column(s->q_rad, s->joint_count));
    mxSetField(o, 0, "qdot_rad_per_s", column(s->qdot_rad_per_s, s->joint_count));
    mxSetField(o, 0, "object_position_m", optional(s->has_object_position, s->object_position_m, 2));
    mxSetField(o, 0, "object_angle_rad", optional(s->has_object_angle, &s->object_angle_rad, 1));
    mxSetField(o, 0, "object_angular_velocity_rad_per_s",
               optional(s->has_object_angular_velocity, &s->object_angular_velocity_rad_per_s, 1));
    mxSetField(o, 0, "object_position_in_world_m",
               optional(s->has_object_position_3d, s->object_position_in_world_m, 3));
    mxSetField(o, 0, "object_velocity_in_world_m_per_s",
               optional(s->has_object_velocity_3d, s->object_velocity_in_world_m_per_s, 3));
    mxSetField(o, 0, "object_orientation_wxyz",
               optional(s->has_object_orientation_3d, s->object_orientation_wxyz, 4));
    mxSetField(o, 0, "object_angular_velocity_in_world_rad_per_s",
               optional(s->has_object_angular_velocity_3d, s->object_angular_velocity_in_world_rad_per_s, 3));
    return o;
}

static mxArray *description_struct(HandsimController *h) {
    HandsimDescription d;
    HandsimStatus status = handsim_describe(h, &d);
    if (status != HANDSIM_STATUS_OK) {
        fail("describe", status);
    }
    static const char *fields[] = {"schema_version", "control_period_ns", "joint_count", "space",
                                   "object", "object_position_sensor", "object_angle_sensor", "scenario",
                                   "instance", "joint_names"};
    static const char *spaces[] = {"planar", "spatial"};
    static const char *objects[] = {"none", "disc", "pivoted", "slab", "sphere"};
    mxArray *o = mxCreateStructMatrix(1, 1, sizeof fields / sizeof fields[0], fields);
    mxSetField(o, 0, "schema_version", mxCreateDoubleScalar(d.schema_version));
    mxSetField(o, 0, "control_period_ns", mxCreateDoubleScalar((double)d.control_period_ns));
    mxSetField(o, 0, "joint_count", mxCreateDoubleScalar(d.joint_count));
    mxSetField(o, 0, "space", mxCreateString(spaces[d.space == HANDSIM_SPACE_SPATIAL]));
    mxSetField(o, 0, "object", mxCreateString((unsigned)d.object < 5 ? objects[d.object] : "unknown"));
    mxSetField(o, 0, "object_position_sensor", mxCreateLogicalScalar(d.object_position_sensor));
    mxSetField(o, 0, "object_angle_sensor", mxCreateLogicalScalar(d.object_angle_sensor));
    mxSetField(o, 0, "scenario", mxCreateString(d.scenario));
    mxSetField(o, 0, "instance", mxCreateString(d.instance));
    mxArray *names = mxCreateCellMatrix(d.joint_count, 1);
    for (uint32_t j = 0; j < d.joint_count; j++) {
        const char *name = handsim_joint_name(h, j);
        mxSetCell(names, j, mxCreateString(name ? name : ""));
    }
    mxSetField(o, 0, "joint_names", names);
    return o;
}

static void send_command(HandsimController *h, int nrhs, const mxArray *prhs[]) {
    if (nrhs != 5) {
        usage("send_command takes (h, k, torques_nm, signals)");
    }
    const double k = scalar_arg(prhs[2], "k");
    const mxArray *torques = prhs[3];
    if (!mxIsDouble(torques) || mxIsComplex(torques)) {
        usage("torques_nm must be a real double vector");
    }
    const mxArray *signals = prhs[4];
    size_t signal_count = 0;
    if (!mxIsEmpty(signals)) {
        if (!mxIsStruct(signals) || mxGetNumberOfElements(signals) != 1) {
            usage("signals must be a scalar struct of real scalars, or []");
        }
        signal_count = (size_t)mxGetNumberOfFields(signals);
    }
    const char **names = mxMalloc((signal_count + 1) * sizeof *names);
    double *values = mxMalloc((signal_count + 1) * sizeof *values);
    for (size_t n = 0; n < signal_count; n++) {
        const mxArray *v = mxGetFieldByNumber(signals, 0, (int)n);
        names[n] = mxGetFieldNameByNumber(signals, (int)n);
        if (v == NULL || !mxIsDouble(v) || mxIsComplex(v) || mxGetNumberOfElements(v) != 1) {
            mexErrMsgIdAndTxt("handsim:usage", "handsim_mex: signal %s must be a real scalar", names[n]);
        }
        values[n] = mxGetScalar(v);
    }
    HandsimStatus status = handsim_send_command(h, (uint64_t)k, mxGetPr(torques), mxGetNumberOfElements(torques),
                                                names, values, signal_count);
    mxFree(names);
    mxFree(values);
    if (status != HANDSIM_STATUS_OK) {
        fail("send_command", status);
    }
}

static mxArray *summary_struct(HandsimController *h) {
    HandsimSummary s;
    HandsimStatus status = handsim_summary(h, &s);
    if (status != HANDSIM_STATUS_OK) {
        fail("summary", status);
    }
    static const char *fields[] = {"answered",       "takeovers",          "standby_states", "foreign_states",
                                   "stale_states", "undecodable_states", "rejected"};
    const uint64_t values[] = {s.answered,     s.takeovers,          s.standby_states, s.foreign_states,
                               s.stale_states, s.undecodable_states, s.rejected};
    mxArray *o = mxCreateStructMatrix(1, 1, sizeof fields / sizeof fields[0], fields);
    for (size_t n = 0; n < sizeof fields / sizeof fields[0]; n++) {
        mxSetField(o, 0, fields[n], mxCreateDoubleScalar((double)values[n]));
    }
    return o;
}

void mexFunction(int nlhs, mxArray *plhs[], int nrhs, const mxArray *prhs[]) {
    (void)nlhs;
    if (nrhs < 1 || !mxIsChar(prhs[0])) {
        usage("the first argument is a sub-command: open, describe, next_state, send_command, summary, close, "
              "last_error");
    }
    char command[32];
    mxGetString(prhs[0], command, sizeof command);
    if (strcmp(command, "last_error") == 0) {
        plhs[0] = mxCreateString(handsim_last_error_message());
        return;
    }
    if (strcmp(command, "open") == 0) {
        if (nrhs != 6) {
            usage("open takes (endpoint, session, id, credentials_file, start_timeout_s)");
        }
        char *endpoint = string_arg(prhs[1], "endpoint");
        char *session = string_arg(prhs[2], "session");
        char *id = string_arg(prhs[3], "id");
        char *credentials = string_arg(prhs[4], "credentials_file");
        const double start_timeout_s = scalar_arg(prhs[5], "start_timeout_s");
        /* 'config:FILE' in place of a credentials file: a Zenoh config used verbatim. */
        const char *config = NULL;
        if (credentials != NULL && strncmp(credentials, "config:", 7) == 0) {
            config = credentials + 7;
        }
        HandsimController *h = NULL;
        HandsimStatus status = handsim_open(config ? NULL : endpoint, config, session, id, config ? NULL : credentials,
                                            start_timeout_s, &h);
        mxFree(endpoint);
        mxFree(session);
        mxFree(id);
        if (status != HANDSIM_STATUS_OK) {
            mxFree(credentials);
            fail("open", status);
        }
        mxFree(credentials);
        plhs[0] = mxCreateNumericMatrix(1, 1, mxUINT64_CLASS, mxREAL);
        *(uint64_t *)mxGetData(plhs[0]) = (uint64_t)(uintptr_t)h;
        return;
    }
    if (nrhs < 2) {
        usage("this sub-command takes the handle");
    }
    HandsimController *h = handle_arg(prhs[1]);
    if (strcmp(command, "describe") == 0) {
        plhs[0] = description_struct(h);
    } else if (strcmp(command, "next_state") == 0) {
        const double timeout_s = nrhs > 2 ? scalar_arg(prhs[2], "timeout_s") : -1.0;
        HandsimState state;
        HandsimStatus status = handsim_next_state(h, timeout_s, &state);
        switch (status) {
        case HANDSIM_STATUS_OK:
        case HANDSIM_STATUS_FINISHED:
        case HANDSIM_STATUS_TIMEOUT:
        case HANDSIM_STATUS_PLANT_GONE:
        case HANDSIM_STATUS_REJECTED:
            plhs[0] = mxCreateString(handsim_status_name(status));
            break;
        default:
            fail("next_state", status);
        }
        if (nlhs > 1) {
            plhs[1] = status == HANDSIM_STATUS_OK ? state_struct(&state) : mxCreateString(handsim_last_error_message());
        }
    } else if (strcmp(command, "send_command") == 0) {
        send_command(h, nrhs, prhs);
    } else if (strcmp(command, "summary") == 0) {
        plhs[0] = summary_struct(h);
    } else if (strcmp(command, "close") == 0) {
        HandsimStatus status = handsim_close(h);
        if (status != HANDSIM_STATUS_OK) {
            fail("close", status);
        }
    } else {
        mexErrMsgIdAndTxt("handsim:usage", "handsim_mex: unknown sub-command '%s'", command);
    }
}
