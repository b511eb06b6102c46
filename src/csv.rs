//! One reader for every delimited text file the tool takes: tracks
//! (`x_m,y_m,w_tr_right_m,w_tr_left_m`), paths (`x_m,y_m`) and racing lines
//! (TUM's `s_m;x_m;y_m;psi_rad;...`, F1TENTH's `x_m,y_m,yaw_rad,v_mps`).
//!
//! - The delimiter is `,`, `;` or a tab, found from the first row; decimal
//!   points are `.`.
//! - A header row is optional, with or without a leading `#`: the first row
//!   whose cells are not all numbers. Where there is one, columns are found
//!   by name (`x_m`, `x`, `w_tr_right_m`, ...; case and spaces ignored), so
//!   any file with those columns reads, in any order and beside others.
//!   Without one, columns are taken by position.
//! - Other rows starting with `#` are comments; blank rows are skipped.
//! - A closing row that repeats the first point (as TUM's closed
//!   trajectories end) is reported, so that a closed loop is not read with
//!   a zero-length closing segment.

use crate::geometry::Point;

/// What is wrong with a delimited file: the row (1-based) where known.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{}{message}", row.map(|r| format!("line {r}: ")).unwrap_or_default())]
pub struct CsvError {
    /// The 1-based line of the file, where the problem is on one.
    pub row: Option<usize>,
    /// What is wrong.
    pub message: String,
}

impl CsvError {
    fn at(row: usize, message: impl Into<String>) -> CsvError {
        CsvError {
            row: Some(row),
            message: message.into(),
        }
    }

    fn whole(message: impl Into<String>) -> CsvError {
        CsvError {
            row: None,
            message: message.into(),
        }
    }
}

/// A parsed table: the header names (normalised, empty without a header)
/// and the rows of cells with the file's line numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// Column names (lowercase, spaces and `#` removed), empty without a header.
    pub header: Vec<String>,
    /// The delimiter found.
    pub delimiter: char,
    /// The rows' cells (trimmed), each row with its 1-based line in the file.
    pub rows: Vec<(usize, Vec<String>)>,
}

/// Column name aliases: the first is the canonical name.
const X: &[&str] = &["x_m", "x"];
const Y: &[&str] = &["y_m", "y"];
const RIGHT: &[&str] = &["w_tr_right_m", "w_right_m", "width_right_m", "w_right"];
const LEFT: &[&str] = &["w_tr_left_m", "w_left_m", "width_left_m", "w_left"];

/// Normalises a header cell: lowercase, no spaces, no leading `#`.
fn normalise(cell: &str) -> String {
    cell.trim()
        .trim_start_matches('#')
        .trim()
        .to_ascii_lowercase()
        .replace(' ', "")
}

fn delimiter_of(line: &str) -> char {
    [';', '\t', ',']
        .into_iter()
        .find(|d| line.contains(*d))
        .unwrap_or(',')
}

impl Table {
    /// Parses `text`: delimiter, optional header, rows of cells of one
    /// count.
    pub fn parse(text: &str) -> Result<Table, CsvError> {
        let mut header = Vec::new();
        let mut delimiter = None;
        let mut rows: Vec<(usize, Vec<String>)> = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let lineno = i + 1;
            let line = raw.trim().trim_start_matches('\u{feff}');
            if line.is_empty() {
                continue;
            }
            let body = line.trim_start_matches('#');
            let d = delimiter.unwrap_or_else(|| delimiter_of(body));
            let cells: Vec<&str> = body.split(d).map(str::trim).collect();
            let first = header.is_empty() && rows.is_empty();
            if line.starts_with('#') && (!first || is_comment(&cells)) {
                continue;
            }
            delimiter = Some(d);
            let numeric = cells.iter().all(|c| c.parse::<f64>().is_ok());
            if first && !numeric && !line.starts_with('#') && is_comment(&cells) {
                return Err(CsvError::at(
                    lineno,
                    format!("`{line}` is neither a header of column names nor a row of numbers"),
                ));
            }
            if first && !numeric {
                header = cells.iter().map(|c| normalise(c)).collect();
                continue;
            }
            let n = if header.is_empty() {
                rows.first().map_or(cells.len(), |r| r.1.len())
            } else {
                header.len()
            };
            if cells.len() != n {
                return Err(CsvError::at(
                    lineno,
                    format!(
                        "{} columns, but the {} has {n}",
                        cells.len(),
                        if header.is_empty() {
                            "first row"
                        } else {
                            "header"
                        }
                    ),
                ));
            }
            rows.push((lineno, cells.iter().map(|c| c.to_string()).collect()));
        }
        if rows.is_empty() {
            return Err(CsvError::whole("no rows of numbers"));
        }
        Ok(Table {
            header,
            delimiter: delimiter.unwrap_or(','),
            rows,
        })
    }

    /// The index of the column named by one of `names`, if the file has a header.
    pub fn column(&self, names: &[&str]) -> Option<usize> {
        self.header.iter().position(|h| names.contains(&h.as_str()))
    }

    /// Columns by name where there is a header (each of `wanted` must be
    /// there), else by position (`positional`, which must fit the rows).
    fn columns(
        &self,
        wanted: &[&[&str]],
        positional: &[usize],
        what: &str,
    ) -> Result<Vec<usize>, CsvError> {
        if self.header.is_empty() {
            let n = self.rows.first().map_or(0, |r| r.1.len());
            if positional.iter().any(|&k| k >= n) {
                return Err(CsvError::whole(format!(
                    "{what}: expected at least {} columns ({}) without a header, got {n}",
                    positional.iter().max().map_or(0, |k| k + 1),
                    wanted.iter().map(|w| w[0]).collect::<Vec<_>>().join(",")
                )));
            }
            return Ok(positional.to_vec());
        }
        wanted
            .iter()
            .map(|names| {
                self.column(names).ok_or_else(|| {
                    CsvError::whole(format!(
                        "{what}: no column `{}` in the header ({})",
                        names[0],
                        self.header.join(&self.delimiter.to_string())
                    ))
                })
            })
            .collect()
    }

    /// The numbers of columns `cols` of every row; a cell that is not a
    /// finite number is an error naming its line.
    pub fn numbers(&self, cols: &[usize]) -> Result<Vec<Vec<f64>>, CsvError> {
        self.rows
            .iter()
            .map(|(lineno, cells)| {
                cols.iter()
                    .map(|&k| {
                        let c = &cells[k];
                        match c.parse::<f64>() {
                            Ok(v) if v.is_finite() => Ok(v),
                            Ok(_) => Err(CsvError::at(
                                *lineno,
                                format!("column {} is not a finite number", k + 1),
                            )),
                            Err(_) => Err(CsvError::at(*lineno, format!("`{c}` is not a number"))),
                        }
                    })
                    .collect()
            })
            .collect()
    }
}

/// A row that reads as prose, not as column names: an empty cell or one
/// with a space inside.
fn is_comment(cells: &[&str]) -> bool {
    cells
        .iter()
        .any(|c| c.is_empty() || c.contains(char::is_whitespace))
}

/// Whether the last point repeats the first (a closed loop written with
/// its closing point), to 1e-6 of the path's extent.
fn repeats_first(points: &[Point]) -> bool {
    if points.len() < 3 {
        return false;
    }
    let extent = points
        .iter()
        .fold(0.0f64, |m, p| m.max(p[0].abs()).max(p[1].abs()))
        .max(1.0);
    let (a, b) = (points[0], points[points.len() - 1]);
    (a[0] - b[0]).hypot(a[1] - b[1]) <= 1e-9 * extent
}

/// The points of a path file, and whether its last point repeated the first
/// (then it is left out: the caller decides whether the path is a loop).
#[derive(Clone, Debug, PartialEq)]
pub struct PathPoints {
    /// The points in file order, without a repeated closing point.
    pub points: Vec<Point>,
    /// Whether the file ended with the first point again.
    pub closed: bool,
}

/// Reads a path: `x_m`/`y_m` (or `x`/`y`) columns by name, else the first
/// two columns.
pub fn read_path(text: &str) -> Result<PathPoints, CsvError> {
    let table = Table::parse(text)?;
    let cols = table.columns(&[X, Y], &[0, 1], "a path")?;
    let mut points: Vec<Point> = table
        .numbers(&cols)?
        .into_iter()
        .map(|r| [r[0], r[1]])
        .collect();
    let closed = repeats_first(&points);
    if closed {
        points.pop();
    }
    Ok(PathPoints { points, closed })
}

/// The rows of a track file: center points and the widths to the right and
/// the left (m).
#[derive(Clone, Debug, PartialEq)]
pub struct TrackRows {
    /// Center line points, without a repeated closing point.
    pub center_line: Vec<Point>,
    /// Distance to the right edge at every point (m).
    pub width_right: Vec<f64>,
    /// Distance to the left edge at every point (m).
    pub width_left: Vec<f64>,
}

/// Reads a track: TUM's `x_m,y_m,w_tr_right_m,w_tr_left_m` columns by name,
/// else by position in that order.
pub fn read_track(text: &str) -> Result<TrackRows, CsvError> {
    let table = Table::parse(text)?;
    if table.header.is_empty() && table.rows[0].1.len() != 4 {
        return Err(CsvError::whole(format!(
            "expected 4 columns x_m,y_m,w_tr_right_m,w_tr_left_m, got {} (or name the columns in a header)",
            table.rows[0].1.len()
        )));
    }
    let cols = table.columns(&[X, Y, RIGHT, LEFT], &[0, 1, 2, 3], "a track")?;
    let mut rows = table.numbers(&cols)?;
    let points: Vec<Point> = rows.iter().map(|r| [r[0], r[1]]).collect();
    if repeats_first(&points) {
        rows.pop();
    }
    Ok(TrackRows {
        center_line: rows.iter().map(|r| [r[0], r[1]]).collect(),
        width_right: rows.iter().map(|r| r[2]).collect(),
        width_left: rows.iter().map(|r| r[3]).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_track_reads_alike_with_or_without_hash_and_with_either_delimiter() {
        let rows = "0,0,1,2\n10,0,1,2\n10,10,1,2\n0,10,1.5,2\n";
        let plain = read_track(rows).unwrap();
        for text in [
            format!("# x_m,y_m,w_tr_right_m,w_tr_left_m\n{rows}"),
            format!("x_m,y_m,w_tr_right_m,w_tr_left_m\n{rows}"),
            format!(
                "#x_m; y_m; w_tr_right_m; w_tr_left_m\n{}",
                rows.replace(',', ";")
            ),
            // Columns in another order, found by name.
            "w_tr_left_m,x_m,y_m,w_tr_right_m\n2,0,0,1\n2,10,0,1\n2,10,10,1\n2,0,10,1.5\n".into(),
            // The closing point repeated.
            format!("{rows}0,0,1,2\n"),
        ] {
            assert_eq!(read_track(&text).unwrap(), plain, "{text}");
        }
        assert_eq!(plain.width_right[3], 1.5);
        assert_eq!(plain.width_left[0], 2.0);
    }

    #[test]
    fn a_racing_line_reads_as_a_path_by_its_column_names() {
        let text = "# s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2\n\
                    0;5;6;0;0;1;0\n1;7;6;0;0;1;0\n2;7;8;0;0;1;0\n3;5;6;0;0;1;0\n";
        let p = read_path(text).unwrap();
        // x and y, not s and x; the closing point dropped and reported.
        assert_eq!(p.points, vec![[5.0, 6.0], [7.0, 6.0], [7.0, 8.0]]);
        assert!(p.closed);
        let open = read_path("x,y\n0,0\n1,0\n2,1\n").unwrap();
        assert!(!open.closed);
        assert_eq!(open.points.len(), 3);
        // Without a header: the first two columns.
        assert_eq!(
            read_path("3\t4\n5\t6\n").unwrap().points,
            vec![[3.0, 4.0], [5.0, 6.0]]
        );
    }

    #[test]
    fn errors_name_the_line_and_the_problem() {
        let e = read_track("0,0,1,2\n10,0,1\n").unwrap_err();
        assert_eq!(e.row, Some(2));
        let e = read_track("0,0,1,2\n10,zero,1,2\n").unwrap_err();
        assert_eq!(e.to_string(), "line 2: `zero` is not a number");
        let e = read_track("0,0,1\n1,0,1\n").unwrap_err();
        assert!(e.to_string().contains("expected 4 columns"), "{e}");
        let e = read_path("# s_m;psi_rad\n0;1\n").unwrap_err();
        assert!(e.to_string().contains("no column `x_m`"), "{e}");
        let e = read_path("x_m,y_m\n1,nan\n").unwrap_err();
        assert_eq!(e.row, Some(2));
        let e = read_path("this is prose\n1,2\n").unwrap_err();
        assert_eq!(e.row, Some(1));
        assert!(read_path("# only a comment here\n").is_err());
    }

    #[test]
    fn columns_beside_the_ones_read_may_hold_words() {
        let text = "# s_m;x_m;y_m;active_limit\n0;1;2;grip\n1;3;4;power\n";
        assert_eq!(
            read_path(text).unwrap().points,
            vec![[1.0, 2.0], [3.0, 4.0]]
        );
        let e = read_path("x_m;y_m;note\n1;2;a\n3;b;c\n").unwrap_err();
        assert_eq!(e.to_string(), "line 3: `b` is not a number");
    }

    #[test]
    fn prose_comments_and_later_hash_rows_are_skipped() {
        let text = "# exported by a tool of ours\nx_m,y_m\n# a note\n0,0\n1,1\n";
        let p = read_path(text).unwrap();
        assert_eq!(p.points, vec![[0.0, 0.0], [1.0, 1.0]]);
    }
}
