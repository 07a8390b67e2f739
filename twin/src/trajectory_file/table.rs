//! Sampled trajectory tables: CSV with a header naming the columns `t, x, y` and optionally
//! `vx, vy` and `ax, ay` (in any order; s, m, m/s, m/s²), one sample per line, times strictly
//! increasing. `#` starts a comment line.

use nalgebra::Vector2;
use quadtwin_model::reference::TableSample;

use super::{ParseError, numbers, records};

const KNOWN: [&str; 7] = ["t", "x", "y", "vx", "vy", "ax", "ay"];

/// The samples of a table file.
pub fn parse(text: &str) -> Result<Vec<TableSample>, ParseError> {
    let rows = records(text);
    let Some(((header_line, header), data)) = rows.split_first() else {
        return Err(ParseError {
            line: 0,
            column: 0,
            reason: "empty: expected a header `t,x,y[,vx,vy[,ax,ay]]` and samples".into(),
        });
    };
    let names: Vec<String> = header.clone();
    let column_of = columns(&names, *header_line)?;
    let mut samples: Vec<TableSample> = Vec::with_capacity(data.len());
    for (line, record) in data {
        let line = *line;
        if record.len() != names.len() {
            return Err(ParseError {
                line,
                column: record.len().min(names.len()) + 1,
                reason: format!(
                    "{} columns, the header has {} ({})",
                    record.len(),
                    names.len(),
                    names.join(",")
                ),
            });
        }
        let v = numbers(record, line, &names)?;
        let pair = |a: Option<usize>, b: Option<usize>| Some(Vector2::new(v[a?], v[b?]));
        let t_s = v[column_of[0].unwrap_or(0)];
        if let Some(previous) = samples.last()
            && t_s <= previous.t_s
        {
            return Err(ParseError {
                line,
                column: column_of[0].unwrap_or(0) + 1,
                reason: format!(
                    "t = {t_s} s is not after the previous sample's {} s (times must increase)",
                    previous.t_s
                ),
            });
        }
        samples.push(TableSample {
            t_s,
            position_m: Vector2::new(v[column_of[1].unwrap_or(1)], v[column_of[2].unwrap_or(2)]),
            velocity_m_s: pair(column_of[3], column_of[4]),
            acceleration_m_s2: pair(column_of[5], column_of[6]),
        });
    }
    if samples.len() < 2 {
        return Err(ParseError {
            line: 0,
            column: 0,
            reason: format!("{} sample(s): a table needs at least 2", samples.len()),
        });
    }
    Ok(samples)
}

/// The index of each known column in the header (`KNOWN` order), checked.
fn columns(names: &[String], line: u64) -> Result<[Option<usize>; 7], ParseError> {
    let mut out = [None; 7];
    for (k, name) in names.iter().enumerate() {
        let at = |reason: String| ParseError {
            line,
            column: k + 1,
            reason,
        };
        let Some(known) = KNOWN.iter().position(|n| n == name) else {
            return Err(at(format!(
                "unknown column {name:?} (expected t, x, y and optionally vx, vy, ax, ay)"
            )));
        };
        if out[known].replace(k).is_some() {
            return Err(at(format!("column {name:?} appears twice")));
        }
    }
    let missing: Vec<&str> = [0, 1, 2]
        .into_iter()
        .filter(|&i| out[i].is_none())
        .map(|i| KNOWN[i])
        .chain((out[3].is_some() != out[4].is_some()).then_some("vx and vy together"))
        .chain((out[5].is_some() != out[6].is_some()).then_some("ax and ay together"))
        .chain((out[5].is_some() && out[3].is_none()).then_some("vx, vy with ax, ay"))
        .collect();
    if !missing.is_empty() {
        return Err(ParseError {
            line,
            column: names.len() + 1,
            reason: format!("the header needs {}", missing.join(", ")),
        });
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // the numbers parsed from text are exact
mod tests {
    use super::*;

    fn error(text: &str) -> ParseError {
        parse(text).unwrap_err()
    }

    #[test]
    fn reads_positions_and_optional_derivatives() {
        let s = parse("# a comment\nt, x, y\n0, 0, 0\n0.5, 1, 2\n").unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[1].position_m, Vector2::new(1.0, 2.0));
        assert!(s[1].velocity_m_s.is_none());
        let s = parse("x,y,t,vx,vy,ax,ay\n1,2,0,3,4,5,6\n1,2,1,3,4,5,6\n").unwrap();
        assert_eq!(s[0].t_s, 0.0);
        assert_eq!(s[1].velocity_m_s, Some(Vector2::new(3.0, 4.0)));
        assert_eq!(s[1].acceleration_m_s2, Some(Vector2::new(5.0, 6.0)));
    }

    #[test]
    fn malformed_tables_name_line_and_column() {
        let e = error("t,x,y\n0,0,0\n0.1,0,0\n0.1,1,0\n");
        assert_eq!((e.line, e.column), (4, 1), "{e:?}");
        assert!(e.reason.contains("not after"), "{e:?}");
        let e = error("t,x,y\n0,0,0\n0.1,NaN,0\n");
        assert_eq!((e.line, e.column), (3, 2), "{e:?}");
        let e = error("t,x,y\n0,0,0\n0.1,0\n");
        assert_eq!((e.line, e.column), (3, 3), "{e:?}");
        assert!(e.reason.contains("2 columns"), "{e:?}");
        let e = error("t,x,y\n0,0,0\n0.1,0,0,4\n");
        assert_eq!((e.line, e.column), (3, 4), "{e:?}");
        let e = error("t,x,y\n0,0,0\n0.1,0,abc\n");
        assert_eq!((e.line, e.column), (3, 3), "{e:?}");
        let e = error("t,x,z\n0,0,0\n");
        assert_eq!((e.line, e.column), (1, 3), "{e:?}");
        let e = error("t,x,y,vx\n0,0,0,0\n");
        assert!(e.reason.contains("vx and vy"), "{e:?}");
        let e = error("t,x,y\n0,0,0\n");
        assert_eq!(e.line, 0, "{e:?}");
        assert_eq!(error("").line, 0);
    }
}
