//! Reading float32 NumPy `.npy` arrays (the policy's recorded test vectors) from bytes.

use super::LearnedError;

/// Parses a C-order little-endian float32 `.npy` file (format 1.x or 2.x): shape and values.
///
/// # Errors
/// [`LearnedError::Model`] naming what is wrong with the bytes.
pub fn parse_f32(bytes: &[u8]) -> Result<(Vec<usize>, Vec<f32>), LearnedError> {
    let bad = |m: &str| LearnedError::Model(format!(".npy: {m}"));
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("not a NumPy file"));
    }
    let (len, start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => {
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(bad(&format!("format version {v}"))),
    };
    let header = bytes
        .get(start..start + len)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(|| bad("truncated header"))?;
    if !header.contains("'descr': '<f4'") || !header.contains("'fortran_order': False") {
        return Err(bad(&format!("only C-order <f4 arrays are read, header {header:?}")));
    }
    let dims = header
        .split("'shape': (")
        .nth(1)
        .and_then(|r| r.split(')').next())
        .ok_or_else(|| bad("no shape"))?;
    let shape = dims
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| bad(&format!("shape {dims:?}"))))
        .collect::<Result<Vec<_>, _>>()?;
    let body = &bytes[start + len..];
    let count: usize = shape.iter().product();
    if body.len() != count * 4 {
        return Err(bad(&format!("{} data bytes for shape {shape:?}", body.len())));
    }
    let data = body.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    Ok((shape, data))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_what_numpy_writes_and_refuses_the_rest() {
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        let mut h = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 1), }".to_string();
        while !(10 + h.len() + 1).is_multiple_of(64) {
            h.push(' ');
        }
        h.push('\n');
        b.extend_from_slice(&(h.len() as u16).to_le_bytes());
        b.extend_from_slice(h.as_bytes());
        b.extend_from_slice(&1.5f32.to_le_bytes());
        b.extend_from_slice(&(-2.0f32).to_le_bytes());
        assert_eq!(parse_f32(&b).unwrap(), (vec![2, 1], vec![1.5, -2.0]));
        assert!(parse_f32(&b[..b.len() - 1]).is_err());
        assert!(parse_f32(b"not numpy").is_err());
    }
}
