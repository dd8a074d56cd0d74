//! Boxes in image pixels.

/// An axis-aligned box `[x1, x2) × [y1, y2)` in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BBox {
    /// Left.
    pub x1: f32,
    /// Top.
    pub y1: f32,
    /// Right.
    pub x2: f32,
    /// Bottom.
    pub y2: f32,
}

impl BBox {
    /// From corners.
    pub const fn new(x1: f32, y1: f32, x2: f32, y2: f32) -> Self {
        Self { x1, y1, x2, y2 }
    }

    /// From top-left corner and size.
    pub fn from_xywh(x: f32, y: f32, w: f32, h: f32) -> Self {
        Self { x1: x, y1: y, x2: x + w, y2: y + h }
    }

    /// From centre and size.
    pub fn from_cxcywh(cx: f32, cy: f32, w: f32, h: f32) -> Self {
        Self { x1: cx - w / 2.0, y1: cy - h / 2.0, x2: cx + w / 2.0, y2: cy + h / 2.0 }
    }

    /// Width (never negative).
    pub fn width(&self) -> f32 {
        (self.x2 - self.x1).max(0.0)
    }

    /// Height (never negative).
    pub fn height(&self) -> f32 {
        (self.y2 - self.y1).max(0.0)
    }

    /// Area.
    pub fn area(&self) -> f32 {
        self.width() * self.height()
    }

    /// Centre.
    pub fn centre(&self) -> (f32, f32) {
        ((self.x1 + self.x2) / 2.0, (self.y1 + self.y2) / 2.0)
    }

    /// Intersection over union (0 for disjoint or empty boxes).
    pub fn iou(&self, o: &BBox) -> f32 {
        let iw = self.x2.min(o.x2) - self.x1.max(o.x1);
        let ih = self.y2.min(o.y2) - self.y1.max(o.y1);
        if iw <= 0.0 || ih <= 0.0 {
            return 0.0;
        }
        let inter = iw * ih;
        let union = self.area() + o.area() - inter;
        if union <= 0.0 { 0.0 } else { inter / union }
    }

    /// The box scaled by `sx`, `sy` (e.g. FFoV pixels to sensor pixels).
    pub fn scaled(&self, sx: f32, sy: f32) -> Self {
        Self { x1: self.x1 * sx, y1: self.y1 * sy, x2: self.x2 * sx, y2: self.y2 * sy }
    }

    /// Whether `self` lies inside `o` (with `slack` pixels of tolerance).
    pub fn is_inside(&self, o: &BBox, slack: f32) -> bool {
        self.x1 >= o.x1 - slack
            && self.y1 >= o.y1 - slack
            && self.x2 <= o.x2 + slack
            && self.y2 <= o.y2 + slack
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_and_conversions() {
        let a = BBox::from_xywh(0.0, 0.0, 10.0, 10.0);
        let b = BBox::from_cxcywh(10.0, 5.0, 10.0, 10.0);
        assert!((a.iou(&b) - 50.0 / 150.0).abs() < 1e-6);
        assert_eq!(a.iou(&BBox::new(20.0, 20.0, 30.0, 30.0)), 0.0);
        assert_eq!(BBox::new(5.0, 5.0, 1.0, 1.0).area(), 0.0);
        assert!(BBox::new(1.0, 1.0, 2.0, 2.0).is_inside(&a, 0.0));
        assert_eq!(a.scaled(2.0, 4.0), BBox::new(0.0, 0.0, 20.0, 40.0));
    }
}
