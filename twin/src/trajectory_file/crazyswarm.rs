//! Crazyswarm / uav_trajectories piecewise polynomials, the CSV Crazyflie labs upload
//! (`figure8.csv` and friends): a header line, then one piece per line,
//! `Duration,x^0..x^7,y^0..y^7,z^0..z^7,yaw^0..yaw^7` — the duration in s and the coefficients
//! of each axis in ascending powers of the time since the piece's start. The twin uses x and y
//! (the formation is planar; z and yaw are checked and not used).

use quadtwin_model::reference::PolynomialPiece;
use quadtwin_model::reference::piecewise::MAX_COEFFICIENTS;

use super::{ParseError, Record, numbers, records};

/// Columns of a piece: the duration and 4 axes of 8 coefficients.
pub const COLUMNS: usize = 1 + 4 * MAX_COEFFICIENTS;

/// The pieces of a polynomial file.
pub fn parse(text: &str) -> Result<Vec<PolynomialPiece>, ParseError> {
    let rows = records(text);
    let Some(((header_line, header), data)) = rows.split_first() else {
        return Err(ParseError {
            line: 0,
            column: 0,
            reason: "empty: expected a header `Duration,x^0,…,yaw^7` and pieces".into(),
        });
    };
    let width = used_width(header);
    if width != COLUMNS || !header[0].eq_ignore_ascii_case("duration") {
        return Err(ParseError {
            line: *header_line,
            column: if width == COLUMNS {
                1
            } else {
                width.min(COLUMNS) + 1
            },
            reason: format!(
                "expected the header Duration,x^0..x^7,y^0..y^7,z^0..z^7,yaw^0..yaw^7 \
                 ({COLUMNS} columns), found {width} starting {:?}",
                header.first().map_or("", String::as_str)
            ),
        });
    }
    let names: Vec<String> = header.iter().take(COLUMNS).cloned().collect();
    let mut pieces = Vec::with_capacity(data.len());
    for (line, record) in data {
        let width = used_width(record);
        if width != COLUMNS {
            return Err(ParseError {
                line: *line,
                column: width.min(COLUMNS) + 1,
                reason: format!("{width} columns, a piece has {COLUMNS}"),
            });
        }
        let v = numbers(&record[..COLUMNS], *line, &names)?;
        if v[0] <= 0.0 {
            return Err(ParseError {
                line: *line,
                column: 1,
                reason: format!("Duration = {} s: must be > 0", v[0]),
            });
        }
        let mut piece = PolynomialPiece {
            duration_s: v[0],
            x: [0.0; MAX_COEFFICIENTS],
            y: [0.0; MAX_COEFFICIENTS],
        };
        piece.x.copy_from_slice(&v[1..1 + MAX_COEFFICIENTS]);
        piece
            .y
            .copy_from_slice(&v[1 + MAX_COEFFICIENTS..1 + 2 * MAX_COEFFICIENTS]);
        pieces.push(piece);
    }
    if pieces.is_empty() {
        return Err(ParseError {
            line: 0,
            column: 0,
            reason: "no piece after the header".into(),
        });
    }
    Ok(pieces)
}

/// The number of fields without a trailing empty one (files written with a trailing comma).
fn used_width(record: &Record) -> usize {
    let n = record.len();
    if n > 0 && record[n - 1].is_empty() {
        n - 1
    } else {
        n
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // the numbers parsed from text are exact
mod tests {
    use super::*;

    fn header() -> String {
        let mut names = vec!["Duration".to_owned()];
        for axis in ["x", "y", "z", "yaw"] {
            names.extend((0..8).map(|k| format!("{axis}^{k}")));
        }
        names.join(",")
    }

    fn row(duration: &str, x1: f64) -> String {
        let mut fields = vec![duration.to_owned()];
        fields.extend((0..32).map(|k| if k == 1 { x1.to_string() } else { "0".into() }));
        fields.join(",")
    }

    #[test]
    fn reads_pieces_with_or_without_a_trailing_comma() {
        let text = format!("{}\n{}\n{},\n", header(), row("1.5", 2.0), row("0.5", -1.0));
        let pieces = parse(&text).unwrap();
        assert_eq!(pieces.len(), 2);
        assert_eq!(pieces[0].duration_s, 1.5);
        assert_eq!(pieces[0].x[1], 2.0);
        assert_eq!(pieces[1].x[1], -1.0);
    }

    #[test]
    fn malformed_pieces_name_line_and_column() {
        let e = parse(&format!(
            "{}\n{}\n{}\n",
            header(),
            row("1", 0.0),
            row("-0.5", 0.0)
        ))
        .unwrap_err();
        assert_eq!((e.line, e.column), (3, 1), "{e:?}");
        assert!(e.reason.contains("must be > 0"), "{e:?}");
        let short = row("1", 0.0).rsplit_once(',').unwrap().0.to_owned();
        let e = parse(&format!("{}\n{short}\n", header())).unwrap_err();
        assert_eq!((e.line, e.column), (2, 33), "{e:?}");
        let e = parse(&format!("{}\n{}\n", header(), row("1", f64::NAN))).unwrap_err();
        assert_eq!((e.line, e.column), (2, 3), "{e:?}");
        let e = parse("t,x,y\n0,0,0\n").unwrap_err();
        assert_eq!(e.line, 1, "{e:?}");
        assert_eq!(parse(&format!("{}\n", header())).unwrap_err().line, 0);
    }
}
