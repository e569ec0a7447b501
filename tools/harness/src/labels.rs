//! The outputs' one language, for values a program holds positionally: in human-readable formats
//! (JSON, TOML) a vector is an object whose keys name each component with its unit, a list of
//! (name, value) pairs is an object keyed by the names; in binary formats (postcard: shards, IPC
//! reports) they stay as they are, so no binary layout changes. Use with `#[serde(with = ...)]`.
//!
//! The words: landing-frame and LVLH axes `downrange`, `crossrange`, `up`; body axes `x`, `y`,
//! `z`; units as suffixes (`_m`, `_m_s`, `_m_s2`, `_s`, `_rad`, `_deg`, `_arcsec`).

use serde::de::Deserializer;
use serde::ser::Serializer;
use serde::{Deserialize, Serialize};

/// Serializes `v` as an object of `keys` (in order).
pub fn serialize_keyed<S: Serializer, T: Serialize>(keys: &[&str], v: &[T], s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let mut m = s.serialize_map(Some(keys.len()))?;
    for (k, x) in keys.iter().zip(v) {
        m.serialize_entry(k, x)?;
    }
    m.end()
}

/// The inverse of [`serialize_keyed`]: every key required, no other accepted.
pub fn deserialize_keyed<'de, D: Deserializer<'de>, T: Deserialize<'de>, const N: usize>(
    keys: &'static [&'static str; N],
    d: D,
) -> Result<[T; N], D::Error> {
    use serde::de::Error;
    let mut m = std::collections::BTreeMap::<String, T>::deserialize(d)?;
    let mut out = Vec::with_capacity(N);
    for k in keys {
        out.push(m.remove(*k).ok_or_else(|| D::Error::missing_field(k))?);
    }
    if let Some(k) = m.keys().next() {
        return Err(D::Error::unknown_field(k, keys));
    }
    out.try_into().map_err(|_| D::Error::invalid_length(N, &"the labelled components"))
}

/// A module for `#[serde(with = ...)]` that writes `[T; N]` as an object with the given keys in
/// human-readable formats and as the array otherwise.
macro_rules! labelled {
    ($(#[$doc:meta])* $name:ident: [$t:ty; $n:literal] = [$($k:literal),+ $(,)?]) => {
        $(#[$doc])*
        pub mod $name {
            use super::*;

            /// The keys, in the array's order.
            pub const KEYS: [&str; $n] = [$($k),+];

            /// Serializes the array as the labelled object (human-readable formats) or as is.
            pub fn serialize<S: Serializer>(v: &[$t; $n], s: S) -> Result<S::Ok, S::Error> {
                if s.is_human_readable() { serialize_keyed(&KEYS, v, s) } else { v.serialize(s) }
            }

            /// The inverse of [`serialize`].
            pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[$t; $n], D::Error> {
                if d.is_human_readable() { deserialize_keyed(&KEYS, d) } else { <[$t; $n]>::deserialize(d) }
            }
        }
    };
}

labelled!(
    /// A position in the landing frame or LVLH \[m\].
    lf_m: [f64; 3] = ["downrange_m", "crossrange_m", "up_m"]
);
labelled!(
    /// A velocity in the landing frame or LVLH \[m/s\].
    lf_m_s: [f64; 3] = ["downrange_m_s", "crossrange_m_s", "up_m_s"]
);
labelled!(
    /// Position and velocity, LVLH \[m, m/s\].
    pos_vel: [f64; 6] = ["pos_downrange_m", "pos_crossrange_m", "pos_up_m", "vel_downrange_m_s", "vel_crossrange_m_s", "vel_up_m_s"]
);
labelled!(
    /// Position and velocity (LVLH) and attitude (body) \[m, m/s, rad\].
    pos_vel_att: [f64; 9] = [
        "pos_downrange_m", "pos_crossrange_m", "pos_up_m", "vel_downrange_m_s", "vel_crossrange_m_s", "vel_up_m_s",
        "att_x_rad", "att_y_rad", "att_z_rad",
    ]
);
labelled!(
    /// The two ends of an interval of a dimensionless statistic.
    bounds: [f64; 2] = ["lower", "upper"]
);
labelled!(
    /// A dimensionless statistic (a fraction) per axis of the navigation error: position and
    /// velocity LVLH, attitude body.
    axes9: [f64; 9] = [
        "pos_downrange", "pos_crossrange", "pos_up", "vel_downrange", "vel_crossrange", "vel_up", "att_x", "att_y", "att_z",
    ]
);
labelled!(
    /// A count per axis of the navigation error (the keys of [`axes9`]).
    axes9_counts: [u64; 9] = [
        "pos_downrange", "pos_crossrange", "pos_up", "vel_downrange", "vel_crossrange", "vel_up", "att_x", "att_y", "att_z",
    ]
);
labelled!(
    /// LVLH components and the magnitude of a vector quantity's 3σ (the unit the enclosing key's).
    lvlh_magnitude: [f64; 4] = ["downrange", "crossrange", "up", "magnitude"]
);
labelled!(
    /// Body components and the magnitude of a vector quantity's 3σ (the unit the enclosing key's).
    body_magnitude: [f64; 4] = ["x", "y", "z", "magnitude"]
);
labelled!(
    /// Runs that failed their verdict, by kind.
    verdict_failures: [u64; 3] = ["no_touchdown", "contact_limits", "health_limits"]
);

/// `[T; 3]` of the position, velocity and attitude blocks as `{"position", "velocity",
/// "attitude"}` (human-readable formats) or as is.
pub mod blocks {
    use super::*;

    /// The keys, in the array's order.
    pub const KEYS: [&str; 3] = ["position", "velocity", "attitude"];

    /// Serializes the array as the labelled object (human-readable formats) or as is.
    pub fn serialize<S: Serializer, T: Serialize>(v: &[T; 3], s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() { serialize_keyed(&KEYS, v, s) } else { v.serialize(s) }
    }

    /// The inverse of [`serialize`].
    pub fn deserialize<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<[T; 3], D::Error> {
        if d.is_human_readable() { deserialize_keyed(&KEYS, d) } else { <[T; 3]>::deserialize(d) }
    }
}

/// `Vec<(String, T)>` as an object keyed by the names (human-readable formats) or as is.
pub mod named {
    use super::*;

    /// Serializes the pairs as an object in their order.
    pub fn serialize<S: Serializer, T: Serialize>(v: &[(String, T)], s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            use serde::ser::SerializeMap;
            let mut m = s.serialize_map(Some(v.len()))?;
            for (k, x) in v {
                m.serialize_entry(k, x)?;
            }
            m.end()
        } else {
            v.serialize(s)
        }
    }

    /// The inverse of [`serialize`]: the entries in the object's order.
    pub fn deserialize<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<Vec<(String, T)>, D::Error> {
        struct InOrder<T>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for InOrder<T> {
            type Value = Vec<(String, T)>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("an object of named values")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut a: A) -> Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = a.next_entry::<String, T>()? {
                    out.push((k, v));
                }
                Ok(out)
            }
        }
        if d.is_human_readable() {
            d.deserialize_map(InOrder(std::marker::PhantomData))
        } else {
            Vec::<(String, T)>::deserialize(d)
        }
    }
}

#[cfg(test)]
mod tests {
    use serde::{Deserialize, Serialize};

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct S {
        #[serde(with = "super::lf_m")]
        p: [f64; 3],
        #[serde(with = "super::named")]
        c: Vec<(String, u32)>,
    }

    #[test]
    fn json_is_labelled_and_postcard_is_unchanged() {
        let s = S { p: [1.0, -2.0, 3.5], c: vec![("imu".into(), 4), ("trn".into(), 5)] };
        let j = serde_json::to_string(&s).unwrap();
        assert_eq!(j, r#"{"p":{"downrange_m":1.0,"crossrange_m":-2.0,"up_m":3.5},"c":{"imu":4,"trn":5}}"#);
        assert_eq!(serde_json::from_str::<S>(&j).unwrap(), s);
        let b = postcard::to_stdvec(&s).unwrap();
        assert_eq!(b, postcard::to_stdvec(&([1.0f64, -2.0, 3.5], vec![("imu", 4u32), ("trn", 5)])).unwrap());
        assert_eq!(postcard::from_bytes::<S>(&b).unwrap(), s);
    }
}
