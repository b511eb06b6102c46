//! The layout of the command's JSON reports: an object's keys one to a
//! line, indented, as `serde_json::to_string_pretty` writes them, but an
//! array of numbers or strings on one line (`[0.0,0.29,...]`). A lap's
//! report at 20 000 points is 14 such arrays: pretty-printed one value a
//! line, the layout cost more than the numbers themselves (73 M
//! instructions of the 322 M of a `laptime` run), and 280 000 lines are no
//! easier to read than 14. An array holding objects or arrays puts each on
//! its own line, as the pretty layout does.

use serde::Serialize;
use serde_json::ser::Formatter;
use std::io::{self, Write};

/// `value` in the reports' layout (module docs).
pub fn to_string<T: Serialize + ?Sized>(value: &T) -> serde_json::Result<String> {
    let mut out = Vec::with_capacity(4096);
    let mut serializer = serde_json::Serializer::with_formatter(&mut out, Layout::default());
    value.serialize(&mut serializer)?;
    // serde_json writes only UTF-8 (its strings are escaped from &str).
    Ok(String::from_utf8(out).expect("serde_json writes UTF-8"))
}

/// An open object or array: whether anything has been written in it
/// that ends on its own line (an object's key, an array's container).
#[derive(Clone, Copy)]
struct Open {
    array: bool,
    multiline: bool,
}

#[derive(Default)]
struct Layout {
    open: Vec<Open>,
}

impl Layout {
    fn newline<W: ?Sized + Write>(&self, writer: &mut W) -> io::Result<()> {
        writer.write_all(b"\n")?;
        for _ in 0..self.open.len() {
            writer.write_all(b"  ")?;
        }
        Ok(())
    }

    /// A container starts: inside an array it takes a line of its own.
    fn begin<W: ?Sized + Write>(&mut self, writer: &mut W, array: bool) -> io::Result<()> {
        if let Some(top) = self.open.last_mut() {
            if top.array {
                top.multiline = true;
                self.newline(writer)?;
            }
        }
        self.open.push(Open {
            array,
            multiline: false,
        });
        writer.write_all(if array { b"[" } else { b"{" })
    }

    fn end<W: ?Sized + Write>(&mut self, writer: &mut W) -> io::Result<()> {
        let open = self.open.pop().expect("a container ends after it began");
        if open.multiline {
            self.newline(writer)?;
        }
        writer.write_all(if open.array { b"]" } else { b"}" })
    }
}

impl Formatter for Layout {
    fn begin_array<W: ?Sized + Write>(&mut self, writer: &mut W) -> io::Result<()> {
        self.begin(writer, true)
    }

    fn end_array<W: ?Sized + Write>(&mut self, writer: &mut W) -> io::Result<()> {
        self.end(writer)
    }

    fn begin_array_value<W: ?Sized + Write>(
        &mut self,
        writer: &mut W,
        first: bool,
    ) -> io::Result<()> {
        if first {
            Ok(())
        } else {
            writer.write_all(b",")
        }
    }

    fn end_array_value<W: ?Sized + Write>(&mut self, _writer: &mut W) -> io::Result<()> {
        Ok(())
    }

    fn begin_object<W: ?Sized + Write>(&mut self, writer: &mut W) -> io::Result<()> {
        self.begin(writer, false)
    }

    fn end_object<W: ?Sized + Write>(&mut self, writer: &mut W) -> io::Result<()> {
        self.end(writer)
    }

    fn begin_object_key<W: ?Sized + Write>(
        &mut self,
        writer: &mut W,
        first: bool,
    ) -> io::Result<()> {
        if !first {
            writer.write_all(b",")?;
        }
        if let Some(top) = self.open.last_mut() {
            top.multiline = true;
        }
        self.newline(writer)
    }

    fn end_object_key<W: ?Sized + Write>(&mut self, _writer: &mut W) -> io::Result<()> {
        Ok(())
    }

    fn begin_object_value<W: ?Sized + Write>(&mut self, writer: &mut W) -> io::Result<()> {
        writer.write_all(b": ")
    }

    fn end_object_value<W: ?Sized + Write>(&mut self, _writer: &mut W) -> io::Result<()> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{json, Value};

    #[test]
    fn reports_read_back_as_the_same_value_with_scalar_arrays_on_one_line() {
        let value = json!({
            "lap_time_s": 129.86961390656015,
            "speed_mps": [0.0, 0.1, 1e-300, -2.5],
            "limits": ["drive", "ellipse"],
            "empty": [],
            "none": {},
            "history": [{"i": 0, "best": [1.0, 2.0]}, {"i": 1, "best": []}],
            "nested": [[1, 2], [3]],
            "text": "a \"quoted\" line\nand a second",
        });
        let text = to_string(&value).unwrap();
        // The independent truth: serde_json's own reader.
        assert_eq!(serde_json::from_str::<Value>(&text).unwrap(), value);
        let lines: Vec<&str> = text.lines().collect();
        assert!(
            lines.contains(&r#"  "speed_mps": [0.0,0.1,1e-300,-2.5],"#),
            "{text}"
        );
        assert!(
            lines.contains(&r#"  "limits": ["drive","ellipse"],"#),
            "{text}"
        );
        assert!(lines.contains(&r#"  "empty": [],"#) && lines.contains(&r#"  "none": {},"#));
        // Containers in an array take a line each, indented under it.
        assert!(lines.contains(&r#"  "history": ["#), "{text}");
        assert!(lines.contains(&r#"    {"#) && lines.contains(&r#"      "best": [1.0,2.0],"#));
        assert!(
            lines.contains(&r#"    [1,2],"#) && lines.contains(&r#"    [3]"#),
            "{text}"
        );
        assert_eq!((lines[0], *lines.last().unwrap()), ("{", "}"));
    }
}
