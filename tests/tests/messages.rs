//! Every message crossing the partition boundary survives a postcard round trip unchanged (the
//! property recording and replay rely on), including the 82-element covariance diagonal.

use interfaces::msgs::{ActuatorCmd, SensorFrame, Telemetry};

fn round_trip<T: serde::Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug>(x: &T) {
    let bytes = postcard::to_stdvec(x).unwrap();
    let back: T = postcard::from_bytes(&bytes).unwrap();
    assert_eq!(&back, x);
}

#[test]
fn sensor_frames_commands_and_telemetry_round_trip_through_postcard() {
    let s = tests::baseline();
    let mut part = Box::new(harness::flight_software(&s).unwrap());
    let mut plant = harness::run::PlantLoop::new(&s, 3, 0, Some(600));
    let mut frames = 0;
    while let Some((sf, truth)) = plant.next_frame() {
        round_trip::<SensorFrame>(&sf);
        let out = part.step(&sf);
        round_trip::<ActuatorCmd>(&out.cmd);
        round_trip::<Telemetry>(&out.telemetry);
        frames += 1;
        assert!(plant.apply(&truth, &out.cmd, &out.telemetry).is_none(), "the run ended in its first 600 frames");
    }
    assert_eq!(frames, 600);
}
