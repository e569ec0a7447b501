//! The raw channels' protobuf encoding: `interfaces::msgs::{SensorFrame, ActuatorCmd}` as the
//! messages `lander.SensorFrame` and `lander.ActuatorCmd` of `tools/sil/proto/lander.proto`,
//! with the schema ([`descriptor_set`]) embedded in every recording, so any protobuf reader
//! decodes the frames the flight software flew.
//!
//! Every field is written whatever its value (proto2 `required` scalars, packed `repeated
//! double` vectors of fixed length), so an f64 keeps its bits through the file (-0.0 and NaN
//! payloads included) and `lander replay` reproduces a run bit for bit. [`decode_sensor_frame`]
//! and [`decode_actuator_cmd`] refuse a vector of the wrong length, naming the field.

use anyhow::{Result, bail};
use interfaces::conventions::TimeNs;
use interfaces::msgs::{ActuatorCmd, ImuSample, PhaseCode, Sample, SensorFrame};
use prost::Message;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FieldOptions, FileDescriptorProto, FileDescriptorSet};

/// The protobuf package of the raw channels' messages.
pub const PACKAGE: &str = "lander";
/// The `.proto` file the schema is documented in (its name in the embedded descriptor).
pub const PROTO_FILE: &str = "lander.proto";
/// Schema name (fully qualified message name) of `/sil/sensor_frame`.
pub const SENSOR_FRAME_SCHEMA: &str = "lander.SensorFrame";
/// Schema name (fully qualified message name) of `/sil/actuator_cmd`.
pub const ACTUATOR_CMD_SCHEMA: &str = "lander.ActuatorCmd";

#[derive(Clone, PartialEq, Message)]
struct PbSample {
    #[prost(uint32, required, tag = "1")]
    present: u32,
    #[prost(uint32, required, tag = "2")]
    reserved: u32,
    #[prost(uint64, required, tag = "3")]
    time_ns: u64,
    #[prost(double, repeated, packed = "true", tag = "4")]
    value: Vec<f64>,
}

#[derive(Clone, PartialEq, Message)]
struct PbImuSample {
    #[prost(uint32, required, tag = "1")]
    present: u32,
    #[prost(uint32, required, tag = "2")]
    reserved: u32,
    #[prost(uint64, required, tag = "3")]
    time_ns: u64,
    #[prost(double, repeated, packed = "true", tag = "4")]
    delta_theta_body_rad: Vec<f64>,
    #[prost(double, repeated, packed = "true", tag = "5")]
    delta_v_body_m_s: Vec<f64>,
}

#[derive(Clone, PartialEq, Message)]
struct PbSensorFrame {
    #[prost(uint64, required, tag = "1")]
    frame: u64,
    #[prost(uint64, required, tag = "2")]
    time_ns: u64,
    #[prost(message, required, tag = "3")]
    imu: PbImuSample,
    #[prost(message, required, tag = "4")]
    star_tracker: PbSample,
    #[prost(message, required, tag = "5")]
    altimeter_m: PbSample,
    #[prost(message, required, tag = "6")]
    trn_body_m: PbSample,
    #[prost(message, required, tag = "7")]
    velocimeter_body_m_s: PbSample,
    #[prost(message, required, tag = "8")]
    hda_body_m: PbSample,
}

#[derive(Clone, PartialEq, Message)]
struct PbActuatorCmd {
    #[prost(uint64, required, tag = "1")]
    frame: u64,
    #[prost(uint64, required, tag = "2")]
    time_ns: u64,
    #[prost(double, repeated, packed = "true", tag = "3")]
    thrust_accel_body_m_s2: Vec<f64>,
    #[prost(double, repeated, packed = "true", tag = "4")]
    torque_body_n_m: Vec<f64>,
    #[prost(uint32, required, tag = "5")]
    phase: u32,
    #[prost(uint32, required, tag = "6")]
    flags: u32,
    #[prost(uint64, required, tag = "7")]
    step_wall_ns: u64,
}

fn sample<const N: usize>(s: &Sample<[f64; N]>) -> PbSample {
    PbSample { present: s.present, reserved: s.reserved, time_ns: s.time.0, value: s.value.to_vec() }
}

fn scalar_sample(s: &Sample<f64>) -> PbSample {
    PbSample { present: s.present, reserved: s.reserved, time_ns: s.time.0, value: vec![s.value] }
}

fn array<const N: usize>(v: &[f64], field: &str) -> Result<[f64; N]> {
    match <[f64; N]>::try_from(v) {
        Ok(a) => Ok(a),
        Err(_) => bail!("{field}: {} components, the schema has {N}", v.len()),
    }
}

fn from_sample<const N: usize>(s: &PbSample, field: &str) -> Result<Sample<[f64; N]>> {
    Ok(Sample { present: s.present, reserved: s.reserved, time: TimeNs(s.time_ns), value: array(&s.value, field)? })
}

/// The protobuf encoding of a sensor frame.
pub fn encode_sensor_frame(f: &SensorFrame) -> Vec<u8> {
    let imu = &f.imu;
    PbSensorFrame {
        frame: f.frame,
        time_ns: f.time.0,
        imu: PbImuSample {
            present: imu.present,
            reserved: imu.reserved,
            time_ns: imu.time.0,
            delta_theta_body_rad: imu.value.delta_theta_body_rad.to_vec(),
            delta_v_body_m_s: imu.value.delta_v_body_m_s.to_vec(),
        },
        star_tracker: sample(&f.star_tracker),
        altimeter_m: scalar_sample(&f.altimeter_m),
        trn_body_m: sample(&f.trn_body_m),
        velocimeter_body_m_s: sample(&f.velocimeter_body_m_s),
        hda_body_m: sample(&f.hda_body_m),
    }
    .encode_to_vec()
}

/// A sensor frame from its protobuf encoding.
pub fn decode_sensor_frame(bytes: &[u8]) -> Result<SensorFrame> {
    let p = PbSensorFrame::decode(bytes).map_err(|e| anyhow::anyhow!("{SENSOR_FRAME_SCHEMA}: {e}"))?;
    let imu = &p.imu;
    let [altimeter] = array::<1>(&p.altimeter_m.value, "SensorFrame.altimeter_m.value")?;
    Ok(SensorFrame {
        frame: p.frame,
        time: TimeNs(p.time_ns),
        imu: Sample {
            present: imu.present,
            reserved: imu.reserved,
            time: TimeNs(imu.time_ns),
            value: ImuSample {
                delta_theta_body_rad: array(&imu.delta_theta_body_rad, "SensorFrame.imu.delta_theta_body_rad")?,
                delta_v_body_m_s: array(&imu.delta_v_body_m_s, "SensorFrame.imu.delta_v_body_m_s")?,
            },
        },
        star_tracker: from_sample(&p.star_tracker, "SensorFrame.star_tracker.value")?,
        altimeter_m: Sample {
            present: p.altimeter_m.present,
            reserved: p.altimeter_m.reserved,
            time: TimeNs(p.altimeter_m.time_ns),
            value: altimeter,
        },
        trn_body_m: from_sample(&p.trn_body_m, "SensorFrame.trn_body_m.value")?,
        velocimeter_body_m_s: from_sample(&p.velocimeter_body_m_s, "SensorFrame.velocimeter_body_m_s.value")?,
        hda_body_m: from_sample(&p.hda_body_m, "SensorFrame.hda_body_m.value")?,
    })
}

/// The protobuf encoding of a command.
pub fn encode_actuator_cmd(c: &ActuatorCmd) -> Vec<u8> {
    PbActuatorCmd {
        frame: c.frame,
        time_ns: c.time.0,
        thrust_accel_body_m_s2: c.thrust_accel_body_m_s2.to_vec(),
        torque_body_n_m: c.torque_body_n_m.to_vec(),
        phase: c.phase.0,
        flags: c.flags,
        step_wall_ns: c.step_wall_ns,
    }
    .encode_to_vec()
}

/// A command from its protobuf encoding.
pub fn decode_actuator_cmd(bytes: &[u8]) -> Result<ActuatorCmd> {
    let p = PbActuatorCmd::decode(bytes).map_err(|e| anyhow::anyhow!("{ACTUATOR_CMD_SCHEMA}: {e}"))?;
    Ok(ActuatorCmd {
        frame: p.frame,
        time: TimeNs(p.time_ns),
        thrust_accel_body_m_s2: array(&p.thrust_accel_body_m_s2, "ActuatorCmd.thrust_accel_body_m_s2")?,
        torque_body_n_m: array(&p.torque_body_n_m, "ActuatorCmd.torque_body_n_m")?,
        phase: PhaseCode(p.phase),
        flags: p.flags,
        step_wall_ns: p.step_wall_ns,
    })
}

/// A field of the schema: name, number, type (a message type by its name).
enum Kind {
    U32,
    U64,
    Doubles,
    Message(&'static str),
}

fn message(name: &str, fields: &[(&str, i32, Kind)]) -> DescriptorProto {
    DescriptorProto {
        name: Some(name.to_owned()),
        field: fields
            .iter()
            .map(|(field, number, kind)| {
                let (ty, label, type_name) = match kind {
                    Kind::U32 => (Type::Uint32, Label::Required, None),
                    Kind::U64 => (Type::Uint64, Label::Required, None),
                    Kind::Doubles => (Type::Double, Label::Repeated, None),
                    Kind::Message(m) => (Type::Message, Label::Required, Some(format!(".{PACKAGE}.{m}"))),
                };
                FieldDescriptorProto {
                    name: Some((*field).to_owned()),
                    number: Some(*number),
                    label: Some(label as i32),
                    r#type: Some(ty as i32),
                    type_name,
                    options: matches!(kind, Kind::Doubles)
                        .then(|| FieldOptions { packed: Some(true), ..Default::default() }),
                    ..Default::default()
                }
            })
            .collect(),
        ..Default::default()
    }
}

/// The schema of the raw channels as a serialized `google.protobuf.FileDescriptorSet` (the MCAP
/// `protobuf` schema encoding): one file, `lander.proto`, no imports.
pub fn descriptor_set() -> Vec<u8> {
    use Kind::{Doubles, Message as Msg, U32, U64};
    let head = |rest: Vec<(&'static str, i32, Kind)>| {
        let mut v = vec![("present", 1, U32), ("reserved", 2, U32), ("time_ns", 3, U64)];
        v.extend(rest);
        v
    };
    let file = FileDescriptorProto {
        name: Some(PROTO_FILE.to_owned()),
        package: Some(PACKAGE.to_owned()),
        syntax: Some("proto2".to_owned()),
        message_type: vec![
            message("Sample", &head(vec![("value", 4, Doubles)])),
            message("ImuSample", &head(vec![("delta_theta_body_rad", 4, Doubles), ("delta_v_body_m_s", 5, Doubles)])),
            message(
                "SensorFrame",
                &[
                    ("frame", 1, U64),
                    ("time_ns", 2, U64),
                    ("imu", 3, Msg("ImuSample")),
                    ("star_tracker", 4, Msg("Sample")),
                    ("altimeter_m", 5, Msg("Sample")),
                    ("trn_body_m", 6, Msg("Sample")),
                    ("velocimeter_body_m_s", 7, Msg("Sample")),
                    ("hda_body_m", 8, Msg("Sample")),
                ],
            ),
            message(
                "ActuatorCmd",
                &[
                    ("frame", 1, U64),
                    ("time_ns", 2, U64),
                    ("thrust_accel_body_m_s2", 3, Doubles),
                    ("torque_body_n_m", 4, Doubles),
                    ("phase", 5, U32),
                    ("flags", 6, U32),
                    ("step_wall_ns", 7, U64),
                ],
            ),
        ],
        ..Default::default()
    };
    FileDescriptorSet { file: vec![file] }.encode_to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit patterns a bit-for-bit replay must keep: both zeros, NaNs with payloads and signs,
    /// infinities, the smallest subnormal, the extremes.
    const SPECIAL: [u64; 9] = [
        0,
        0x8000_0000_0000_0000,
        0x7ff8_0000_0000_0001,
        0xfff4_0000_dead_beef,
        0x7ff0_0000_0000_0000,
        0xfff0_0000_0000_0000,
        1,
        0x7fef_ffff_ffff_ffff,
        0x3ff0_0000_0000_0001,
    ];

    fn frame(seed: u64) -> SensorFrame {
        let mut k = seed;
        let mut next = || {
            k = k.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            f64::from_bits(SPECIAL.get((k >> 60) as usize).copied().unwrap_or(k))
        };
        let mut s = SensorFrame { frame: seed, time: TimeNs(seed.wrapping_mul(20_000_000)), ..Default::default() };
        s.imu = Sample::new(
            TimeNs(1),
            ImuSample { delta_theta_body_rad: [next(), next(), next()], delta_v_body_m_s: [next(), next(), next()] },
        );
        s.star_tracker =
            Sample { present: 7, reserved: 3, time: TimeNs(u64::MAX), value: [next(), next(), next(), next()] };
        s.altimeter_m = Sample::new(TimeNs(2), next());
        s.trn_body_m = Sample::new(TimeNs(3), [next(), next(), next()]);
        s.velocimeter_body_m_s = Sample::new(TimeNs(4), [next(), next(), next()]);
        s.hda_body_m = Sample::new(TimeNs(5), [next(), next(), next()]);
        s
    }

    /// Bitwise equality: `PartialEq` on f64 calls NaN unequal to itself and -0.0 equal to 0.0.
    fn same_bits<T: serde::Serialize>(a: &T, b: &T) -> bool {
        postcard::to_stdvec(a).unwrap() == postcard::to_stdvec(b).unwrap()
    }

    #[test]
    fn sensor_frames_and_commands_keep_every_bit() {
        for seed in 0..2000 {
            let f = frame(seed);
            let back = decode_sensor_frame(&encode_sensor_frame(&f)).unwrap();
            assert!(same_bits(&f, &back), "seed {seed}: {f:?} → {back:?}");
            let g = f.imu.value;
            let c = ActuatorCmd {
                frame: seed,
                time: TimeNs(!seed),
                thrust_accel_body_m_s2: g.delta_theta_body_rad,
                torque_body_n_m: g.delta_v_body_m_s,
                phase: PhaseCode(seed as u32),
                flags: u32::MAX,
                step_wall_ns: seed << 20,
            };
            let back = decode_actuator_cmd(&encode_actuator_cmd(&c)).unwrap();
            assert!(same_bits(&c, &back), "seed {seed}");
        }
        // Zero values are still written (a proto3 default would be omitted and -0.0 lost).
        let zero = SensorFrame::default();
        assert!(encode_sensor_frame(&zero).len() > 100);
    }

    #[test]
    fn a_vector_of_the_wrong_length_is_refused_by_name() {
        let mut p = PbActuatorCmd::decode(encode_actuator_cmd(&ActuatorCmd::default()).as_slice()).unwrap();
        p.torque_body_n_m.push(1.0);
        let e = decode_actuator_cmd(&p.encode_to_vec()).unwrap_err().to_string();
        assert!(e.contains("ActuatorCmd.torque_body_n_m: 4 components, the schema has 3"), "{e}");
        let e = decode_sensor_frame(&[0xff, 0xff]).unwrap_err().to_string();
        assert!(e.starts_with(SENSOR_FRAME_SCHEMA), "{e}");
    }

    #[test]
    fn the_descriptor_names_both_schemas_and_decodes() {
        let set = FileDescriptorSet::decode(descriptor_set().as_slice()).unwrap();
        let names: Vec<String> = set.file[0].message_type.iter().map(|m| format!("{PACKAGE}.{}", m.name())).collect();
        assert!(names.contains(&SENSOR_FRAME_SCHEMA.to_owned()) && names.contains(&ACTUATOR_CMD_SCHEMA.to_owned()));
    }
}
