// Paper 000's orientation law (eqs. 16-20 with 17, §4.2.2: turning the disc without measuring its
// angle) in C++ over handsim.h, written in the order of operations of controller/src/paper000.rs
// (`paper000_orientation`, grasp_target = "collinear", no gravity) and of the tip kinematics of
// plant/src/kinematics.rs, so that a run gives `handsim sim`'s trajectory bit for bit, the law's
// signals included. Compile without floating-point contraction (-ffp-contract=off): a fused
// multiply-add rounds once where the Rust law rounds twice.
//
//   paper000_orientation ENDPOINT SESSION ID CREDENTIALS_FILE|-
//
// The law's model knowledge (link lengths, bases, tip radii, the disc's radius, the contact
// stiffness) is that of scenarios/paper000-fig08-09-orientation.toml, written below: the plant's
// description names joints, not lengths. Exit status 0 when the plant finished the run, 1 on an
// error (the message on stderr).
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <optional>
#include <vector>

#include "handsim.h"

namespace {

constexpr double kPi = 3.14159265358979323846;

struct Vec2 {
    double x, y;
};

// A planar serial finger (plant/src/model.rs's Finger): link j points along
// base_link_angle + sign*(q_1 + ... + q_j).
struct Finger {
    Vec2 base_m;
    double base_link_angle_rad;
    double sign;
    std::array<double, 4> link_length_m;
    double tip_radius_m;
};

// scenarios/paper000-fig08-09-orientation.toml: the left finger mirrored at (0, 0), the right one
// at (0.1523, 0); links 0.1, 0.08, 0.06, 0.03 m; tips r = 0.02 m, k = 10000 N/m^2; disc R = 0.05 m.
const std::array<Finger, 2> kFingers = {{
    {{0.0, 0.0}, kPi - 0.0, -1.0, {0.1, 0.08, 0.06, 0.03}, 0.02},
    {{0.1523, 0.0}, 0.0, 1.0, {0.1, 0.08, 0.06, 0.03}, 0.02},
}};
constexpr double kObjectRadiusM = 0.05;
constexpr double kStiffnessNPerM2 = 10000.0;

// The scenario's gains (the law's defaults, §4.2).
constexpr double kFdN = 2.5;
constexpr double kKqNmsPerRad = 0.05;
constexpr double kKBetaPNPerM = 20.0;
constexpr double kKBetaVNsPerM = 8.0;
constexpr double kThetaDRad = 0.0;
constexpr double kBetaThetaNmPerRad = 0.5;
// grasp_target = "collinear": delta_alpha = alpha_1 - alpha_2 + 0, beta_d = pi - 0.
constexpr double kDeltaAlphaOffsetRad = 0.0;
constexpr double kBetaD = kPi - kDeltaAlphaOffsetRad;

// One finger's tip centre, velocity and joint positions (FingerKinematics::update_positions and
// update_rates, the fields the law reads).
struct Kinematics {
    std::array<Vec2, 4> joint_in_world_m;
    Vec2 tip_center_in_world_m;
    Vec2 tip_velocity_m_per_s;
    double sign;

    Kinematics(const Finger &f, const double *q, const double *qdot) : sign(f.sign) {
        std::array<Vec2, 4> direction;
        double angle = f.base_link_angle_rad;
        for (int j = 0; j < 4; j++) {
            angle += f.sign * q[j];
            direction[j] = {std::cos(angle), std::sin(angle)};
        }
        Vec2 joint = f.base_m;
        for (int j = 0; j < 4; j++) {
            joint_in_world_m[j] = joint;
            joint.x += f.link_length_m[j] * direction[j].x;
            joint.y += f.link_length_m[j] * direction[j].y;
        }
        tip_center_in_world_m = joint;
        double rate = 0.0;
        Vec2 velocity = {0.0, 0.0};
        for (int j = 0; j < 4; j++) {
            rate += f.sign * qdot[j];
            const double scale = f.link_length_m[j] * rate;
            velocity.x += scale * -direction[j].y;  // perp(u) = (-u.y, u.x)
            velocity.y += scale * direction[j].x;
        }
        tip_velocity_m_per_s = velocity;
    }

    // s*perp(O - p_m): the tip centre's Jacobian column of joint m.
    Vec2 tip_jacobian_column(int m) const {
        const Vec2 d = {tip_center_in_world_m.x - joint_in_world_m[m].x, tip_center_in_world_m.y - joint_in_world_m[m].y};
        return {sign * -d.y, sign * d.x};
    }
};

double dot(Vec2 a, Vec2 b) { return a.x * b.x + a.y * b.y; }

// The law's memory: the last position sample, for the backward-difference object velocity.
struct Orientation {
    std::optional<std::pair<uint64_t, Vec2>> previous;
    Vec2 velocity = {0.0, 0.0};
    std::vector<const char *> signal_names;
    std::vector<double> signal_values;

    void reset() {
        previous.reset();
        velocity = {0.0, 0.0};
    }

    Vec2 estimate_velocity(uint64_t time_ns, Vec2 p) {
        if (previous && time_ns > previous->first) {
            const double dt_s = static_cast<double>(time_ns - previous->first) * 1e-9;
            velocity = {(p.x - previous->second.x) / dt_s, (p.y - previous->second.y) / dt_s};
        }
        previous = std::make_pair(time_ns, p);
        return velocity;
    }

    void signal(const char *name, double value) {
        signal_names.push_back(name);
        signal_values.push_back(value);
    }

    // State => torques (8) and the signals, as Paper000::step and Paper000::signals.
    void step(const HandsimState &s, double *torques_nm) {
        const Vec2 p = {s.object_position_m[0], s.object_position_m[1]};
        const Vec2 p_dot = estimate_velocity(s.time_ns, p);
        const std::array<Kinematics, 2> kin = {Kinematics(kFingers[0], s.q_rad, s.qdot_rad_per_s),
                                               Kinematics(kFingers[1], s.q_rad + 4, s.qdot_rad_per_s + 4)};
        std::array<Vec2, 2> o = {kin[0].tip_center_in_world_m, kin[1].tip_center_in_world_m};
        std::array<double, 2> alpha{}, alpha_rate{}, d{}, c{}, sn{}, r{}, f_d{}, lambda_d{};
        for (int i = 0; i < 2; i++) {
            const double dx = p.x - o[i].x;
            const double dy = p.y - o[i].y;
            alpha[i] = std::atan(-dy / dx);
            d[i] = std::sqrt(dx * dx + dy * dy);
            const Vec2 rel = {p_dot.x - kin[i].tip_velocity_m_per_s.x, p_dot.y - kin[i].tip_velocity_m_per_s.y};
            alpha_rate[i] = (dy * rel.x - dx * rel.y) / (d[i] * d[i]);
        }
        for (int i = 0; i < 2; i++) {
            c[i] = std::cos(alpha[i]);
            sn[i] = std::sin(alpha[i]);
            r[i] = kFingers[i].tip_radius_m;
        }
        const double delta_alpha = alpha[0] - alpha[1] + kDeltaAlphaOffsetRad;
        const double beta_bar = r[0] * alpha[0] - r[1] * alpha[1] + kPi;
        const double beta_bar_rate = r[0] * alpha_rate[0] - r[1] * alpha_rate[1];
        const double delta_beta_bar = beta_bar - kBetaD;
        const double f_beta = kKBetaPNPerM * delta_beta_bar + kKBetaVNsPerM * beta_bar_rate;
        for (int i = 0; i < 2; i++) {
            f_d[i] = kFdN / 2.0 * (1.0 + std::cos(delta_alpha));
            lambda_d[i] = -kFdN / 2.0 * (d[i] / r[i]) * std::sin(delta_alpha) - f_beta;
        }
        const double theta_hat = std::atan2(o[0].y - o[1].y, o[1].x - o[0].x);
        const double delta_theta_bar = theta_hat - kThetaDRad;
        const double d_l = (o[1].x - o[0].x) * (o[1].x - o[0].x) + (o[0].y - o[1].y) * (o[0].y - o[1].y);
        const Vec2 grad_dir = {o[0].y - o[1].y, o[1].x - o[0].x};
        const double gravity_nm = 0.0;  // eq. (16): no gravity term (the Rust law adds g = 0)
        for (int i = 0; i < 2; i++) {
            const double sign_i = i == 0 ? -1.0 : 1.0;  // (-1)^i, paper i = 1, 2
            const Vec2 normal = {c[i], -sn[i]};
            const Vec2 tangent = {sn[i], c[i]};
            const double e = i == 0 ? -kFingers[0].sign : kFingers[1].sign;
            for (int m = 0; m < 4; m++) {
                const int j = 4 * i + m;
                const Vec2 col = kin[i].tip_jacobian_column(m);
                const double jt_normal = dot(col, normal);
                const double jt_tangent = dot(col, tangent);
                const double rolling = r[i] * (jt_tangent / d[i] - e);
                double tau = -kKqNmsPerRad * s.qdot_rad_per_s[j] + gravity_nm - sign_i * f_d[i] * jt_normal -
                             rolling * lambda_d[i] - r[i] / d[i] * jt_tangent * f_beta;
                tau -= -sign_i * kBetaThetaNmPerRad * delta_theta_bar / d_l * dot(col, grad_dir);
                torques_nm[j] = tau;
            }
        }
        std::array<double, 2> f_est{};
        for (int i = 0; i < 2; i++) {
            const double delta = r[i] + kObjectRadiusM - d[i];
            f_est[i] = delta > 0.0 ? kStiffnessNPerM2 * delta * delta : 0.0;
        }
        signal_names.clear();
        signal_values.clear();
        signal("alpha_left_rad", alpha[0]);
        signal("alpha_right_rad", alpha[1]);
        signal("d_left_m", d[0]);
        signal("d_right_m", d[1]);
        signal("f_d_left_n", f_d[0]);
        signal("f_d_right_n", f_d[1]);
        signal("lambda_d_left_n", lambda_d[0]);
        signal("lambda_d_right_n", lambda_d[1]);
        signal("f_est_left_n", f_est[0]);
        signal("delta_f_est_left_n", f_est[0] - f_d[0]);
        signal("f_est_right_n", f_est[1]);
        signal("delta_f_est_right_n", f_est[1] - f_d[1]);
        signal("delta_alpha_rad", delta_alpha);
        signal("beta_bar", beta_bar);
        signal("delta_beta_bar_m", delta_beta_bar);
        signal("beta_bar_rate_m_per_s", beta_bar_rate);
        signal("f_beta_n", f_beta);
        signal("theta_hat_rad", theta_hat);
        signal("delta_theta_bar_rad", delta_theta_bar);
        signal("d_l_m2", d_l);
        signal("object_velocity_est_x_m_per_s", p_dot.x);
        signal("object_velocity_est_y_m_per_s", p_dot.y);
    }
};

int failed(const char *what, HandsimStatus status) {
    std::fprintf(stderr, "paper000_orientation: %s: %s: %s\n", what, handsim_status_name(status),
                 handsim_last_error_message());
    return 1;
}

}  // namespace

int main(int argc, char **argv) {
    if (argc != 5) {
        std::fprintf(stderr, "usage: %s ENDPOINT SESSION ID CREDENTIALS_FILE|-\n", argv[0]);
        return 1;
    }
    const char *credentials = std::strcmp(argv[4], "-") == 0 ? nullptr : argv[4];
    HandsimController *controller = nullptr;
    HandsimStatus status = handsim_open(argv[1], nullptr, argv[2], argv[3], credentials, 30.0, &controller);
    if (status != HANDSIM_STATUS_OK) {
        return failed("open", status);
    }
    HandsimDescription description;
    status = handsim_describe(controller, &description);
    if (status == HANDSIM_STATUS_OK && (description.joint_count != 8 || description.object != HANDSIM_OBJECT_DISC ||
                                        !description.object_position_sensor)) {
        std::fprintf(stderr, "paper000_orientation: needs two 4-joint fingers, a disc and its position sensor\n");
        handsim_close(controller);
        return 1;
    }
    if (status != HANDSIM_STATUS_OK) {
        handsim_close(controller);
        return failed("describe", status);
    }
    Orientation law;
    std::array<double, 8> torques_nm{};
    HandsimState state;
    while ((status = handsim_next_state(controller, -1.0, &state)) == HANDSIM_STATUS_OK) {
        if (state.takeover) {
            law.reset();
        }
        if (!state.has_object_position) {
            std::fprintf(stderr, "paper000_orientation: state %llu has no object position\n",
                         static_cast<unsigned long long>(state.k));
            handsim_close(controller);
            return 1;
        }
        law.step(state, torques_nm.data());
        status = handsim_send_command(controller, state.k, torques_nm.data(), torques_nm.size(),
                                      law.signal_names.data(), law.signal_values.data(), law.signal_names.size());
        if (status != HANDSIM_STATUS_OK) {
            break;
        }
    }
    int exit_status = status == HANDSIM_STATUS_FINISHED ? 0 : failed("run", status);
    status = handsim_close(controller);
    if (status != HANDSIM_STATUS_OK && exit_status == 0) {
        exit_status = failed("close", status);
    }
    return exit_status;
}
