//! Every message crossing the partition boundary survives a postcard round trip unchanged (the
//! property recording and replay rely on), including the 82-element covariance diagonal.

use interfaces::msgs::{ActuatorCmd, SensorFrame, Telemetry};

fn round_trip<T: serde::Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug>(x: &T) -> usize {
    let bytes = postcard::to_stdvec(x).unwrap();
    let back: T = postcard::from_bytes(&bytes).unwrap();
    assert_eq!(&back, x);
    bytes.len()
}

#[test]
fn sensor_frames_commands_and_telemetry_round_trip_through_postcard() {
    let s = tests::baseline();
    let cfg = fsw::partition::PartitionConfig::from_scenario(&s);
    let mut plant = sim::plant::Plant::new(&s, 3, 0, true);
    let mut part = Box::new(fsw::partition::Partition::new(cfg, harness::initial_estimate(&s), None).unwrap());
    let mut sizes = [0usize; 3];
    for _ in 0..600 {
        let sf: SensorFrame = plant.sensor_frame();
        sizes[0] = sizes[0].max(round_trip(&sf));
        let out = part.step(&sf);
        let cmd: ActuatorCmd = out.cmd;
        let tel: Telemetry = out.telemetry;
        sizes[1] = sizes[1].max(round_trip(&cmd));
        sizes[2] = sizes[2].max(round_trip(&tel));
        plant.step(&cmd);
    }
    println!("largest encodings: sensor frame {} B, command {} B, telemetry {} B", sizes[0], sizes[1], sizes[2]);
    // The covariance diagonal alone is 82 × 8 bytes, written without a length prefix.
    assert!(sizes[2] > 82 * 8);
}
