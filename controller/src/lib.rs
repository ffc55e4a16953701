//! # handsim-controller
//!
//! Control laws: a [`Controller`] maps simulation time and an [`Observation`] (only what the
//! scenario's sensors give) to joint torques. Pure computation: no I/O, no clock — time comes
//! in the observation.
//!
//! A law is chosen by a [`ControllerSpec`] (the scenario's `[controller]` table, tagged by
//! `law`) and built with [`build`] from the controller's own model knowledge, which defaults to
//! the plant's model (so that a model-mismatch study changes only the controller's copy).
//!
//! | `law` | module | paper, equations | needs |
//! |---|---|---|---|
//! | `zero`, `constant_torque`, `joint_pd`, `gravity_compensation` | [`baseline`] | — | joints |
//! | `paper000_optimal_grasping` | [`paper000`] | 000 (16)–(20), `ū_θ = 0` | joints, object position |
//! | `paper000_orientation` | [`paper000`] | 000 (16)–(20) + (17) | joints, object position |
//! | `paper000_gravity` | [`paper000`] | 000 (30) with (28)–(29), `ū_x = ū_y = 0` | joints, object position |
//! | `paper000_synergy` | [`paper000`] | 000 (30) with (28)–(29) | joints, object position |
//! | `paper000_measured_angle` | [`paper000`] | 000 (16) + 001 (84)-style term | + object angle, angular velocity |
//! | `paper001_pivot_stop` | [`paper001_pivot`] | 001 (16) | joints, object angle |
//! | `paper001_pivot_posture` | [`paper001_pivot`] | 001 (11) | joints, object angle, angular velocity |
//! | `paper001_pinch_grasp` | [`paper001_pinch`] | 001 (62) | joints, object angle |
//! | `paper001_pinch_orientation` | [`paper001_pinch`] | 001 (84) | joints, object angle, angular velocity |
//!
//! Both papers measure the object angle **clockwise**, the plant and [`Observation`]
//! counter-clockwise: the paper laws convert (`θ = −object_angle_rad`), and their `theta_d_rad`
//! gains and `theta_rad` signals are in the paper's clockwise convention. A law that needs a
//! sensor the scenario does not fit returns [`ControllerError::MissingSensor`] at its first step.
//!
//! [`paper002`] is the 3-D controller of paper 002 (Nakashima's decompositions and linearizing
//! compensator, eqs. 35–53) for [`handsim_plant::spatial`]; it has its own observation and API
//! and is not a [`Controller`] law (yet).

pub mod baseline;
mod gains;
mod manifold;
pub mod observation;
pub mod paper000;
pub mod paper001_pinch;
pub mod paper001_pivot;
pub mod paper002;
#[cfg(test)]
mod testkit;

use handsim_plant::{InitialSpec, Model, ModelError, ModelSpec};
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use observation::Observation;

/// A control law with its state.
pub trait Controller: Send {
    /// Forget any internal state (a controller that takes over mid-run is reset first).
    fn reset(&mut self);
    /// Observation at time `obs.time_ns` ⇒ one torque per joint (all fingers, model order),
    /// written into `torques_nm` (whose length is the joint count).
    fn step(&mut self, obs: &Observation, torques_nm: &mut [f64]) -> Result<(), ControllerError>;
    /// The law's internal quantities after the last `step` (desired forces, errors, estimates,
    /// diagnostics), as `(name, value)` pairs with units in the names; recorded beside the
    /// plant's outputs and usable by scenario expectations as `controller.<name>`.
    fn signals(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
}

/// The scenario's `[controller]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "law", rename_all = "snake_case", deny_unknown_fields)]
pub enum ControllerSpec {
    /// τ = 0.
    Zero,
    /// τ = the given torques, held (`torques_nm`, one list per finger).
    ConstantTorque(baseline::ConstantTorqueGains),
    /// τ = −K_p·(q − q_d) − K_d·q̇ (+ g(q) when `gravity_compensation`); q_d is `target_q_rad`,
    /// else per `target`: the posture at takeover (default, a hold) or the scenario's initial one.
    JointPd(baseline::JointPdGains),
    /// τ = g(q): the fingers float under gravity.
    GravityCompensation,
    /// Paper 000 eqs. (16)–(20) with `ū_θ = 0`: optimal grasping without gravity (§4.2.1).
    Paper000OptimalGrasping(paper000::OptimalGraspingGains),
    /// Paper 000 eqs. (16)–(20) with (17): orientation without angle measurement (§4.2.2).
    Paper000Orientation(paper000::OrientationGains),
    /// Paper 000 eq. (30) with (28)–(29), `ū_x = ū_y = 0`: under gravity (§4.2.3).
    Paper000Gravity(paper000::GravityGains),
    /// Paper 000 eq. (30) with (28)–(29) and the position terms `ū_x, ū_y` (Remark 7).
    Paper000Synergy(paper000::SynergyGains),
    /// Fig. 10's comparison: eq. (16) plus a measured-angle term (see [`paper000`]).
    Paper000MeasuredAngle(paper000::MeasuredAngleGains),
    /// Paper 001 eq. (16): push a pivoted object and stop its rotation (Table 3).
    Paper001PivotStop(paper001_pivot::PivotStopGains),
    /// Paper 001 eq. (11): posture control of a pivoted object with measured θ (Table 4).
    Paper001PivotPosture(paper001_pivot::PivotPostureGains),
    /// Paper 001 eq. (62): stable pinching of a slab (Table 7).
    Paper001PinchGrasp(paper001_pinch::PinchGraspGains),
    /// Paper 001 eq. (84): stable pinching and orientation control (Table 8).
    Paper001PinchOrientation(paper001_pinch::PinchOrientationGains),
}

/// What `handsim list --laws` says of a law beside what its spec type gives (its parameters'
/// defaults are read off the spec itself, so they cannot drift from it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LawDoc {
    /// Its `law` tag.
    pub law: &'static str,
    /// The control law in one line.
    pub formula: &'static str,
    /// The parameters a scenario must give, each with an example value (TOML).
    pub required: &'static [(&'static str, &'static str)],
    /// Optional parameters without a default value: (key, an example value, what the law does
    /// without it).
    pub optional: &'static [(&'static str, &'static str, &'static str)],
}

/// Every planar law of [`ControllerSpec`], in its order (a test checks that none is missing).
pub const LAWS: &[LawDoc] = &[
    LawDoc {
        law: "zero",
        formula: "τ = 0",
        required: &[],
        optional: &[],
    },
    LawDoc {
        law: "constant_torque",
        formula: "τ = τ_0 (torques_nm, one list per finger), whatever the state",
        required: &[("torques_nm", "[[0.0, 0.0]]")],
        optional: &[],
    },
    LawDoc {
        law: "joint_pd",
        formula: "τ = −K_p·(q − q_d) − K_d·q̇ [+ g(q)]; q_d = target_q_rad, else per target: \
                  the posture at takeover (at_takeover) or the scenario's initial one (initial)",
        required: &[("kp_nm_per_rad", "1.0"), ("kd_nms_per_rad", "0.1")],
        optional: &[("target_q_rad", "[[0.0, 0.0]]", "the target is chosen by `target`")],
    },
    LawDoc {
        law: "gravity_compensation",
        formula: "τ = g(q) from the controller's model",
        required: &[],
        optional: &[],
    },
    LawDoc {
        law: "paper000_optimal_grasping",
        formula: "paper 000 eq. (16) with ū_θ = 0: τ_i = −K_q·q̇_i − (−1)^i·F_di·J_iᵀ[c_i; −s_i] \
                  − r_i·(D_i⁻¹·J_iᵀ[s_i; c_i] − e_i)·λ_di − r_i·D_i⁻¹·J_iᵀ[s_i; c_i]·F_β, F_di, λ_di, F_β of (18)–(20)",
        required: &[],
        optional: &[],
    },
    LawDoc {
        law: "paper000_orientation",
        formula: "paper 000 eq. (16) − ū_θi, ū_θi = (−1)^(i+1)·β_θ·(θ̂ − θ_d)/D_L·J_iᵀ[y_1 − y_2; x_2 − x_1] \
                  with θ̂ from the tip centres (eq. 17; the object angle is not measured)",
        required: &[],
        optional: &[],
    },
    LawDoc {
        law: "paper000_gravity",
        formula: "paper 000 eq. (30), ū_x = ū_y = 0: the orientation law + g_i(q_i), the weight carried \
                  in F_di and λ_di (28)–(29)",
        required: &[],
        optional: &[],
    },
    LawDoc {
        law: "paper000_synergy",
        formula: "paper 000 eq. (30): the gravity law + ū_xi + ū_yi, ū_xi = −γ_x/2·(x̄ − x_d)·∂x_i/∂q_i, \
                  ū_yi = −γ_y/2·(ȳ − y_d)·∂y_i/∂q_i (x̄, ȳ: the tip centres' mean)",
        required: &[
            ("gamma_x_n_per_m", "1.0"),
            ("gamma_y_n_per_m", "1.0"),
            ("x_d_m", "0.0"),
            ("y_d_m", "0.0"),
        ],
        optional: &[],
    },
    LawDoc {
        law: "paper000_measured_angle",
        formula: "paper 000 eq. (16) with ū_θ = 0 + u_θi = (−1)^i·(∂φ_ri/∂q_i)ᵀ·(β_θ·Δθ + α_θ·θ̇)/(2R), \
                  θ measured (Fig. 10's comparison)",
        required: &[],
        optional: &[],
    },
    LawDoc {
        law: "paper001_pivot_stop",
        formula: "paper 001 eq. (16): u = −C·q̇ − (∂Q/∂q)ᵀ·f_d − f_d·Y·e",
        required: &[],
        optional: &[],
    },
    LawDoc {
        law: "paper001_pivot_posture",
        formula: "paper 001 eq. (11): u = −C·q̇ − (∂Q/∂q)ᵀ·f_d − f_d·Y·e − (∂R/∂q)ᵀ·(β·Δθ + α·θ̇), Δθ = θ − θ_d",
        required: &[],
        optional: &[],
    },
    LawDoc {
        law: "paper001_pinch_grasp",
        formula: "paper 001 eq. (62): u_i = −c_i·q̇_i − (−1)^i·J_0iᵀ(cos θ, −sin θ)ᵀ·f_d \
                  + (−1)^i·r_i·f_d/(r_1 + r_2)·(Y_1 − Y_2)·e_i",
        required: &[],
        optional: &[],
    },
    LawDoc {
        law: "paper001_pinch_orientation",
        formula: "paper 001 eq. (84): eq. (62) + (−1)^i·(J_0iᵀ(sin θ, cos θ)ᵀ − r_i·e_i)·(α·θ̇ + β·Δθ), Δθ = θ − θ_d",
        required: &[],
        optional: &[],
    },
];

#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControllerError {
    #[error("controller model knowledge: {0}")]
    Model(#[from] ModelError),
    #[error("controller.{key}: {problem}")]
    Gains { key: String, problem: String },
    #[error("law {law:?} needs the {sensor} sensor, which this scenario does not provide")]
    MissingSensor { law: &'static str, sensor: &'static str },
    #[error("observation has {got} joint values, the controller's model has {expected} joints")]
    ObservationLength { expected: usize, got: usize },
    /// The controller's model does not have what the law is written for (object kind, fingers).
    #[error("law {law:?}: {problem}")]
    Knowledge { law: &'static str, problem: String },
}

/// Spec, model knowledge and the scenario's initial state (a joint PD's `target = "initial"`)
/// ⇒ a ready controller.
pub fn build(
    spec: &ControllerSpec,
    knowledge: &ModelSpec,
    initial: &InitialSpec,
) -> Result<Box<dyn Controller>, ControllerError> {
    let model = Model::new(knowledge)?;
    Ok(match spec {
        ControllerSpec::Zero => Box::new(baseline::Zero),
        ControllerSpec::ConstantTorque(gains) => Box::new(baseline::ConstantTorque::new(&model, gains)?),
        ControllerSpec::JointPd(gains) => Box::new(baseline::JointPd::new(model, gains.clone(), initial)?),
        ControllerSpec::GravityCompensation => Box::new(baseline::GravityCompensation::new(model)),
        ControllerSpec::Paper000OptimalGrasping(g) => Box::new(paper000::Paper000::optimal_grasping(model, g)?),
        ControllerSpec::Paper000Orientation(g) => Box::new(paper000::Paper000::orientation(model, g)?),
        ControllerSpec::Paper000Gravity(g) => Box::new(paper000::Paper000::gravity(model, g)?),
        ControllerSpec::Paper000Synergy(g) => Box::new(paper000::Paper000::synergy(model, g)?),
        ControllerSpec::Paper000MeasuredAngle(g) => Box::new(paper000::Paper000::measured_angle(model, g)?),
        ControllerSpec::Paper001PivotStop(g) => Box::new(paper001_pivot::Paper001Pivot::stop(model, g)?),
        ControllerSpec::Paper001PivotPosture(g) => Box::new(paper001_pivot::Paper001Pivot::posture(model, g)?),
        ControllerSpec::Paper001PinchGrasp(g) => Box::new(paper001_pinch::Paper001Pinch::grasp(model, g)?),
        ControllerSpec::Paper001PinchOrientation(g) => Box::new(paper001_pinch::Paper001Pinch::orientation(model, g)?),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<ControllerSpec, toml::de::Error> {
        toml::from_str(text)
    }

    #[test]
    fn every_law_parses_by_name_with_the_paper_defaults() {
        let names = [
            "paper000_optimal_grasping",
            "paper000_orientation",
            "paper000_gravity",
            "paper000_measured_angle",
            "paper001_pivot_stop",
            "paper001_pivot_posture",
            "paper001_pinch_grasp",
            "paper001_pinch_orientation",
        ];
        for name in names {
            let spec = parse(&format!("law = \"{name}\"")).unwrap_or_else(|e| panic!("{name}: {e}"));
            let back = toml::to_string(&spec).unwrap();
            assert!(back.contains(&format!("law = \"{name}\"")), "{back}");
        }
        match parse("law = \"paper000_orientation\"").unwrap() {
            ControllerSpec::Paper000Orientation(g) => assert_eq!(g, paper000::OrientationGains::default()),
            other => panic!("{other:?}"),
        }
        match parse("law = \"paper001_pivot_posture\"\ntheta_d_rad = 0.1").unwrap() {
            ControllerSpec::Paper001PivotPosture(g) => {
                assert_eq!(g.theta_d_rad, 0.1);
                assert_eq!(g.beta_n_per_rad, 3.0);
                assert_eq!(g.c_damping_nms_per_rad, 0.003);
            }
            other => panic!("{other:?}"),
        }
        let text = "law = \"paper000_synergy\"\ngamma_x_n_per_m = 10.0\ngamma_y_n_per_m = 10.0\n\
                    x_d_m = 0.09\ny_d_m = 0.22\ngrasp_target = \"printed\"";
        match parse(text).unwrap() {
            ControllerSpec::Paper000Synergy(g) => {
                assert_eq!(g.grasp_target, paper000::GraspTarget::Printed);
                assert_eq!(g.f_d_n, 2.5);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn unknown_or_missing_keys_are_errors() {
        let e = parse("law = \"paper000_orientation\"\nbeta_theta = 0.5").unwrap_err();
        assert!(e.to_string().contains("beta_theta"), "{e}");
        let e = parse("law = \"paper001_pinch_grasp\"\nf_d = 0.5").unwrap_err();
        assert!(e.to_string().contains("f_d"), "{e}");
        let e = parse("law = \"paper000_synergy\"\ngamma_x_n_per_m = 1.0").unwrap_err();
        assert!(e.to_string().contains("gamma_y_n_per_m"), "{e}");
        let e = parse("law = \"paper002\"").unwrap_err();
        assert!(e.to_string().contains("paper002"), "{e}");
    }
}
