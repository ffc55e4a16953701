//! Where a key path (`model.fingers[1].links[0].mass_kg`) is written in a TOML source, and
//! which key path a byte offset belongs to, using the spans `toml_edit` keeps when parsing.

use std::ops::Range;

use toml_edit::{Array, ArrayOfTables, Document, InlineTable, Item, Table, Value};

/// One step of a key path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Segment {
    Key(String),
    Index(usize),
}

/// `"a.b[1][2].c"` ⇒ `[Key(a), Key(b), Index(1), Index(2), Key(c)]`.
pub fn parse_path(path: &str) -> Vec<Segment> {
    let mut segments = Vec::new();
    for part in path.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !name.is_empty() {
            segments.push(Segment::Key(name.to_string()));
        }
        while let Some(stripped) = rest.strip_prefix('[') {
            let Some(end) = stripped.find(']') else { break };
            if let Ok(i) = stripped[..end].parse() {
                segments.push(Segment::Index(i));
            }
            rest = &stripped[end + 1..];
        }
    }
    segments
}

/// Segments ⇒ `"a.b[1].c"`.
pub fn format_path(segments: &[Segment]) -> String {
    let mut out = String::new();
    for s in segments {
        match s {
            Segment::Key(k) => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(k);
            }
            Segment::Index(i) => out.push_str(&format!("[{i}]")),
        }
    }
    out
}

#[derive(Clone, Copy)]
enum Node<'a> {
    Table(&'a Table),
    Inline(&'a InlineTable),
    Array(&'a Array),
    Tables(&'a ArrayOfTables),
    Scalar(&'a Value),
}

impl<'a> Node<'a> {
    fn from_item(item: &'a Item) -> Option<Self> {
        match item {
            Item::None => None,
            Item::Value(v) => Some(Self::from_value(v)),
            Item::Table(t) => Some(Node::Table(t)),
            Item::ArrayOfTables(a) => Some(Node::Tables(a)),
        }
    }

    fn from_value(value: &'a Value) -> Self {
        match value {
            Value::Array(a) => Node::Array(a),
            Value::InlineTable(t) => Node::Inline(t),
            v => Node::Scalar(v),
        }
    }

    fn span(&self) -> Option<Range<usize>> {
        match self {
            Node::Table(t) => t.span(),
            Node::Inline(t) => t.span(),
            Node::Array(a) => a.span(),
            Node::Tables(a) => a.span(),
            Node::Scalar(v) => v.span(),
        }
    }

    /// The child at `segment`, with the span of its key when it has one.
    fn child(&self, segment: &Segment) -> Option<(Node<'a>, Option<Range<usize>>)> {
        match (self, segment) {
            (Node::Table(t), Segment::Key(k)) => {
                let (key, item) = t.get_key_value(k)?;
                Some((Node::from_item(item)?, key.span()))
            }
            (Node::Inline(t), Segment::Key(k)) => {
                let value = t.get(k)?;
                Some((Node::from_value(value), t.key(k).and_then(|key| key.span())))
            }
            (Node::Array(a), Segment::Index(i)) => Some((Node::from_value(a.get(*i)?), None)),
            (Node::Tables(a), Segment::Index(i)) => Some((Node::Table(a.get(*i)?), None)),
            _ => None,
        }
    }

    fn children(&self) -> Vec<(Segment, Option<Range<usize>>, Node<'a>)> {
        match self {
            Node::Table(t) => t
                .iter()
                .filter_map(|(k, item)| {
                    let node = Node::from_item(item)?;
                    Some((Segment::Key(k.to_string()), t.key(k).and_then(|key| key.span()), node))
                })
                .collect(),
            Node::Inline(t) => t
                .iter()
                .map(|(k, v)| {
                    (
                        Segment::Key(k.to_string()),
                        t.key(k).and_then(|key| key.span()),
                        Node::from_value(v),
                    )
                })
                .collect(),
            Node::Array(a) => a
                .iter()
                .enumerate()
                .map(|(i, v)| (Segment::Index(i), None, Node::from_value(v)))
                .collect(),
            Node::Tables(a) => a
                .iter()
                .enumerate()
                .map(|(i, t)| (Segment::Index(i), None, Node::Table(t)))
                .collect(),
            Node::Scalar(_) => Vec::new(),
        }
    }
}

/// A parsed source that answers "where is this key?" and "whose key is this offset?".
pub struct SourceMap<'s> {
    source: &'s str,
    doc: Option<Document<&'s str>>,
}

impl<'s> SourceMap<'s> {
    /// Parses `source` for its spans; a source that does not parse still maps offsets to lines.
    pub fn new(source: &'s str) -> Self {
        Self {
            source,
            doc: Document::parse(source).ok(),
        }
    }

    /// 1-based line of byte offset `offset`.
    pub fn line_of(&self, offset: usize) -> usize {
        let end = offset.min(self.source.len());
        self.source.as_bytes()[..end].iter().filter(|&&b| b == b'\n').count() + 1
    }

    /// The text of 1-based line `line`.
    pub fn line_text(&self, line: usize) -> Option<&'s str> {
        self.source.lines().nth(line.checked_sub(1)?)
    }

    /// The span where `path` is written: its key (or, for an array element, its value), or
    /// that of its deepest ancestor written in the file; `None` when not even the first
    /// segment is there.
    pub fn span_of(&self, path: &str) -> Option<Range<usize>> {
        let doc = self.doc.as_ref()?;
        let mut node = Node::Table(doc.as_table());
        let mut best = None;
        for segment in parse_path(path) {
            let Some((child, key_span)) = node.child(&segment) else {
                break;
            };
            if let Some(span) = key_span.or_else(|| child.span()) {
                best = Some(span);
            }
            node = child;
        }
        best
    }

    /// 1-based line where `path` (or its deepest written ancestor) is.
    pub fn line_of_path(&self, path: &str) -> Option<usize> {
        self.span_of(path).map(|s| self.line_of(s.start))
    }

    /// The key path whose key, value or table header most tightly encloses byte `offset`.
    pub fn path_at(&self, offset: usize) -> Option<String> {
        let doc = self.doc.as_ref()?;
        let mut best: Option<(usize, usize, Vec<Segment>)> = None;
        let mut stack = vec![(Vec::new(), Node::Table(doc.as_table()))];
        while let Some((path, node)) = stack.pop() {
            for (segment, key_span, child) in node.children() {
                let mut child_path = path.clone();
                child_path.push(segment);
                for span in [key_span, child.span()].into_iter().flatten() {
                    if span.contains(&offset) || (span.is_empty() && span.start == offset) {
                        let len = span.len();
                        let better = match &best {
                            None => true,
                            Some((l, depth, _)) => len < *l || (len == *l && child_path.len() > *depth),
                        };
                        if better {
                            best = Some((len, child_path.len(), child_path.clone()));
                        }
                    }
                }
                stack.push((child_path, child));
            }
        }
        best.map(|(_, _, p)| format_path(&p))
    }

    /// Whether `path` names a table that holds key `key` directly.
    pub fn has_key(&self, path: &str, key: &str) -> bool {
        let full = if path.is_empty() {
            key.to_string()
        } else {
            format!("{path}.{key}")
        };
        let Some(doc) = self.doc.as_ref() else { return false };
        let mut node = Node::Table(doc.as_table());
        for segment in parse_path(&full) {
            match node.child(&segment) {
                Some((child, _)) => node = child,
                None => return false,
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SRC: &str = "a = 1\n[model]\ng = 2\n[[model.fingers]]\nname = \"f\"\nq = [[1, 2], [3, 4]]\n[[model.fingers]]\nname = \"g\"\nt = { x = 1 }\n";

    #[test]
    fn paths_round_trip() {
        let p = "model.fingers[1].links[0].mass_kg";
        assert_eq!(format_path(&parse_path(p)), p);
        assert_eq!(format_path(&parse_path("initial.q_rad[0][2]")), "initial.q_rad[0][2]");
    }

    #[test]
    fn finds_lines_of_keys() {
        let map = SourceMap::new(SRC);
        assert_eq!(map.line_of_path("a"), Some(1));
        assert_eq!(map.line_of_path("model.g"), Some(3));
        assert_eq!(map.line_of_path("model.fingers[1].name"), Some(8));
        assert_eq!(map.line_of_path("model.fingers[0].q[1]"), Some(6));
        assert_eq!(map.line_of_path("model.fingers[1].t.x"), Some(9));
        // Missing leaf: the deepest ancestor written.
        assert_eq!(map.line_of_path("model.fingers[1].missing"), Some(7));
        assert_eq!(map.line_of_path("nothing"), None);
    }

    #[test]
    fn maps_offsets_to_paths() {
        let map = SourceMap::new(SRC);
        let at = |needle: &str| map.path_at(SRC.find(needle).unwrap()).unwrap();
        assert_eq!(at("g = 2"), "model.g");
        assert_eq!(at("\"g\""), "model.fingers[1].name");
        assert_eq!(at("[3, 4]"), "model.fingers[0].q[1]");
        assert!(map.has_key("model.fingers[1].t", "x"));
        assert!(!map.has_key("model.fingers[1].t", "y"));
    }
}
