//! MOTChallenge text files (`frame,id,x,y,w,h,conf,x,y,z`, frames from 1), parsed from and
//! written to strings: the caller does the file I/O.

use crate::detection::Detection;
use crate::geometry::BBox;

/// A malformed line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("line {line}: {reason}")]
pub struct MotError {
    /// 1-based line number.
    pub line: usize,
    /// What is wrong.
    pub reason: String,
}

/// Detections grouped by frame, frames in increasing order (empty frames included from the
/// first to the last frame present).
pub fn parse_detections(text: &str) -> Result<Vec<(u64, Vec<Detection>)>, MotError> {
    let mut rows: Vec<(u64, Detection)> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let err = |reason: String| MotError { line: i + 1, reason };
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() < 7 {
            return Err(err(format!(
                "expected at least 7 comma-separated fields, got {}",
                f.len()
            )));
        }
        let num = |k: usize| {
            f[k].parse::<f64>()
                .map_err(|_| err(format!("field {} is not a number: {:?}", k + 1, f[k])))
        };
        let frame = num(0)?;
        if frame < 0.0 || frame.fract() != 0.0 {
            return Err(err(format!("frame must be a non-negative integer, got {frame}")));
        }
        let (x, y, w, h, conf) = (num(2)?, num(3)?, num(4)?, num(5)?, num(6)?);
        if !(w.is_finite()
            && h.is_finite()
            && w >= 0.0
            && h >= 0.0
            && x.is_finite()
            && y.is_finite())
        {
            return Err(err("box must be finite with non-negative size".into()));
        }
        let bbox = BBox::from_xywh(x as f32, y as f32, w as f32, h as f32);
        rows.push((frame as u64, Detection::new(bbox, 0, conf as f32)));
    }
    let (Some(first), Some(last)) =
        (rows.iter().map(|r| r.0).min(), rows.iter().map(|r| r.0).max())
    else {
        return Ok(Vec::new());
    };
    let mut out: Vec<(u64, Vec<Detection>)> = (first..=last).map(|f| (f, Vec::new())).collect();
    for (frame, d) in rows {
        out[(frame - first) as usize].1.push(d);
    }
    Ok(out)
}

/// One output line for a tracked box.
pub fn format_track(frame: u64, id: u64, b: &BBox) -> String {
    format!("{frame},{id},{:.2},{:.2},{:.2},{:.2},1,-1,-1,-1", b.x1, b.y1, b.width(), b.height())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_groups_and_fills_empty_frames() {
        let t =
            "1,-1,10,20,30,40,0.9,-1,-1,-1\n3,-1,1,2,3,4,0.5,-1,-1,-1\n1,-1,5,5,5,5,0.4,-1,-1,-1\n";
        let f = parse_detections(t).unwrap();
        assert_eq!(
            f.iter().map(|(n, d)| (*n, d.len())).collect::<Vec<_>>(),
            vec![(1, 2), (2, 0), (3, 1)]
        );
        assert_eq!(f[0].1[0].bbox, BBox::new(10.0, 20.0, 40.0, 60.0));
        assert_eq!(format_track(3, 7, &f[2].1[0].bbox), "3,7,1.00,2.00,3.00,4.00,1,-1,-1,-1");
    }

    #[test]
    fn bad_lines_are_errors_with_their_number() {
        assert_eq!(parse_detections("1,2,3\n").unwrap_err().line, 1);
        assert!(parse_detections("\n1,-1,a,2,3,4,1\n").unwrap_err().reason.contains("field 3"));
        assert!(parse_detections("1,-1,1,2,-3,4,1\n").is_err());
        assert!(parse_detections("1.5,-1,1,2,3,4,1\n").is_err());
        assert!(parse_detections("").unwrap().is_empty());
    }
}
