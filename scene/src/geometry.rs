//! Rectangles in sensor pixel coordinates.

/// An axis-aligned rectangle of whole sensor pixels: `x..x+width`, `y..y+height`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct PixelRect {
    /// Left edge, in sensor pixels.
    pub x: u32,
    /// Top edge, in sensor pixels.
    pub y: u32,
    /// Width in sensor pixels.
    pub width: u32,
    /// Height in sensor pixels.
    pub height: u32,
}

impl PixelRect {
    /// A rectangle from its corner and size.
    pub const fn new(x: u32, y: u32, width: u32, height: u32) -> Self {
        Self { x, y, width, height }
    }

    /// Right edge (exclusive), widened so it cannot overflow.
    pub const fn right(&self) -> u64 {
        self.x as u64 + self.width as u64
    }

    /// Bottom edge (exclusive), widened so it cannot overflow.
    pub const fn bottom(&self) -> u64 {
        self.y as u64 + self.height as u64
    }

    /// Area in pixels.
    pub const fn area(&self) -> u64 {
        self.width as u64 * self.height as u64
    }

    /// True when the rectangle has no pixels.
    pub const fn is_empty(&self) -> bool {
        self.width == 0 || self.height == 0
    }

    /// True when `self` lies entirely inside a `width × height` sensor.
    pub const fn fits_in(&self, width: u32, height: u32) -> bool {
        self.right() <= width as u64 && self.bottom() <= height as u64
    }

    /// The rectangle of the same size moved (not shrunk) so that it fits in a `width × height`
    /// sensor; a rectangle larger than the sensor is cut to the sensor.
    pub fn clamp_into(&self, width: u32, height: u32) -> Self {
        let w = self.width.min(width);
        let h = self.height.min(height);
        Self { x: self.x.min(width - w), y: self.y.min(height - h), width: w, height: h }
    }

    /// A `width × height` rectangle centred on `(cx, cy)` (sensor pixels), moved to fit a
    /// `sensor_width × sensor_height` sensor.
    pub fn centred_at(
        cx: f64,
        cy: f64,
        width: u32,
        height: u32,
        sensor_width: u32,
        sensor_height: u32,
    ) -> Self {
        let w = width.min(sensor_width);
        let h = height.min(sensor_height);
        let x = (cx - f64::from(w) / 2.0).round().clamp(0.0, f64::from(sensor_width - w));
        let y = (cy - f64::from(h) / 2.0).round().clamp(0.0, f64::from(sensor_height - h));
        Self { x: x as u32, y: y as u32, width: w, height: h }
    }
}

/// A box in sensor pixel coordinates with sub-pixel precision (ground truth).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BoxF {
    /// Left edge.
    pub x: f32,
    /// Top edge.
    pub y: f32,
    /// Width.
    pub w: f32,
    /// Height.
    pub h: f32,
}

impl BoxF {
    /// Centre point.
    pub fn centre(&self) -> (f32, f32) {
        (self.x + self.w / 2.0, self.y + self.h / 2.0)
    }

    /// Intersection over union with another box (0 when either is empty).
    pub fn iou(&self, other: &BoxF) -> f32 {
        let ix = (self.x + self.w).min(other.x + other.w) - self.x.max(other.x);
        let iy = (self.y + self.h).min(other.y + other.h) - self.y.max(other.y);
        if ix <= 0.0 || iy <= 0.0 {
            return 0.0;
        }
        let inter = ix * iy;
        let union = self.w * self.h + other.w * other.h - inter;
        if union <= 0.0 { 0.0 } else { inter / union }
    }

    /// True when the box lies entirely inside `rect`.
    pub fn is_inside(&self, rect: &PixelRect) -> bool {
        self.x >= rect.x as f32
            && self.y >= rect.y as f32
            && self.x + self.w <= rect.right() as f32
            && self.y + self.h <= rect.bottom() as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamp_moves_without_shrinking() {
        let r = PixelRect::new(1800, 1000, 480, 270).clamp_into(1920, 1080);
        assert_eq!(r, PixelRect::new(1440, 810, 480, 270));
        let big = PixelRect::new(5, 5, 4000, 50).clamp_into(1920, 1080);
        assert_eq!(big, PixelRect::new(0, 5, 1920, 50));
    }

    #[test]
    fn centred_rect_is_clamped() {
        assert_eq!(
            PixelRect::centred_at(960.0, 540.0, 480, 270, 1920, 1080),
            PixelRect::new(720, 405, 480, 270)
        );
        assert_eq!(PixelRect::centred_at(0.0, 2000.0, 480, 270, 1920, 1080).x, 0);
        assert_eq!(PixelRect::centred_at(0.0, 2000.0, 480, 270, 1920, 1080).y, 810);
    }

    #[test]
    fn iou_basics() {
        let a = BoxF { x: 0.0, y: 0.0, w: 10.0, h: 10.0 };
        assert!((a.iou(&a) - 1.0).abs() < 1e-6);
        let b = BoxF { x: 5.0, y: 0.0, w: 10.0, h: 10.0 };
        assert!((a.iou(&b) - 50.0 / 150.0).abs() < 1e-6);
        let c = BoxF { x: 20.0, y: 0.0, w: 1.0, h: 1.0 };
        assert_eq!(a.iou(&c), 0.0);
    }
}
