//! The bus protocol's reference tables: every key with its publisher, payload and QoS, and the
//! encoding rules. `handsim protocol` prints them; `PROTOCOL.md` (the specification) holds the
//! same text between `<!-- keys -->` / `<!-- encoding -->` markers, which a test compares, and
//! the keys are built with [`handsim_schemas::keys`], so that neither copy can drift.

use handsim_schemas::keys;

/// Placeholder of the session name in [`key_table`].
const SESSION: &str = "<s>";

/// One key of the bus.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeyDoc {
    /// The key, with `<s>` for the session and `<…>` for the other variable chunks.
    pub key: String,
    pub publisher: &'static str,
    /// The message (its name in `handsim schema`), or what else the key carries.
    pub payload: &'static str,
    /// Reliability, congestion control and express of its publisher, as handsim declares them.
    pub qos: &'static str,
}

/// What handsim's publishers of messages declare (Zenoh's default reliability and priority;
/// `express` can be turned off with the plant's and controller's options, never by default).
const PUBLISHED: &str = "reliable, block, express";

/// Every key of a session, in protocol order.
pub fn key_table() -> Vec<KeyDoc> {
    let s = SESSION;
    let doc = |key: String, publisher, payload, qos| KeyDoc {
        key,
        publisher,
        payload,
        qos,
    };
    // The token key's variable chunks are its wildcards, in order.
    let mut placeholders = ["<id>", "<instance>"].into_iter();
    let token = keys::controller_tokens(s)
        .split('/')
        .map(|chunk| match chunk {
            "*" => placeholders.next().expect("a placeholder per wildcard"),
            chunk => chunk,
        })
        .collect::<Vec<_>>()
        .join("/");
    vec![
        doc(
            keys::description(s),
            "plant (put periodically until a controller is active; queryable: one reply per query)",
            "`description`",
            "reliable, block, express; query replies: Zenoh defaults",
        ),
        doc(keys::state(s), "plant", "`state`", PUBLISHED),
        doc(keys::command(s), "controllers", "`command`", PUBLISHED),
        doc(keys::event(s), "plant", "`event`", PUBLISHED),
        doc(
            keys::ground_truth(s),
            "plant (planar; only while someone subscribes)",
            "`ground_truth`",
            PUBLISHED,
        ),
        doc(
            keys::ground_truth_spatial(s),
            "plant (3-D; only while someone subscribes)",
            "`ground_truth_spatial`",
            PUBLISHED,
        ),
        doc(
            keys::control_active(s),
            "anyone (`handsim swap`)",
            "`activate_request`",
            "reliable, block, not express",
        ),
        doc(
            token,
            "each controller process (liveliness token)",
            "none",
            "liveliness",
        ),
        doc(keys::plant_token(s), "plant (liveliness token)", "none", "liveliness"),
        doc(
            keys::intrusion(s, "<suffix>"),
            "nobody: the plant's recorder logs there what other processes published on its key `<suffix>`",
            "the bytes heard",
            "none (a log channel)",
        ),
    ]
}

/// [`key_table`] as a Markdown table.
pub fn key_table_markdown() -> String {
    let mut out = String::from("| key | publisher | payload | QoS |\n| --- | --- | --- | --- |\n");
    for k in key_table() {
        out.push_str(&format!(
            "| `{}` | {} | {} | {} |\n",
            k.key, k.publisher, k.payload, k.qos
        ));
    }
    out
}

/// The encoding rules of every payload.
pub const ENCODING_RULES: &str = "\
- Every payload is MessagePack; Zenoh encoding `application/msgpack` (set it; the plant does not check it).
- A message is a map from field name (a string) to value, field names exactly as in `handsim schema`; the
  decoders also accept a positional array of the fields in schema order, but send maps.
- Floats are float64 (`q_rad`, `torques_nm`, every `*_m`, `*_n`, …); a decoder also reads integers and
  float32 there. `k`, `time_ns`, every `*_ns`, counts and indices (`joint_count`, `dof`, `link`, `index`)
  are unsigned integers (never floats, never negative).
  Strings are UTF-8 strings; lists are arrays; `[x, y]`-style fixed vectors are arrays of that length.
- An absent optional value is `nil`. What the plant publishes carries every field (`nil` where absent);
  a command may leave out `instance` and `signals` (`signals`: `[[name, value], …]` pairs).
- Tagged enums are maps with the tag beside the variant's fields: events by `event`
  (`{\"event\": \"run_finished\", \"k\": 20, \"reason\": {\"kind\": \"completed\"}}`), reasons by `kind`.
- Decoders ignore fields they do not know; a missing required field, a wrong type, a negative or float
  `k`, or a payload that is not a map (or array) is an error: a command that does not decode is rejected
  `undecodable`.
- Session names, controller ids and instances are single key chunks: 1 to 64 of `A-Z a-z 0-9 - _ .`.
";

/// What `handsim protocol` prints: the key table and the encoding rules.
pub fn reference() -> String {
    format!(
        "handsim bus protocol, schema version {} (the specification: PROTOCOL.md; the messages: `handsim schema`)\n\n\
         Keys\n\n{}\nEncoding\n\n{}",
        handsim_schemas::SCHEMA_VERSION,
        key_table_markdown(),
        ENCODING_RULES
    )
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    fn repo_file(path: &str) -> String {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(path);
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    }

    /// The text of PROTOCOL.md between `<!-- name -->` and `<!-- /name -->`.
    fn section(text: &str, name: &str) -> String {
        let (begin, end) = (format!("<!-- {name} -->\n"), format!("<!-- /{name} -->"));
        let start = text
            .find(&begin)
            .unwrap_or_else(|| panic!("PROTOCOL.md has no {begin:?}"))
            + begin.len();
        let stop = text[start..]
            .find(&end)
            .unwrap_or_else(|| panic!("PROTOCOL.md has no {end:?}"));
        text[start..start + stop].to_string()
    }

    #[test]
    fn protocol_md_holds_the_printed_key_table_and_encoding_rules_verbatim() {
        let mut protocol = repo_file("PROTOCOL.md");
        if std::env::var_os("HANDSIM_BLESS_PROTOCOL").is_some() {
            // Rewrites the file's copy of the key table (after a change of keys.rs).
            let old = section(&protocol, "keys");
            protocol = protocol.replacen(&old, &key_table_markdown(), 1);
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../PROTOCOL.md");
            std::fs::write(path, &protocol).unwrap();
        }
        assert_eq!(
            section(&protocol, "keys"),
            key_table_markdown(),
            "PROTOCOL.md's key table differs from `handsim protocol`'s: paste the printed one \
             (or run this test with HANDSIM_BLESS_PROTOCOL=1)"
        );
        assert_eq!(section(&protocol, "encoding"), ENCODING_RULES);
        let printed = reference();
        assert!(printed.contains(&key_table_markdown()) && printed.contains(ENCODING_RULES));
    }

    #[test]
    fn every_key_chunk_of_schemas_keys_rs_is_in_the_table() {
        // Every `pub const NAME: &str = "chunk";` of keys.rs but the root and the default session.
        let source = repo_file("schemas/src/keys.rs");
        let chunks: Vec<&str> = source
            .lines()
            .filter_map(|l| l.strip_prefix("pub const ")?.split_once(": &str = \""))
            .filter(|(name, _)| !matches!(*name, "ROOT" | "DEFAULT_SESSION"))
            .map(|(_, value)| value.trim_end_matches("\";"))
            .collect();
        assert!(chunks.len() >= 10, "{chunks:?}");
        let table = key_table();
        for chunk in chunks {
            assert!(
                table.iter().any(|k| k.key.contains(&format!("/{chunk}"))),
                "keys.rs's {chunk:?} is not in the key table"
            );
        }
        // Every key but the intrusion channel is a key of the session the plant or a controller
        // declares; the table's are built with the functions of keys.rs.
        assert!(table
            .iter()
            .all(|k| k.key.starts_with(&format!("{}/{SESSION}/", keys::ROOT))));
        let token = table.iter().find(|k| k.key.contains(keys::CONTROLLERS)).unwrap();
        assert_eq!(
            token.key.replace("<id>", "*").replace("<instance>", "*"),
            keys::controller_tokens(SESSION)
        );
    }
}
