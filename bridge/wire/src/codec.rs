//! MessagePack with named fields (maps keyed by field name), as every handsim client expects.

use serde::{de::DeserializeOwned, Serialize};

pub use handsim_schemas::ENCODING;

/// Why a message could not be encoded.
pub type EncodeError = rmp_serde::encode::Error;

/// Message ⇒ MessagePack bytes (named fields).
pub fn encode<T: Serialize>(message: &T) -> Result<Vec<u8>, EncodeError> {
    rmp_serde::to_vec_named(message)
}

/// MessagePack bytes ⇒ message, or a one-line reason.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    rmp_serde::from_slice(bytes).map_err(|e| e.to_string())
}

/// What the decoder accepts of a command, as PROTOCOL.md states it (encoding rules).
#[cfg(test)]
mod tests {
    use super::*;
    use handsim_schemas::Command;

    fn command() -> Command {
        Command {
            k: 7,
            controller_id: "pd".into(),
            torques_nm: vec![0.5, -1.0],
            instance: Some("9f".into()),
            signals: vec![("e_rad".into(), 0.25)],
        }
    }

    /// Encodes `fields` as a MessagePack map with named fields.
    fn named<T: Serialize>(fields: &T) -> Vec<u8> {
        rmp_serde::to_vec_named(fields).unwrap()
    }

    #[test]
    fn a_command_is_a_map_of_named_fields_and_a_positional_array_in_field_order_is_accepted_too() {
        let c = command();
        assert_eq!(decode::<Command>(&encode(&c).unwrap()), Ok(c.clone()));
        // `rmp_serde::to_vec` writes a struct as an array of its fields, in declaration order.
        let positional = rmp_serde::to_vec(&c).unwrap();
        assert_ne!(positional, encode(&c).unwrap());
        assert_eq!(decode::<Command>(&positional), Ok(c));
    }

    #[test]
    fn integers_and_float32_are_read_as_f64_torques_nil_and_absent_optionals_as_none_unknown_fields_ignored() {
        #[derive(Serialize)]
        struct Loose<'a> {
            k: u8,
            controller_id: &'a str,
            torques_nm: (i64, f32),
            instance: Option<&'a str>,
            extra_field: &'a str,
        }
        let loose = Loose {
            k: 7,
            controller_id: "pd",
            torques_nm: (-2, 0.5),
            instance: None,
            extra_field: "ignored",
        };
        let c: Command = decode(&named(&loose)).unwrap();
        assert_eq!(
            (c.k, c.torques_nm, c.instance, c.signals),
            (7, vec![-2.0, 0.5], None, vec![])
        );
        #[derive(Serialize)]
        struct Minimal<'a> {
            k: u64,
            controller_id: &'a str,
            torques_nm: [f64; 1],
        }
        let c: Command = decode(&named(&Minimal {
            k: 1,
            controller_id: "pd",
            torques_nm: [1.0],
        }))
        .unwrap();
        assert_eq!(c.instance, None, "instance and signals may be left out");
    }

    #[test]
    fn a_float_k_a_negative_k_a_missing_field_or_a_non_map_is_undecodable() {
        #[derive(Serialize)]
        struct FloatK<'a> {
            k: f64,
            controller_id: &'a str,
            torques_nm: [f64; 1],
        }
        let e = decode::<Command>(&named(&FloatK {
            k: 1.0,
            controller_id: "pd",
            torques_nm: [1.0],
        }))
        .unwrap_err();
        assert!(!e.is_empty());
        #[derive(Serialize)]
        struct NegativeK<'a> {
            k: i64,
            controller_id: &'a str,
            torques_nm: [f64; 1],
        }
        assert!(decode::<Command>(&named(&NegativeK {
            k: -1,
            controller_id: "pd",
            torques_nm: [1.0],
        }))
        .is_err());
        #[derive(Serialize)]
        struct NoTorques<'a> {
            k: u64,
            controller_id: &'a str,
        }
        let e = decode::<Command>(&named(&NoTorques {
            k: 1,
            controller_id: "pd",
        }))
        .unwrap_err();
        assert!(e.contains("torques_nm"), "{e}");
        assert!(decode::<Command>(&named(&"a string")).is_err());
        assert!(decode::<Command>(b"\xc1").is_err());
    }
}
