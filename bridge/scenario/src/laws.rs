//! The laws of a plant kind as `handsim list --laws` prints them: its [`PlantKind::LAWS`]
//! (formula, required parameters) with every other parameter and its default read off the
//! kind's controller spec, so that the defaults shown are the ones a scenario gets.

use std::fmt;

use handsim_controller::LawDoc;
use thiserror::Error;

use crate::PlantKind;

/// One parameter of a law.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Parameter {
    /// A scenario must give it.
    Required(String),
    /// Its key and default value (TOML).
    Default(String, String),
    /// Its key and what the law does without it.
    Optional(String, &'static str),
}

impl fmt::Display for Parameter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Parameter::Required(key) => write!(f, "{key} (required)"),
            Parameter::Default(key, value) => write!(f, "{key} = {value}"),
            Parameter::Optional(key, absent) => write!(f, "{key} (optional; without it {absent})"),
        }
    }
}

/// One law of one plant kind.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LawEntry {
    /// The kind's `plant` value (`planar`, `spatial`).
    pub plant: &'static str,
    pub law: &'static str,
    pub formula: &'static str,
    /// Required ones first, then those with a default, then the optional ones.
    pub parameters: Vec<Parameter>,
}

/// A [`LawDoc`] that does not fit its law's spec (a bug of the documentation).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("the documentation of law {law:?} of the {plant} plant: {problem}")]
pub struct LawDocError {
    pub plant: &'static str,
    pub law: &'static str,
    pub problem: String,
}

/// `K`'s laws, documented.
pub fn of_kind<K: PlantKind>() -> Result<Vec<LawEntry>, LawDocError> {
    K::LAWS.iter().map(entry::<K>).collect()
}

/// The entry of `doc`: its required and optional keys must parse as `K`'s spec of the law; the
/// spec's other keys are its defaults.
fn entry<K: PlantKind>(doc: &LawDoc) -> Result<LawEntry, LawDocError> {
    let problem = |problem: String| LawDocError {
        plant: K::NAME,
        law: doc.law,
        problem,
    };
    let table = |keys: &mut dyn Iterator<Item = (&str, &str)>| {
        let mut text = format!("law = {:?}\n", doc.law);
        for (key, value) in keys {
            text.push_str(&format!("{key} = {value}\n"));
        }
        toml::from_str::<K::ControllerSpec>(&text).map_err(|e| problem(e.to_string()))
    };
    let spec = table(&mut doc.required.iter().copied())?;
    table(
        &mut doc
            .required
            .iter()
            .copied()
            .chain(doc.optional.iter().map(|(key, example, _)| (*key, *example))),
    )?;
    let defaults = toml::to_string(&spec).map_err(|e| problem(e.to_string()))?;
    let required = |key: &str| doc.required.iter().any(|(k, _)| *k == key);
    let parameters = doc
        .required
        .iter()
        .map(|(key, _)| Parameter::Required(key.to_string()))
        .chain(
            defaults
                .lines()
                .filter_map(|line| line.split_once(" = "))
                .filter(|(key, _)| *key != "law" && !required(key))
                .map(|(key, value)| Parameter::Default(key.into(), value.into())),
        )
        .chain(
            doc.optional
                .iter()
                .map(|(key, _, absent)| Parameter::Optional(key.to_string(), absent)),
        )
        .collect();
    Ok(LawEntry {
        plant: K::NAME,
        law: doc.law,
        formula: doc.formula,
        parameters,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Planar, Spatial};

    /// The `law` tags of `K`'s spec, in declaration order, from serde's own list of them (the
    /// error for an unknown tag names every variant).
    fn tags<K: PlantKind>() -> Vec<String> {
        let e = toml::from_str::<K::ControllerSpec>("law = \"?\"")
            .err()
            .unwrap()
            .to_string();
        let (_, expected) = e.split_once("expected").unwrap_or_else(|| panic!("{e}"));
        expected.split('`').skip(1).step_by(2).map(String::from).collect()
    }

    fn check<K: PlantKind>() {
        let documented: Vec<&str> = K::LAWS.iter().map(|d| d.law).collect();
        assert_eq!(
            documented,
            tags::<K>(),
            "the {} laws documented are not its spec's",
            K::NAME
        );
        let entries = of_kind::<K>().unwrap();
        assert!(entries.iter().all(|e| !e.formula.is_empty()));
    }

    #[test]
    fn every_law_tag_of_each_kind_is_documented_and_its_documentation_parses() {
        check::<Planar>();
        check::<Spatial>();
        assert!(tags::<Planar>().len() >= 13 && tags::<Spatial>() == ["zero", "paper002"]);
    }

    #[test]
    fn defaults_are_the_spec_own_and_required_keys_are_named() {
        let planar = of_kind::<Planar>().unwrap();
        let joint_pd = planar.iter().find(|e| e.law == "joint_pd").unwrap();
        let shown: Vec<String> = joint_pd.parameters.iter().map(|p| p.to_string()).collect();
        assert_eq!(
            shown,
            [
                "kp_nm_per_rad (required)",
                "kd_nms_per_rad (required)",
                "target = \"at_takeover\"",
                "gravity_compensation = false",
                "target_q_rad (optional; without it the target is chosen by `target`)",
            ]
        );
        let orientation = planar.iter().find(|e| e.law == "paper000_orientation").unwrap();
        let f_d = format!(
            "f_d_n = {:?}",
            handsim_controller::paper000::OrientationGains::default().f_d_n
        );
        assert!(
            orientation.parameters.iter().any(|p| p.to_string() == f_d),
            "{orientation:?}"
        );
        let wrong = LawDoc {
            law: "joint_pd",
            formula: "τ",
            required: &[("kp", "1.0")],
            optional: &[],
        };
        let e = entry::<Planar>(&wrong).unwrap_err();
        assert!(e.to_string().contains("kp"), "{e}");
    }
}
