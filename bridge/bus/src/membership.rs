//! Who is live on the bus, as the plant sees it: one liveliness token per controller process,
//! `handsim/<s>/controllers/<id>/<instance>`, so two processes claiming one id are two tokens
//! (liveliness would merge two equal keys into one, and hide which process left).

/// A controller process's token: the id it serves and its instance (its commands' `instance`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Token {
    pub id: String,
    pub instance: String,
}

/// The live tokens, in order of appearance.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub(crate) struct Membership {
    tokens: Vec<Token>,
}

impl Membership {
    /// Adds `token` ⇒ whether it is new (liveliness may report a token twice).
    pub fn join(&mut self, token: Token) -> bool {
        let new = !self.tokens.contains(&token);
        if new {
            self.tokens.push(token);
        }
        new
    }

    /// Removes `token` ⇒ whether it was live.
    pub fn leave(&mut self, token: &Token) -> bool {
        let before = self.tokens.len();
        self.tokens.retain(|t| t != token);
        self.tokens.len() != before
    }

    /// Whether some process holds a token under `id`.
    pub fn is_live(&self, id: &str) -> bool {
        self.tokens.iter().any(|t| t.id == id)
    }

    /// Whether process `instance` holds a token under `id`.
    pub fn holds(&self, id: &str, instance: &str) -> bool {
        self.tokens.iter().any(|t| t.id == id && t.instance == instance)
    }

    /// The id of the first token still live.
    pub fn first_id(&self) -> Option<&str> {
        self.tokens.first().map(|t| t.id.as_str())
    }

    pub fn is_empty(&self) -> bool {
        self.tokens.is_empty()
    }

    /// Whether `token` was live in this (earlier) membership.
    pub fn contains(&self, token: &Token) -> bool {
        self.tokens.contains(token)
    }

    /// The live ids, each once, in order of appearance (for messages).
    pub fn ids(&self) -> Vec<&str> {
        let mut ids: Vec<&str> = Vec::new();
        for t in &self.tokens {
            if !ids.contains(&t.id.as_str()) {
                ids.push(&t.id);
            }
        }
        ids
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn token(id: &str, instance: &str) -> Token {
        Token {
            id: id.into(),
            instance: instance.into(),
        }
    }

    #[test]
    fn two_processes_under_one_id_are_two_tokens_and_the_id_lives_while_either_does() {
        let mut m = Membership::default();
        assert!(m.join(token("pd", "a")));
        assert!(!m.join(token("pd", "a")), "a repeated report is not a new token");
        assert!(m.join(token("pd", "b")));
        assert!(m.join(token("gc", "c")));
        assert_eq!(m.ids(), ["pd", "gc"]);
        assert!(m.holds("pd", "b") && !m.holds("gc", "a"));
        assert!(m.leave(&token("pd", "a")));
        assert!(!m.leave(&token("pd", "a")), "gone already");
        assert!(m.is_live("pd"), "b still holds pd");
        assert!(m.leave(&token("pd", "b")));
        assert!(!m.is_live("pd"));
        assert_eq!(m.first_id(), Some("gc"));
        let earlier = m.clone();
        m.join(token("gc", "d"));
        assert!(earlier.contains(&token("gc", "c")) && !earlier.contains(&token("gc", "d")));
        assert!(m.leave(&token("gc", "c")) && m.leave(&token("gc", "d")) && m.is_empty());
    }
}
