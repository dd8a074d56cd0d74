//! NumPy `.npy` (format 1.0) writing: what `numpy.load` reads without custom parsing.

use std::io::Write;

/// An element type this writer knows.
pub trait Element: Copy {
    /// NumPy's `descr` (`<f4`, `<f2`, `|u1`).
    const DESCR: &'static str;
    /// Little-endian bytes appended to `out`.
    fn put(self, out: &mut Vec<u8>);
}

impl Element for f32 {
    const DESCR: &'static str = "<f4";
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl Element for half::f16 {
    const DESCR: &'static str = "<f2";
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl Element for u8 {
    const DESCR: &'static str = "|u1";
    fn put(self, out: &mut Vec<u8>) {
        out.push(self);
    }
}

/// The header of an array of `shape` (padded so the data start on a 64-byte boundary).
pub fn header<T: Element>(shape: &[usize]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(ToString::to_string).collect();
    let shape_text = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut dict =
        format!("{{'descr': '{}', 'fortran_order': False, 'shape': {shape_text}, }}", T::DESCR);
    let unpadded = 10 + dict.len() + 1;
    dict.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    dict.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

/// Writes `data` (row-major, `shape`) to `w`.
///
/// # Errors
/// The writer's error; a data length that does not match the shape.
pub fn write<T: Element>(w: &mut impl Write, shape: &[usize], data: &[T]) -> std::io::Result<()> {
    if shape.iter().product::<usize>() != data.len() {
        return Err(std::io::Error::other(format!("{} values for shape {shape:?}", data.len())));
    }
    w.write_all(&header::<T>(shape))?;
    let mut buf = Vec::with_capacity(1 << 16);
    for chunk in data.chunks(1 << 14) {
        buf.clear();
        for v in chunk {
            v.put(&mut buf);
        }
        w.write_all(&buf)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_aligned_and_describes_the_array() {
        let h = header::<f32>(&[2, 3]);
        assert_eq!(h.len() % 64, 0);
        let text = String::from_utf8_lossy(&h[10..]);
        assert!(text.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }"));
        assert!(text.ends_with('\n'));
        let mut out = Vec::new();
        write(&mut out, &[3], &[1u8, 2, 3]).unwrap();
        assert!(String::from_utf8_lossy(&out).contains("(3,)"));
        assert_eq!(&out[out.len() - 3..], &[1, 2, 3]);
        assert!(write(&mut out, &[4], &[1u8]).is_err());
    }
}
