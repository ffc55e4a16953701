function [tau, memory, signals] = paper000_orientation(obs, memory, description)
% PAPER000_ORIENTATION  Paper 000's orientation law (eqs. 16-20 with 17, section 4.2.2: turning
% the disc without measuring its angle), in the order of operations of controller/src/paper000.rs
% (`paper000_orientation`, grasp_target = "collinear", no gravity) and of the tip kinematics of
% plant/src/kinematics.rs, so that a run gives `handsim sim`'s trajectory bit for bit, the
% law's signals included (Octave and MATLAB evaluate scalar expressions left to right, in
% IEEE double, with no fused multiply-add).
%
% The law's model knowledge (link lengths, bases, tip radii, the disc's radius, the contact
% stiffness) is that of scenarios/paper000-fig08-09-orientation.toml, written below: the
% plant's description names joints, not lengths. MEMORY is the last object position sample
% (for the backward-difference velocity) and that velocity; [] after a takeover.

if description.joint_count ~= 8 || ~strcmp(description.object, 'disc') || isempty(obs.object_position_m)
    error('paper000:plant', 'paper000_orientation needs two 4-joint fingers, a disc and its position');
end
% The left finger mirrored at (0, 0), the right one at (0.1523, 0); links 0.1, 0.08, 0.06,
% 0.03 m; tips r = 0.02 m, k = 10000 N/m^2; disc R = 0.05 m.
base = [0.0, 0.1523; 0.0, 0.0];
base_link_angle = [pi - 0.0, 0.0];
finger_sign = [-1.0, 1.0];
link = [0.1, 0.08, 0.06, 0.03];
r = [0.02, 0.02];
object_radius_m = 0.05;
stiffness_n_per_m2 = 10000.0;
% The scenario's gains (the law's defaults, section 4.2).
f_d_n = 2.5;
k_q = 0.05;
k_beta_p = 20.0;
k_beta_v = 8.0;
theta_d_rad = 0.0;
beta_theta = 0.5;
delta_alpha_offset_rad = 0.0;  % grasp_target = "collinear"
beta_d = pi - delta_alpha_offset_rad;

% The object velocity: a backward difference of the position samples.
p = obs.object_position_m;
if isempty(memory)
    memory = struct('time_ns', [], 'p', [], 'velocity', [0.0; 0.0]);
end
if ~isempty(memory.time_ns) && obs.time_ns > memory.time_ns
    dt_s = (obs.time_ns - memory.time_ns) * 1e-9;
    memory.velocity = [(p(1) - memory.p(1)) / dt_s; (p(2) - memory.p(2)) / dt_s];
end
memory.time_ns = obs.time_ns;
memory.p = p;
p_dot = memory.velocity;

% Each finger's joints, tip centre and tip velocity (FingerKinematics).
joint = zeros(2, 4, 2);
tip = zeros(2, 2);
tip_velocity = zeros(2, 2);
for i = 1:2
    q = obs.q_rad(4 * i - 3:4 * i);
    qdot = obs.qdot_rad_per_s(4 * i - 3:4 * i);
    direction = zeros(2, 4);
    angle = base_link_angle(i);
    for j = 1:4
        angle = angle + finger_sign(i) * q(j);
        direction(:, j) = [cos(angle); sin(angle)];
    end
    at = base(:, i);
    for j = 1:4
        joint(:, j, i) = at;
        at = [at(1) + link(j) * direction(1, j); at(2) + link(j) * direction(2, j)];
    end
    tip(:, i) = at;
    rate = 0.0;
    velocity = [0.0; 0.0];
    for j = 1:4
        rate = rate + finger_sign(i) * qdot(j);
        scale = link(j) * rate;
        velocity = [velocity(1) + scale * -direction(2, j); velocity(2) + scale * direction(1, j)];
    end
    tip_velocity(:, i) = velocity;
end

alpha = zeros(1, 2); alpha_rate = zeros(1, 2); d = zeros(1, 2);
for i = 1:2
    dx = p(1) - tip(1, i);
    dy = p(2) - tip(2, i);
    alpha(i) = atan(-dy / dx);
    d(i) = sqrt(dx * dx + dy * dy);
    rel = [p_dot(1) - tip_velocity(1, i); p_dot(2) - tip_velocity(2, i)];
    alpha_rate(i) = (dy * rel(1) - dx * rel(2)) / (d(i) * d(i));
end
c = cos(alpha);
s = sin(alpha);
delta_alpha = alpha(1) - alpha(2) + delta_alpha_offset_rad;
beta_bar = r(1) * alpha(1) - r(2) * alpha(2) + pi;
beta_bar_rate = r(1) * alpha_rate(1) - r(2) * alpha_rate(2);
delta_beta_bar = beta_bar - beta_d;
f_beta = k_beta_p * delta_beta_bar + k_beta_v * beta_bar_rate;
f_d = zeros(1, 2); lambda_d = zeros(1, 2);
for i = 1:2
    f_d(i) = f_d_n / 2.0 * (1.0 + cos(delta_alpha));
    lambda_d(i) = -f_d_n / 2.0 * (d(i) / r(i)) * sin(delta_alpha) - f_beta;
end
theta_hat = atan2(tip(2, 1) - tip(2, 2), tip(1, 2) - tip(1, 1));
delta_theta_bar = theta_hat - theta_d_rad;
d_l = (tip(1, 2) - tip(1, 1)) * (tip(1, 2) - tip(1, 1)) + (tip(2, 1) - tip(2, 2)) * (tip(2, 1) - tip(2, 2));
grad_dir = [tip(2, 1) - tip(2, 2); tip(1, 2) - tip(1, 1)];
gravity_nm = 0.0;  % eq. (16): no gravity term (the Rust law adds g = 0)
tau = zeros(8, 1);
for i = 1:2
    sign_i = 2 * i - 3;  % (-1)^i, paper i = 1, 2
    normal = [c(i); -s(i)];
    tangent = [s(i); c(i)];
    if i == 1
        e = -finger_sign(1);
    else
        e = finger_sign(2);
    end
    for m = 1:4
        jj = 4 * (i - 1) + m;
        % s*perp(O - p_m): the tip centre's Jacobian column of joint m.
        dm = [tip(1, i) - joint(1, m, i); tip(2, i) - joint(2, m, i)];
        col = [finger_sign(i) * -dm(2); finger_sign(i) * dm(1)];
        jt_normal = col(1) * normal(1) + col(2) * normal(2);
        jt_tangent = col(1) * tangent(1) + col(2) * tangent(2);
        rolling = r(i) * (jt_tangent / d(i) - e);
        t = -k_q * obs.qdot_rad_per_s(jj) + gravity_nm - sign_i * f_d(i) * jt_normal ...
            - rolling * lambda_d(i) - r(i) / d(i) * jt_tangent * f_beta;
        t = t - -sign_i * beta_theta * delta_theta_bar / d_l * (col(1) * grad_dir(1) + col(2) * grad_dir(2));
        tau(jj) = t;
    end
end
f_est = zeros(1, 2);
for i = 1:2
    delta = r(i) + object_radius_m - d(i);
    if delta > 0.0
        f_est(i) = stiffness_n_per_m2 * delta * delta;
    end
end
signals = struct();
signals.alpha_left_rad = alpha(1);
signals.alpha_right_rad = alpha(2);
signals.d_left_m = d(1);
signals.d_right_m = d(2);
signals.f_d_left_n = f_d(1);
signals.f_d_right_n = f_d(2);
signals.lambda_d_left_n = lambda_d(1);
signals.lambda_d_right_n = lambda_d(2);
signals.f_est_left_n = f_est(1);
signals.delta_f_est_left_n = f_est(1) - f_d(1);
signals.f_est_right_n = f_est(2);
signals.delta_f_est_right_n = f_est(2) - f_d(2);
signals.delta_alpha_rad = delta_alpha;
signals.beta_bar = beta_bar;
signals.delta_beta_bar_m = delta_beta_bar;
signals.beta_bar_rate_m_per_s = beta_bar_rate;
signals.f_beta_n = f_beta;
signals.theta_hat_rad = theta_hat;
signals.delta_theta_bar_rad = delta_theta_bar;
signals.d_l_m2 = d_l;
signals.object_velocity_est_x_m_per_s = p_dot(1);
signals.object_velocity_est_y_m_per_s = p_dot(2);
end
