//! Gain validation shared by the paper laws: every key is checked once, at build time, and an
//! error names the key (`controller.<key>: …`).

use crate::ControllerError;

/// What a gain must satisfy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Rule {
    /// Any finite number (set points such as `theta_d_rad`).
    Finite,
    /// Finite and > 0 (desired forces).
    Positive,
    /// Finite and ≥ 0 (damping and stiffness gains; 0 switches the term off).
    NonNegative,
}

/// `value` ⇒ `Ok` when it satisfies `rule`, else a [`ControllerError::Gains`] naming `key`.
pub(crate) fn check(key: &str, value: f64, rule: Rule) -> Result<(), ControllerError> {
    let ok = value.is_finite()
        && match rule {
            Rule::Finite => true,
            Rule::Positive => value > 0.0,
            Rule::NonNegative => value >= 0.0,
        };
    if ok {
        return Ok(());
    }
    let what = match rule {
        Rule::Finite => "a finite number",
        Rule::Positive => "a finite number greater than 0",
        Rule::NonNegative => "a finite number, 0 or more",
    };
    Err(ControllerError::Gains {
        key: key.to_string(),
        problem: format!("{value} must be {what}"),
    })
}

/// Checks every `(key, value, rule)` in order; the first failure wins.
pub(crate) fn check_all(items: &[(&str, f64, Rule)]) -> Result<(), ControllerError> {
    items.iter().try_for_each(|&(key, value, rule)| check(key, value, rule))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_key_and_the_rule() {
        let e = check("f_d_n", -1.0, Rule::Positive).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("controller.f_d_n"), "{text}");
        assert!(text.contains("greater than 0"), "{text}");
        assert!(check("k_q_nms_per_rad", 0.0, Rule::NonNegative).is_ok());
        assert!(check("k_q_nms_per_rad", f64::NAN, Rule::NonNegative).is_err());
        assert!(check("theta_d_rad", -3.0, Rule::Finite).is_ok());
        assert!(check("theta_d_rad", f64::INFINITY, Rule::Finite).is_err());
        let e = check_all(&[("a", 1.0, Rule::Positive), ("b", 0.0, Rule::Positive)]).unwrap_err();
        assert!(matches!(e, ControllerError::Gains { ref key, .. } if key == "b"));
    }
}
