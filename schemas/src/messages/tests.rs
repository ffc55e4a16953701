use super::*;
use crate::{all_schemas, SCHEMA_VERSION};
use serde::de::DeserializeOwned;

fn encode<T: Serialize>(value: &T) -> Vec<u8> {
    rmp_serde::to_vec_named(value).expect("encodes")
}

fn round_trip<T: Serialize + DeserializeOwned + PartialEq + std::fmt::Debug>(value: &T) -> Vec<u8> {
    let bytes = encode(value);
    let back: T = rmp_serde::from_slice(&bytes).expect("decodes");
    assert_eq!(&back, value);
    bytes
}

fn description() -> Description {
    Description {
        schema_version: SCHEMA_VERSION,
        session: "s".into(),
        scenario: "paper000_grasp".into(),
        control_period_ns: 1_000_000,
        fingers: vec![
            FingerDescription {
                name: "left".into(),
                joints: vec!["left.q1".into(), "left.q2".into()],
                dof: 2,
                tip_radius_m: 0.02,
            },
            FingerDescription {
                name: "right".into(),
                joints: vec!["right.q1".into()],
                dof: 1,
                tip_radius_m: 0.02,
            },
        ],
        joint_count: 3,
        object: ObjectKind::Disc,
        object_geometry: ObjectGeometry {
            radius_m: Some(0.05),
            faces: vec![FaceGeometry {
                normal_in_object: [-1.0, 0.0],
                offset_m: 0.03,
            }],
        },
        sensors: Sensors {
            object_position: true,
            object_angle: false,
        },
        space: Space::Planar,
        instance: "0f3a".into(),
    }
}

fn state() -> State {
    State {
        k: 42,
        time_ns: 42_000_000,
        active_controller: "pd".into(),
        q_rad: vec![0.75, 1.0, 0.65],
        qdot_rad_per_s: vec![-1e-300, 0.0, 3.5],
        object_position_m: Some([0.075, 0.21]),
        object_angle_rad: None,
        object_angular_velocity_rad_per_s: None,
        object_3d: None,
        instance: "0f3a".into(),
    }
}

fn spatial_state() -> State {
    State {
        object_position_m: None,
        object_3d: Some(ObjectState3d {
            position_in_world_m: Some([0.0, 0.1, 0.2]),
            velocity_in_world_m_per_s: Some([1e-3, 0.0, -2e-3]),
            orientation_wxyz: None,
            angular_velocity_in_world_rad_per_s: None,
        }),
        ..state()
    }
}

fn spatial_ground_truth() -> SpatialGroundTruth {
    SpatialGroundTruth {
        k: 3,
        time_ns: 3_000_000,
        q_rad: vec![0.1, 0.2, 0.3],
        qdot_rad_per_s: vec![0.0, -0.1, 0.2],
        torques_nm: vec![0.01, 0.02, 0.03],
        controller_id: Some("paper002".into()),
        object: ObjectTruth3d {
            position_in_world_m: [0.0, 0.1, 0.2],
            orientation_wxyz: [1.0, 0.0, 0.0, 0.0],
            velocity_in_world_m_per_s: [0.0; 3],
            angular_velocity_in_world_rad_per_s: [0.0, 0.0, 0.5],
        },
        tips: vec![SpatialTipTruth {
            joints_in_world_m: vec![[0.0; 3], [0.0, 0.0, 0.05]],
            tip_center_in_world_m: [0.0, 0.03, 0.08],
        }],
        contacts: vec![SpatialContactTruth {
            finger: "left".into(),
            normal_force_n: 1.5,
            tangential_force_n: [0.1, -0.2],
            contact_frame_x_in_world: [1.0, 0.0, 0.0],
            spin_moment_nm: 1e-4,
            friction_cone_ratio: f64::INFINITY,
            contact_point_in_world_m: [0.0, 0.04, 0.08],
            normal_in_world: [0.0, 1.0, 0.0],
            eta_rad: [0.1, 0.2, 0.3, 0.4, 0.5],
            penetration_m: 1e-16,
        }],
        energy: EnergyTruth::default(),
        residuals: SpatialResidualTruth {
            position_max_m: 1e-16,
            velocity_max_m_or_rad_per_s: 1e-15,
            no_slip_max_m_per_s: 1e-17,
            no_spin_max_rad_per_s: 1e-16,
        },
        events: Vec::new(),
        signals: vec![("u_f_1_n".into(), 1.0)],
    }
}

fn events() -> Vec<Event> {
    let id = || "pd".to_string();
    let finger = || "left".to_string();
    let mut events = vec![
        Event::ContactLost {
            finger: finger(),
            time_ns: 1,
        },
        Event::ContactRegained {
            finger: finger(),
            time_ns: 2,
            impact_loss_j: 1e-6,
        },
        Event::ContactPulling {
            finger: finger(),
            time_ns: 3,
            normal_force_n: -0.5,
        },
        Event::ContactPushing {
            finger: finger(),
            time_ns: 4,
            normal_force_n: 0.5,
        },
        Event::LinkInsideObject {
            finger: finger(),
            time_ns: 5,
            link_clearance_m: -1e-4,
        },
        Event::LinkClear {
            finger: finger(),
            time_ns: 6,
        },
        Event::ControllerJoined {
            controller_id: id(),
            instance: "1f".into(),
            k: 0,
        },
        Event::ControllerLeft {
            controller_id: id(),
            instance: "1f".into(),
            k: 9,
        },
        Event::ControllerActivated {
            controller_id: id(),
            k: 0,
        },
        Event::DeadlineMissed {
            controller_id: id(),
            k: 5,
            waited_ns: 1_000_000_000,
        },
        Event::RunPaused {
            k: 5,
            detail: "controller pd left".into(),
        },
        Event::RunResumed {
            k: 5,
            controller_id: id(),
        },
        Event::RunFinished {
            k: 2000,
            reason: FinishReason::Completed,
        },
        Event::RunFinished {
            k: 3,
            reason: FinishReason::Aborted { detail: "x".into() },
        },
        Event::RunFinished {
            k: 3,
            reason: FinishReason::PlantError {
                detail: "diverged".into(),
            },
        },
    ];
    let reasons = [
        RejectReason::Undecodable { detail: "eof".into() },
        RejectReason::WrongStep { expected: 4, got: 3 },
        RejectReason::WrongLength { expected: 4, got: 3 },
        RejectReason::NonFinite { index: 2 },
        RejectReason::NotActive { active: "pd".into() },
        RejectReason::DuplicateId,
        RejectReason::NoToken,
    ];
    for (i, reason) in reasons.into_iter().enumerate() {
        events.push(Event::CommandRejected {
            controller_id: (i > 0).then(id),
            instance: (i > 1).then(|| "c0de".to_string()),
            k: 4,
            reason,
        });
    }
    events
}

fn ground_truth() -> GroundTruth {
    GroundTruth {
        k: 7,
        time_ns: 7_000_000,
        q_rad: vec![0.1, 0.2],
        qdot_rad_per_s: vec![0.3, -0.4],
        torques_nm: vec![0.01, -0.02],
        controller_id: Some("pd".into()),
        object: Some(ObjectTruth {
            position_m: [0.075, 0.21],
            angle_rad: 0.1,
            velocity_m_per_s: [1e-3, -2e-3],
            angular_velocity_rad_per_s: 0.5,
        }),
        tips: vec![TipTruth {
            joints_in_world_m: vec![[0.0, 0.0], [0.01, 0.1]],
            tip_center_in_world_m: [0.011041, 0.202876],
            tip_angle_rad: 2.0,
            link_clearance_m: f64::INFINITY,
            finger_clearance_m: -2e-4,
            finger_force_n: 0.04,
        }],
        contacts: vec![ContactTruth {
            finger: "left".into(),
            link: None,
            along_link_m: 0.0,
            in_contact: true,
            normal_force_n: 2.5,
            tangential_force_n: 0.1,
            deformation_m: 3e-3,
            alpha_rad: -0.11093,
            distance_m: 0.064354,
            contact_point_in_world_m: [0.02, 0.2],
            normal_in_world: [0.99, 0.1],
            friction_cone_ratio: 0.04,
            slip_velocity_m_per_s: 1e-15,
            mode: ContactMode::Slip,
            friction_work_j: 2e-3,
        }],
        energy: EnergyTruth {
            kinetic_j: 1.0,
            gravity_j: 2.0,
            elastic_j: 3.0,
            total_j: 6.0,
            dissipated_j: 0.5,
            input_work_j: 0.25,
            impact_loss_j: 0.0,
            contact_friction_j: 2e-3,
            balance_error_j: 1e-12,
        },
        residuals: ResidualTruth {
            position_max_m: 1e-15,
            velocity_max_m_per_s: 1e-14,
            no_slip_max_m_per_s: 1e-14,
        },
        events: vec![Event::ContactLost {
            finger: "left".into(),
            time_ns: 7_000_000,
        }],
        signals: vec![("f_d_left_n".into(), 2.5)],
    }
}

#[test]
fn every_message_round_trips_through_named_msgpack() {
    round_trip(&description());
    round_trip(&state());
    round_trip(&spatial_state());
    round_trip(&State::default());
    round_trip(&Description {
        space: Space::Spatial,
        object: ObjectKind::Sphere,
        ..description()
    });
    round_trip(&spatial_ground_truth());
    round_trip(&Command {
        k: 3,
        controller_id: "pd".into(),
        torques_nm: vec![0.1, -0.2, 0.0],
        instance: None,
        signals: Vec::new(),
    });
    round_trip(&Command {
        k: 3,
        controller_id: "pd".into(),
        torques_nm: vec![0.1],
        instance: Some("a1b2".into()),
        signals: vec![("f_d_n".into(), 1.5)],
    });
    round_trip(&ActivateRequest {
        controller_id: "orientation".into(),
    });
    for event in events() {
        round_trip(&event);
    }
    round_trip(&ground_truth());
    round_trip(&GroundTruth {
        object: None,
        controller_id: None,
        ..ground_truth()
    });
    // Infinite cone ratio (f ≤ 0 with λ ≠ 0) survives MessagePack.
    let mut gt = ground_truth();
    gt.contacts[0].friction_cone_ratio = f64::INFINITY;
    round_trip(&gt);
}

#[test]
fn named_encoding_puts_field_names_and_tags_on_the_wire() {
    // Another language decodes by name: the map keys must be on the wire, `nil` for absent.
    let value = wire(&encode(&state()));
    let keys: Vec<String> = value.as_object().expect("a struct is a map").keys().cloned().collect();
    for key in [
        "k",
        "time_ns",
        "active_controller",
        "q_rad",
        "qdot_rad_per_s",
        "object_position_m",
        "object_angle_rad",
        "object_angular_velocity_rad_per_s",
        "instance",
    ] {
        assert!(keys.contains(&key.to_string()), "{key} missing from {keys:?}");
    }
    assert_eq!(
        value["object_angle_rad"],
        serde_json::Value::Null,
        "absent is nil, not missing"
    );
    let event = encode(&Event::CommandRejected {
        controller_id: Some("pd".into()),
        instance: Some("c0de".into()),
        k: 4,
        reason: RejectReason::WrongStep { expected: 4, got: 3 },
    });
    let json = wire(&event);
    assert_eq!(
        json,
        serde_json::json!({
            "event": "command_rejected",
            "controller_id": "pd",
            "instance": "c0de",
            "k": 4,
            "reason": {"kind": "wrong_step", "expected": 4, "got": 3}
        })
    );
    assert_eq!(wire(&encode(&ObjectKind::Pivoted)), serde_json::json!("pivoted"));
}

#[test]
fn a_reject_reasons_kind_is_its_tag_on_the_wire() {
    for event in events() {
        if let Event::CommandRejected { reason, .. } = event {
            assert_eq!(wire(&encode(&reason))["kind"], reason.kind(), "{reason:?}");
        }
    }
}

#[test]
fn a_command_with_nan_decodes_and_keeps_its_nan() {
    let bytes = encode(&Command {
        k: 1,
        controller_id: "bad".into(),
        torques_nm: vec![0.0, f64::NAN, f64::INFINITY],
        instance: None,
        signals: Vec::new(),
    });
    let back: Command = rmp_serde::from_slice(&bytes).expect("the decoder does not judge values");
    assert_eq!(back.k, 1);
    assert!(back.torques_nm[1].is_nan());
    assert_eq!(back.torques_nm[2], f64::INFINITY);
}

#[test]
fn truncated_or_foreign_payloads_fail_to_decode() {
    let bytes = encode(&Command {
        k: 1,
        controller_id: "pd".into(),
        torques_nm: vec![0.1, 0.2, 0.3, 0.4],
        instance: Some("x".into()),
        signals: Vec::new(),
    });
    for cut in 0..bytes.len() {
        assert!(
            rmp_serde::from_slice::<Command>(&bytes[..cut]).is_err(),
            "a payload cut at {cut} of {} bytes decoded",
            bytes.len()
        );
    }
    // A state is not a command (missing `controller_id`, `torques_nm`).
    assert!(rmp_serde::from_slice::<Command>(&encode(&state())).is_err());
    assert!(rmp_serde::from_slice::<Command>(b"not msgpack at all").is_err());
    let bytes = encode(&ground_truth());
    assert!(rmp_serde::from_slice::<GroundTruth>(&bytes[..bytes.len() - 1]).is_err());
}

#[test]
fn unknown_fields_are_ignored_for_forward_compatibility() {
    let extended = serde_json::json!({
        "k": 5, "controller_id": "py", "torques_nm": [1.0], "extra": {"anything": true}
    });
    let bytes = rmp_serde::to_vec_named(&extended).unwrap();
    let command: Command = rmp_serde::from_slice(&bytes).unwrap();
    assert_eq!(command.k, 5);
    assert_eq!(command.torques_nm, vec![1.0]);
    assert_eq!(command.instance, None, "instance is optional");

    // What planar plants published before the 3-D fields existed still decodes.
    let mut old_state = wire(&encode(&state()));
    old_state.as_object_mut().unwrap().remove("object_3d");
    let state_back: State = rmp_serde::from_slice(&rmp_serde::to_vec_named(&old_state).unwrap()).unwrap();
    assert_eq!(state_back, state());
    let mut old_description = wire(&encode(&description()));
    old_description.as_object_mut().unwrap().remove("space");
    let description_back: Description =
        rmp_serde::from_slice(&rmp_serde::to_vec_named(&old_description).unwrap()).unwrap();
    assert_eq!(description_back.space, Space::Planar);
}

fn required(schema: &serde_json::Value) -> Vec<String> {
    let mut names: Vec<String> = schema["required"]
        .as_array()
        .unwrap_or_else(|| panic!("no required list in {schema}"))
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    names.sort();
    names
}

fn sorted(names: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = names.iter().map(|s| s.to_string()).collect();
    v.sort();
    v
}

#[test]
fn json_schemas_list_the_required_fields() {
    let schemas: std::collections::BTreeMap<&str, serde_json::Value> = all_schemas()
        .into_iter()
        .map(|(name, s)| (name, serde_json::to_value(&s).unwrap()))
        .collect();
    assert_eq!(
        schemas.keys().copied().collect::<Vec<_>>(),
        [
            "activate_request",
            "command",
            "description",
            "event",
            "ground_truth",
            "ground_truth_spatial",
            "state"
        ]
    );
    assert_eq!(
        required(&schemas["description"]),
        sorted(&[
            "schema_version",
            "session",
            "scenario",
            "control_period_ns",
            "fingers",
            "joint_count",
            "object",
            "object_geometry",
            "sensors",
            "instance"
        ])
    );
    assert_eq!(
        required(&schemas["state"]),
        sorted(&[
            "k",
            "time_ns",
            "active_controller",
            "q_rad",
            "qdot_rad_per_s",
            "object_position_m",
            "object_angle_rad",
            "object_angular_velocity_rad_per_s",
            "object_3d",
            "instance"
        ])
    );
    // Decoders of older (planar) plants' descriptions read `space = planar`.
    assert!(schemas["description"]["properties"]["space"].is_object());
    assert_eq!(
        required(&schemas["ground_truth_spatial"]),
        required(&schemas["ground_truth"])
    );
    let defs = &schemas["ground_truth_spatial"]["$defs"];
    assert_eq!(required(&defs["SpatialContactTruth"]).len(), 10);
    assert_eq!(required(&defs["ObjectTruth3d"]).len(), 4);
    assert_eq!(required(&schemas["state"]["$defs"]["ObjectState3d"]).len(), 4);
    assert_eq!(
        required(&schemas["command"]),
        sorted(&["k", "controller_id", "torques_nm"])
    );
    // `instance` is optional for senders.
    assert!(schemas["command"]["properties"]["instance"].is_object());
    assert_eq!(required(&schemas["activate_request"]), sorted(&["controller_id"]));
    assert_eq!(
        required(&schemas["ground_truth"]),
        sorted(&[
            "k",
            "time_ns",
            "q_rad",
            "qdot_rad_per_s",
            "torques_nm",
            "controller_id",
            "object",
            "tips",
            "contacts",
            "energy",
            "residuals",
            "events",
            "signals"
        ])
    );
    // Required does not mean non-null: absent sensors are `nil`.
    for field in [
        "object_position_m",
        "object_angle_rad",
        "object_angular_velocity_rad_per_s",
    ] {
        let types = &schemas["state"]["properties"][field]["type"];
        assert!(
            types.as_array().is_some_and(|t| t.contains(&"null".into())),
            "{field}: {types}"
        );
    }
    let object_3d = &schemas["state"]["properties"]["object_3d"]["anyOf"];
    assert!(
        object_3d
            .as_array()
            .is_some_and(|a| a.contains(&serde_json::json!({"type": "null"}))),
        "object_3d must be nullable: {object_3d}"
    );
    let object = serde_json::to_string(&schemas["ground_truth"]["properties"]["object"]).unwrap();
    assert!(
        object.contains("null"),
        "ground_truth.object must be nullable: {object}"
    );

    // Nested definitions are in `$defs`, with their required fields too.
    let defs = &schemas["ground_truth"]["$defs"];
    assert_eq!(required(&defs["ContactTruth"]).len(), 15);
    assert_eq!(required(&defs["EnergyTruth"]).len(), 9);
    let defs = &schemas["description"]["$defs"];
    assert_eq!(
        required(&defs["FingerDescription"]),
        sorted(&["name", "joints", "dof", "tip_radius_m"])
    );
    assert_eq!(required(&defs["ObjectGeometry"]), sorted(&["radius_m", "faces"]));
    assert_eq!(
        required(&defs["FaceGeometry"]),
        sorted(&["normal_in_object", "offset_m"])
    );
    assert_eq!(required(&defs["Sensors"]), sorted(&["object_position", "object_angle"]));

    // Every event variant is one alternative, with its tag and all its fields required.
    let variants = schemas["event"]["oneOf"].as_array().expect("event is a oneOf");
    let mut tags = Vec::new();
    for v in variants {
        let tag = v["properties"]["event"]["const"]
            .as_str()
            .unwrap_or_else(|| panic!("variant without a const tag: {v}"));
        tags.push(tag.to_string());
        let req = required(v);
        assert!(req.contains(&"event".to_string()), "{tag}: {req:?}");
        let props = v["properties"].as_object().unwrap();
        assert_eq!(req.len(), props.len(), "{tag}: every field is required: {req:?}");
    }
    assert_eq!(
        tags,
        [
            "contact_lost",
            "contact_regained",
            "contact_pulling",
            "contact_pushing",
            "link_inside_object",
            "link_clear",
            "slip_started",
            "slip_stopped",
            "link_contact_started",
            "link_contact_ended",
            "controller_joined",
            "controller_left",
            "controller_activated",
            "swap_refused",
            "deadline_missed",
            "command_rejected",
            "run_paused",
            "run_resumed",
            "run_finished"
        ]
    );
    let rejected = variants
        .iter()
        .find(|v| v["properties"]["event"]["const"] == "command_rejected")
        .unwrap();
    assert_eq!(
        required(rejected),
        sorted(&["event", "controller_id", "instance", "k", "reason"])
    );
    let reasons = schemas["event"]["$defs"]["RejectReason"]["oneOf"].as_array().unwrap();
    let kinds: Vec<&str> = reasons
        .iter()
        .map(|v| v["properties"]["kind"]["const"].as_str().unwrap())
        .collect();
    assert_eq!(
        kinds,
        [
            "undecodable",
            "wrong_step",
            "wrong_length",
            "non_finite",
            "not_active",
            "duplicate_id",
            "no_token"
        ]
    );
}

/// The wire bytes read back as a generic value (MessagePack is self-describing): tests look
/// at what another language would see, not at our own types.
fn wire(bytes: &[u8]) -> serde_json::Value {
    rmp_serde::from_slice(bytes).expect("any msgpack decodes as a generic value")
}
