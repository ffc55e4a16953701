//! Ground truth over real Zenoh: the plant builds it only while someone subscribes (off the
//! lockstep's path, after the next state); a subscriber present from the start gets every
//! step's, once, in order, consistent with `trajectory.csv`.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use handsim_bus::client::ClientOptions;
use handsim_bus::controller_service::ControllerOptions;
use handsim_bus::services::{self as cosim, PlantRunOptions};
use handsim_bus::zenoh;
use handsim_bus::{BusConfig, Role};
use handsim_scenario::PlanarScenario as Scenario;
use handsim_schemas::{keys, GroundTruth};
use handsim_wire::codec::decode;
use zenoh::Wait;

#[test]
fn a_subscriber_gets_the_ground_truth_of_every_step_matching_the_trajectory() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/demo-disc-grasp-hold.toml");
    let scenario = Scenario::load(&path).unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let session_name = "groundtruth";
    let out = std::env::temp_dir().join(format!("handsim-ground-truth-{}", std::process::id()));
    let plant = {
        let scenario = scenario.clone();
        let options = PlantRunOptions {
            bus: BusConfig::loopback(port),
            session: session_name.into(),
            start_timeout: Duration::from_secs(20),
            pause_timeout: Some(Duration::from_secs(10)),
            out_dir: Some(out.clone()),
            ..PlantRunOptions::default()
        };
        std::thread::spawn(move || cosim::run_plant(&scenario, &options, &|_| Ok(Default::default())))
    };
    // The observer subscribes before the controller exists, so before step 0.
    let give_up = std::time::Instant::now() + Duration::from_secs(15);
    let observer = loop {
        match BusConfig::loopback(port).open(Role::Controller) {
            Ok(session) => break session,
            Err(e) => {
                assert!(std::time::Instant::now() < give_up, "no plant: {e}");
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    };
    let truths = Arc::new(Mutex::new(Vec::new()));
    let subscriber = {
        let truths = truths.clone();
        observer
            .declare_subscriber(keys::ground_truth(session_name))
            .callback(move |sample| {
                truths
                    .lock()
                    .unwrap()
                    .push(decode::<GroundTruth>(&sample.payload().to_bytes()).unwrap())
            })
            .wait()
            .unwrap()
    };
    let options = ControllerOptions {
        client: ClientOptions {
            session: session_name.into(),
            start_timeout: Duration::from_secs(20),
            ..ClientOptions::default()
        },
        idle_timeout: Some(Duration::from_secs(20)),
        ..ControllerOptions::default()
    };
    let mut law = scenario.build_law("controller").unwrap();
    cosim::run_controller(&scenario, law.as_mut(), &BusConfig::loopback(port), &options).unwrap();
    plant.join().unwrap().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    drop(subscriber);
    observer.close().wait().unwrap();

    let truths = truths.lock().unwrap();
    let steps = scenario.timing.steps;
    let ks: Vec<u64> = truths.iter().map(|t| t.k).collect();
    assert_eq!(ks, (0..=steps).collect::<Vec<_>>(), "every step's, once, in order");
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect())
        .collect();
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (q1, tau1) = (column("left.q1_rad"), column("left.tau1_nm"));
    for (k, truth) in truths.iter().enumerate() {
        // Row k holds state k and the torque answering it; ground truth k the torque that
        // led to state k (row k-1's).
        assert_eq!(truth.q_rad[0].to_bits(), rows[k][q1].to_bits(), "q at k = {k}");
        let held = if k == 0 { 0.0 } else { rows[k - 1][tau1] };
        assert_eq!(truth.torques_nm[0].to_bits(), held.to_bits(), "torque at k = {k}");
        let id = truth.controller_id.as_deref();
        assert_eq!(id, (k > 0).then_some("controller"), "k = {k}");
    }
    let _ = std::fs::remove_dir_all(&out);
}
