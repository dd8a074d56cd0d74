//! PNG output and a rectangle overlay.

use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context as _, bail};

const RGB3: u32 = u32::from_le_bytes(*b"RGB3");
const GREY: u32 = u32::from_le_bytes(*b"GREY");

/// Packed rows (drops any row padding) of a frame, with its channel count.
pub fn packed(
    width: u32,
    height: u32,
    stride: u32,
    fourcc: u32,
    pixels: &[u8],
) -> anyhow::Result<(Vec<u8>, usize)> {
    let channels = match fourcc {
        RGB3 => 3,
        GREY => 1,
        other => {
            bail!("pixel format {} cannot be written as PNG", crate::common::fourcc_name(other))
        }
    };
    let row = width as usize * channels;
    let (stride, height) = (stride as usize, height as usize);
    if stride < row || pixels.len() < stride * height.saturating_sub(1) + row {
        bail!("frame of {} bytes is too short for {width}x{height}, stride {stride}", pixels.len());
    }
    let mut out = Vec::with_capacity(row * height);
    for r in 0..height {
        out.extend_from_slice(&pixels[r * stride..r * stride + row]);
    }
    Ok((out, channels))
}

/// Writes packed 8-bit pixels (1 or 3 channels) as a PNG.
pub fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    channels: usize,
    data: &[u8],
) -> anyhow::Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut enc = png::Encoder::new(BufWriter::new(file), width, height);
    enc.set_color(if channels == 3 { png::ColorType::Rgb } else { png::ColorType::Grayscale });
    enc.set_depth(png::BitDepth::Eight);
    // Fastest: the Up filter with fdeflate's fastest mode. Fast chose a filter per row
    // (adaptive), which took a fifth of `fovea scene`'s time at 1080p; the pixels are the same.
    enc.set_compression(png::Compression::Fastest);
    let mut w = enc.write_header().with_context(|| format!("writing {}", path.display()))?;
    w.write_image_data(data).with_context(|| format!("writing {}", path.display()))?;
    w.finish().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Expands grey to RGB (for colour overlays).
pub fn to_rgb(data: &[u8], channels: usize) -> Vec<u8> {
    if channels == 3 {
        return data.to_vec();
    }
    data.iter().flat_map(|&g| [g, g, g]).collect()
}

/// Draws the outline of `(x, y, w, h)` (image pixels, clipped) into packed RGB.
pub fn draw_rect(
    rgb: &mut [u8],
    width: u32,
    height: u32,
    rect: (i64, i64, i64, i64),
    thickness: i64,
    colour: [u8; 3],
) {
    let (x0, y0, w, h) = rect;
    let (x1, y1) = (x0 + w - 1, y0 + h - 1);
    let mut put = |x: i64, y: i64| {
        if x >= 0 && y >= 0 && x < i64::from(width) && y < i64::from(height) {
            let i = (y as usize * width as usize + x as usize) * 3;
            rgb[i..i + 3].copy_from_slice(&colour);
        }
    };
    for t in 0..thickness {
        for x in x0..=x1 {
            put(x, y0 + t);
            put(x, y1 - t);
        }
        for y in y0..=y1 {
            put(x0 + t, y);
            put(x1 - t, y);
        }
    }
}

/// Reads an 8-bit RGB or grey PNG: `(width, height, channels, packed pixels)`.
pub fn read_png(path: &Path) -> anyhow::Result<(u32, u32, usize, Vec<u8>)> {
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut reader = png::Decoder::new(std::io::BufReader::new(file)).read_info()?;
    let mut buf = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let info = reader.next_frame(&mut buf)?;
    let channels = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Grayscale => 1,
        other => bail!("{}: unexpected PNG colour type {other:?}", path.display()),
    };
    buf.truncate(info.buffer_size());
    Ok((info.width, info.height, channels, buf))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_drops_row_padding() {
        let dir = tempfile::tempdir().unwrap();
        // 2x2 RGB with 2 bytes of padding per row.
        let px = [1, 2, 3, 4, 5, 6, 0, 0, 7, 8, 9, 10, 11, 12, 0, 0];
        let (data, ch) = packed(2, 2, 8, RGB3, &px).unwrap();
        assert_eq!(data, [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]);
        let p = dir.path().join("a.png");
        write_png(&p, 2, 2, ch, &data).unwrap();
        assert_eq!(read_png(&p).unwrap(), (2, 2, 3, data));
        assert!(packed(2, 2, 8, RGB3, &px[..10]).is_err());
        assert!(packed(2, 2, 2, 0x1234, &px).is_err());
    }

    #[test]
    fn rectangles_are_clipped() {
        let mut rgb = vec![0u8; 4 * 4 * 3];
        draw_rect(&mut rgb, 4, 4, (-1, 1, 3, 10), 1, [255, 0, 0]);
        assert_eq!(&rgb[(4 + 1) * 3..(4 + 1) * 3 + 3], &[255, 0, 0]); // (1,1): right edge
        assert_eq!(&rgb[(4 + 2) * 3..(4 + 2) * 3 + 3], &[0, 0, 0]);
    }
}
