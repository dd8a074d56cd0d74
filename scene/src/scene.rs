//! The scene model: what is where at a given frame, and its ground truth.
//!
//! World coordinates are resolution-independent: the world is always 1080 units high and
//! `1080 · W/H` units wide, whatever the sensor's `W × H`. One world unit is one sensor pixel on
//! a 1080-line sensor and 11.4 pixels on a 12288-line one, so a 200 MP sensor sees the same scene
//! with finer detail, never a different one.

use crate::geometry::BoxF;
use crate::glyph::ALPHABET;
use crate::hash::{Stream, hash3, unit};

/// Height of the world in world units.
pub const WORLD_HEIGHT: f32 = 1080.0;
/// Largest sensor the scene accepts (200 MP).
pub const MAX_SENSOR_WIDTH: u32 = 16384;
/// Largest sensor the scene accepts (200 MP).
pub const MAX_SENSOR_HEIGHT: u32 = 12288;
/// Most objects (of every class together) a scene may hold.
pub const MAX_OBJECTS: usize = 64;
/// Most characters on one text patch.
pub const MAX_TEXT_LEN: usize = 12;

/// Far (upper) touchline, as a fraction of the world height.
pub(crate) const FAR_TOUCHLINE: f32 = 0.12;
/// Near (lower) touchline, as a fraction of the world height.
pub(crate) const NEAR_TOUCHLINE: f32 = 0.985;
/// Seconds between two kicks of the ball.
const PASS_PERIOD_S: f64 = 1.4;

/// The object classes, numbered as the detector's classes are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ObjectClass {
    /// The ball: small and fast.
    Ball = 0,
    /// A player of either team.
    Player = 1,
    /// The referee.
    Referee = 2,
    /// A text-like patch (a sign or a board with characters).
    Text = 3,
}

impl ObjectClass {
    /// Every class, in class-index order.
    pub const ALL: [ObjectClass; 4] =
        [ObjectClass::Ball, ObjectClass::Player, ObjectClass::Referee, ObjectClass::Text];

    /// The class index.
    pub const fn index(self) -> u32 {
        self as u32
    }

    /// Lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            ObjectClass::Ball => "ball",
            ObjectClass::Player => "player",
            ObjectClass::Referee => "referee",
            ObjectClass::Text => "text",
        }
    }
}

/// Settings of a procedural scene. Two scenes with equal settings render identical pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneConfig {
    /// Seed of every random choice.
    pub seed: u64,
    /// Sensor width in pixels (up to 16384).
    pub sensor_width: u32,
    /// Sensor height in pixels (up to 12288).
    pub sensor_height: u32,
    /// Frames per second: frame `n` shows the scene at `n / fps` seconds.
    pub fps: f64,
    /// Number of players (both teams together).
    pub players: u32,
    /// Number of referees.
    pub referees: u32,
    /// Whether there is a ball.
    pub ball: bool,
    /// Number of text patches visible at any time (each reappears elsewhere with new text).
    pub text_patches: u32,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            sensor_width: 1920,
            sensor_height: 1080,
            fps: 30.0,
            players: 14,
            referees: 1,
            ball: true,
            text_patches: 6,
        }
    }
}

/// Why a [`SceneConfig`] was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// The sensor is empty or larger than 16384×12288.
    #[error("sensor size {width}x{height} is outside 1x1..={MAX_SENSOR_WIDTH}x{MAX_SENSOR_HEIGHT}")]
    SensorSize {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
    },
    /// The frame rate is not a positive finite number.
    #[error("fps must be a positive number (got {0})")]
    Fps(f64),
    /// More objects than [`MAX_OBJECTS`].
    #[error("{0} objects requested; at most {MAX_OBJECTS} are supported")]
    TooManyObjects(usize),
}

/// Ground truth of one object in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundTruth {
    /// Stable object id. Each appearance of a text patch is a new id.
    pub id: u32,
    /// Class.
    pub class: ObjectClass,
    /// Tight box in sensor pixels. It may extend past the sensor edges.
    pub bbox: BoxF,
    /// For text patches: what they say and how tall their characters are.
    pub text: Option<TextLabel>,
}

/// What a text patch says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TextLabel {
    chars: [u8; MAX_TEXT_LEN],
    len: u8,
    /// Character height in sensor pixels.
    pub char_height_px: u32,
}

impl TextLabel {
    /// The characters, upper-case ASCII letters and digits.
    pub fn as_str(&self) -> &str {
        // Only ALPHABET bytes are ever stored, which are ASCII.
        core::str::from_utf8(&self.chars[..self.len as usize]).unwrap_or("")
    }
}

/// How a person is dressed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Kit {
    pub(crate) jersey: [f32; 3],
    pub(crate) shorts: [f32; 3],
    pub(crate) skin: [f32; 3],
}

/// A person's motion: a base position plus three sinusoids per axis (normalised units).
#[derive(Debug, Clone, Copy)]
struct Wander {
    base: (f64, f64),
    amp: [(f64, f64); 3],
    omega: [(f64, f64); 3],
    phase: [(f64, f64); 3],
}

impl Wander {
    fn random(rng: &mut Stream, spread: f64) -> Self {
        let mut w = Wander {
            base: (rng.range_f64(0.12, 0.88), rng.range_f64(0.25, 0.88)),
            amp: [(0.0, 0.0); 3],
            omega: [(0.0, 0.0); 3],
            phase: [(0.0, 0.0); 3],
        };
        for i in 0..3 {
            let scale = spread / (1 + i) as f64;
            w.amp[i] = (rng.range_f64(0.3, 1.0) * scale, rng.range_f64(0.2, 0.7) * scale);
            let tau = std::f64::consts::TAU;
            w.omega[i] = (
                tau / rng.range_f64(4.0 + 4.0 * i as f64, 24.0),
                tau / rng.range_f64(4.0 + 4.0 * i as f64, 24.0),
            );
            w.phase[i] = (rng.range_f64(0.0, tau), rng.range_f64(0.0, tau));
        }
        w
    }

    /// Foot position at time `t`, normalised, kept on the pitch.
    fn at(&self, t: f64) -> (f64, f64) {
        let (mut u, mut v) = self.base;
        for i in 0..3 {
            u += self.amp[i].0 * (self.omega[i].0 * t + self.phase[i].0).sin();
            v += self.amp[i].1 * (self.omega[i].1 * t + self.phase[i].1).sin();
        }
        (u.clamp(0.03, 0.97), v.clamp(f64::from(FAR_TOUCHLINE) + 0.09, 0.97))
    }
}

#[derive(Debug, Clone, Copy)]
struct PersonSpec {
    id: u32,
    class: ObjectClass,
    kit: Kit,
    motion: Wander,
}

#[derive(Debug, Clone, Copy)]
struct TextSpec {
    /// Length of one appearance cycle in seconds.
    period_s: f64,
    /// Fraction of the cycle during which the patch is shown.
    duty: f64,
    phase_s: f64,
}

/// What is drawn, in world units. Produced per frame by [`Scene::frame`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Shape {
    /// A person standing at a foot point, scaled by perspective.
    Person { foot: (f32, f32), scale: f32, kit: Kit },
    /// The ball.
    Ball { centre: (f32, f32), radius: f32, spin: f32 },
    /// A text patch: a board at `origin` with characters of height `glyph_h`.
    Text { origin: (f32, f32), glyph_h: f32, label: [u8; MAX_TEXT_LEN], len: u8 },
}

/// One drawable object of a frame, with its world-space bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Drawable {
    pub(crate) id: u32,
    pub(crate) class: ObjectClass,
    /// `(x0, y0, x1, y1)` in world units.
    pub(crate) bounds: (f32, f32, f32, f32),
    pub(crate) shape: Shape,
}

/// Everything visible in one frame, back to front.
#[derive(Debug, Clone)]
pub(crate) struct FrameState {
    pub(crate) items: [Option<Drawable>; MAX_OBJECTS],
    pub(crate) len: usize,
}

impl FrameState {
    pub(crate) fn iter(&self) -> impl Iterator<Item = &Drawable> {
        self.items[..self.len].iter().flatten()
    }
}

/// Text patch geometry (glyph-height units).
pub(crate) const GLYPH_ASPECT: f32 = 0.62;
pub(crate) const GLYPH_GAP: f32 = 0.3;
pub(crate) const TEXT_PAD: f32 = 0.4;

pub(crate) fn text_size(glyph_h: f32, len: usize) -> (f32, f32) {
    let n = len as f32;
    let w = glyph_h * (2.0 * TEXT_PAD + n * GLYPH_ASPECT + (n - 1.0).max(0.0) * GLYPH_GAP);
    (w, glyph_h * (1.0 + 2.0 * TEXT_PAD))
}

/// Person geometry (world units at scale 1, relative to the foot point).
pub(crate) const PERSON_HALF_WIDTH: f32 = 11.5;
pub(crate) const PERSON_HEIGHT: f32 = 72.0;
pub(crate) const BALL_RADIUS: f32 = 5.5;

/// A deterministic procedural soccer scene.
#[derive(Debug, Clone)]
pub struct Scene {
    config: SceneConfig,
    /// World units per sensor pixel.
    world_per_px: f32,
    world_width: f32,
    persons: Vec<PersonSpec>,
    texts: Vec<TextSpec>,
}

impl Scene {
    /// Builds a scene.
    ///
    /// # Errors
    /// [`SceneError`] when the sensor size, frame rate or object count is out of range.
    pub fn new(config: SceneConfig) -> Result<Self, SceneError> {
        let (w, h) = (config.sensor_width, config.sensor_height);
        if w == 0 || h == 0 || w > MAX_SENSOR_WIDTH || h > MAX_SENSOR_HEIGHT {
            return Err(SceneError::SensorSize { width: w, height: h });
        }
        if !(config.fps.is_finite() && config.fps > 0.0) {
            return Err(SceneError::Fps(config.fps));
        }
        let total = config.players as usize
            + config.referees as usize
            + usize::from(config.ball)
            + config.text_patches as usize;
        if total > MAX_OBJECTS {
            return Err(SceneError::TooManyObjects(total));
        }
        let world_per_px = WORLD_HEIGHT / h as f32;
        let world_width = w as f32 * world_per_px;

        let mut rng = Stream::new(config.seed, 1);
        let mut persons = Vec::with_capacity((config.players + config.referees) as usize);
        for i in 0..config.players {
            let team_a = i % 2 == 0;
            let kit = Kit {
                jersey: if team_a { [0.82, 0.12, 0.12] } else { [0.12, 0.26, 0.85] },
                shorts: if team_a { [0.94, 0.94, 0.94] } else { [0.08, 0.08, 0.18] },
                skin: skin_tone(rng.next_u64()),
            };
            persons.push(PersonSpec {
                id: 1 + i,
                class: ObjectClass::Player,
                kit,
                motion: Wander::random(&mut rng, 0.16),
            });
        }
        for i in 0..config.referees {
            let kit = Kit {
                jersey: [0.95, 0.86, 0.10],
                shorts: [0.05, 0.05, 0.05],
                skin: skin_tone(rng.next_u64()),
            };
            persons.push(PersonSpec {
                id: 100 + i,
                class: ObjectClass::Referee,
                kit,
                motion: Wander::random(&mut rng, 0.05),
            });
        }
        let mut trng = Stream::new(config.seed, 2);
        let texts = (0..config.text_patches)
            .map(|_| TextSpec {
                period_s: trng.range_f64(6.0, 20.0),
                duty: trng.range_f64(0.55, 0.95),
                phase_s: trng.range_f64(0.0, 20.0),
            })
            .collect();
        Ok(Self { config, world_per_px, world_width, persons, texts })
    }

    /// The settings this scene was built from.
    pub fn config(&self) -> &SceneConfig {
        &self.config
    }

    /// World units per sensor pixel.
    pub(crate) fn world_per_px(&self) -> f32 {
        self.world_per_px
    }

    /// World width in world units.
    pub(crate) fn world_width(&self) -> f32 {
        self.world_width
    }

    pub(crate) fn seed32(&self) -> u32 {
        (self.config.seed ^ (self.config.seed >> 32)) as u32
    }

    /// Scene time of frame `sequence`, in seconds.
    pub fn time_of(&self, sequence: u64) -> f64 {
        sequence as f64 / self.config.fps
    }

    /// Foot position of the ball at time `t` (normalised).
    fn ball_at(&self, t: f64) -> (f64, f64) {
        let k = (t / PASS_PERIOD_S).floor();
        let tau = t / PASS_PERIOD_S - k;
        let from = self.pass_target(k as i64);
        let to = self.pass_target(k as i64 + 1);
        // A kick: fast at first, slowing down towards the receiver.
        let ease = 1.0 - (1.0 - tau) * (1.0 - tau);
        (from.0 + (to.0 - from.0) * ease, from.1 + (to.1 - from.1) * ease)
    }

    /// Where the ball arrives at the start of pass `k`: the feet of a player at that moment.
    fn pass_target(&self, k: i64) -> (f64, f64) {
        let players = self.config.players as u64;
        let t = k as f64 * PASS_PERIOD_S;
        if players == 0 {
            let h = hash3(self.config.seed, 3, k as u64, 0);
            return (0.1 + 0.8 * f64::from(unit(h)), 0.3 + 0.6 * f64::from(unit(h >> 7)));
        }
        let j = hash3(self.config.seed, 3, k as u64, 1) % players;
        let (u, v) = self.persons[j as usize].motion.at(t);
        (u + 0.012, v - 0.004)
    }

    fn referee_at(&self, spec: &PersonSpec, t: f64) -> (f64, f64) {
        if !self.config.ball {
            return spec.motion.at(t);
        }
        // The referee trails the play: a lagged, smoothed ball position plus its own wander.
        let mut bu = 0.0;
        let mut bv = 0.0;
        for lag in [0.6, 1.2, 1.8, 2.4] {
            let (u, v) = self.ball_at(t - lag);
            bu += u / 4.0;
            bv += v / 4.0;
        }
        let (wu, wv) = spec.motion.at(t);
        let u = 0.5 + 0.75 * (bu - 0.5) + (wu - spec.motion.base.0) - 0.06;
        let v = 0.55 + 0.6 * (bv - 0.55) + (wv - spec.motion.base.1) + 0.05;
        (u.clamp(0.03, 0.97), v.clamp(f64::from(FAR_TOUCHLINE) + 0.09, 0.97))
    }

    /// Perspective scale at normalised height `v`: far players look smaller.
    fn depth_scale(v: f64) -> f32 {
        (0.72 + 0.48 * v) as f32
    }

    /// Everything drawn in frame `sequence`, sorted back to front.
    pub(crate) fn frame(&self, sequence: u64) -> FrameState {
        let t = self.time_of(sequence);
        let ww = f64::from(self.world_width);
        let wh = f64::from(WORLD_HEIGHT);
        let mut state = FrameState { items: [None; MAX_OBJECTS], len: 0 };
        let mut push = |d: Drawable| {
            if state.len < MAX_OBJECTS {
                state.items[state.len] = Some(d);
                state.len += 1;
            }
        };

        // Text patches lie flat on the scene (boards, signs): drawn first, under the people.
        for (i, spec) in self.texts.iter().enumerate() {
            let cycle_pos = (t + spec.phase_s) / spec.period_s;
            let cycle = cycle_pos.floor();
            if cycle_pos - cycle >= spec.duty {
                continue; // hidden in this part of the cycle
            }
            let c = cycle as i64 as u64;
            let h = |salt: u64| hash3(self.config.seed, 10 + i as u64, c, salt);
            let len = 3 + (h(1) % 6) as usize;
            let glyph_h = 13.0 + 15.0 * unit(h(2));
            let mut label = [0u8; MAX_TEXT_LEN];
            for (j, ch) in label.iter_mut().enumerate().take(len) {
                *ch = ALPHABET[(h(100 + j as u64) % ALPHABET.len() as u64) as usize];
            }
            let (w, hgt) = text_size(glyph_h, len);
            // Half the patches sit on the advertising boards, the rest anywhere; some drift.
            let (x0, y0) = if h(3) % 2 == 0 {
                (
                    f64::from(unit(h(4))) * (ww - f64::from(w)),
                    (f64::from(FAR_TOUCHLINE) * wh - f64::from(hgt) - 6.0).max(0.0),
                )
            } else {
                (
                    f64::from(unit(h(4))) * (ww - f64::from(w)),
                    f64::from(unit(h(5))) * (wh - f64::from(hgt)),
                )
            };
            let drift = if h(6) % 3 == 0 { 0.0 } else { (f64::from(unit(h(7))) - 0.5) * 60.0 };
            let since = (cycle_pos - cycle) * spec.period_s;
            let x = (x0 + drift * since).clamp(0.0, (ww - f64::from(w)).max(0.0)) as f32;
            let y = y0 as f32;
            push(Drawable {
                id: text_id(i as u32, c),
                class: ObjectClass::Text,
                bounds: (x, y, x + w, y + hgt),
                shape: Shape::Text { origin: (x, y), glyph_h, label, len: len as u8 },
            });
        }

        // People and the ball, painter-sorted by the height of their foot point.
        let mut movers: [Option<(f32, Drawable)>; MAX_OBJECTS] = [None; MAX_OBJECTS];
        let mut n = 0;
        for spec in &self.persons {
            let (u, v) = match spec.class {
                ObjectClass::Referee => self.referee_at(spec, t),
                _ => spec.motion.at(t),
            };
            let scale = Self::depth_scale(v);
            let foot = ((u * ww) as f32, (v * wh) as f32);
            let hw = PERSON_HALF_WIDTH * scale;
            let d = Drawable {
                id: spec.id,
                class: spec.class,
                bounds: (foot.0 - hw, foot.1 - PERSON_HEIGHT * scale, foot.0 + hw, foot.1 + 1.0),
                shape: Shape::Person { foot, scale, kit: spec.kit },
            };
            movers[n] = Some((foot.1, d));
            n += 1;
        }
        if self.config.ball {
            let (u, v) = self.ball_at(t);
            let radius = BALL_RADIUS * Self::depth_scale(v);
            let centre = ((u * ww) as f32, (v * wh) as f32 - radius);
            let d = Drawable {
                id: 200,
                class: ObjectClass::Ball,
                bounds: (
                    centre.0 - radius,
                    centre.1 - radius,
                    centre.0 + radius,
                    centre.1 + radius,
                ),
                shape: Shape::Ball { centre, radius, spin: (t * 9.0) as f32 },
            };
            movers[n] = Some((centre.1 + radius, d));
            n += 1;
        }
        movers[..n].sort_by(|a, b| {
            let ka = a.map_or(0.0, |m| m.0);
            let kb = b.map_or(0.0, |m| m.0);
            ka.total_cmp(&kb)
        });
        for m in movers[..n].iter().flatten() {
            push(m.1);
        }
        state
    }

    /// Ground truth of frame `sequence`: every object's id, class and box in sensor pixels,
    /// in drawing order (back to front). `out` is cleared first.
    pub fn ground_truth(&self, sequence: u64, out: &mut Vec<GroundTruth>) {
        out.clear();
        let k = self.world_per_px;
        for d in self.frame(sequence).iter() {
            let (x0, y0, x1, y1) = d.bounds;
            let bbox = BoxF { x: x0 / k, y: y0 / k, w: (x1 - x0) / k, h: (y1 - y0) / k };
            let text = match d.shape {
                Shape::Text { glyph_h, label, len, .. } => Some(TextLabel {
                    chars: label,
                    len,
                    char_height_px: (glyph_h / k).round() as u32,
                }),
                _ => None,
            };
            out.push(GroundTruth { id: d.id, class: d.class, bbox, text });
        }
    }
}

/// Object id of appearance `cycle` of text patch `patch`.
fn text_id(patch: u32, cycle: u64) -> u32 {
    0x8000_0000 | (patch << 20) | (cycle as u32 & 0x000f_ffff)
}

fn skin_tone(h: u64) -> [f32; 3] {
    let t = unit(h);
    [0.93 - 0.55 * t, 0.74 - 0.45 * t, 0.60 - 0.38 * t]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Scene {
        Scene::new(SceneConfig::default()).unwrap()
    }

    #[test]
    fn rejects_bad_settings() {
        let c = SceneConfig { sensor_width: 16385, ..SceneConfig::default() };
        assert!(matches!(Scene::new(c), Err(SceneError::SensorSize { .. })));
        let c = SceneConfig { fps: 0.0, ..SceneConfig::default() };
        assert!(matches!(Scene::new(c), Err(SceneError::Fps(_))));
        let c = SceneConfig { players: 70, ..SceneConfig::default() };
        assert!(matches!(Scene::new(c), Err(SceneError::TooManyObjects(_))));
    }

    #[test]
    fn ground_truth_is_deterministic_and_has_every_class() {
        let s = scene();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        s.ground_truth(123, &mut a);
        Scene::new(SceneConfig::default()).unwrap().ground_truth(123, &mut b);
        assert_eq!(a, b);
        for class in [ObjectClass::Ball, ObjectClass::Player, ObjectClass::Referee] {
            assert!(a.iter().any(|g| g.class == class), "{class:?} missing");
        }
        assert_eq!(a.iter().filter(|g| g.class == ObjectClass::Player).count(), 14);
        // Over a minute, text appears and comes back with new ids.
        let mut text_ids = std::collections::HashSet::new();
        for seq in (0..1800).step_by(15) {
            s.ground_truth(seq, &mut a);
            text_ids.extend(a.iter().filter(|g| g.class == ObjectClass::Text).map(|g| g.id));
        }
        assert!(text_ids.len() > 6, "only {} text appearances", text_ids.len());
    }

    #[test]
    fn ball_is_small_and_fast_players_are_slower() {
        let s = scene();
        let mut gt = Vec::new();
        let mut ball_path = 0.0;
        let mut player_path = 0.0;
        let mut prev: Option<(BoxF, BoxF)> = None;
        for seq in 0..300 {
            s.ground_truth(seq, &mut gt);
            let ball = gt.iter().find(|g| g.class == ObjectClass::Ball).unwrap().bbox;
            let p1 = gt.iter().find(|g| g.id == 1).unwrap().bbox;
            assert!(ball.w < 15.0 && ball.w > 5.0, "ball is {} px wide", ball.w);
            if let Some((pb, pp)) = prev {
                let d = |a: BoxF, b: BoxF| {
                    let (ax, ay) = a.centre();
                    let (bx, by) = b.centre();
                    ((ax - bx).powi(2) + (ay - by).powi(2)).sqrt()
                };
                ball_path += d(ball, pb);
                player_path += d(p1, pp);
            }
            prev = Some((ball, p1));
        }
        // Ten seconds: the ball covers far more ground than a player.
        assert!(ball_path > 3.0 * player_path, "ball {ball_path} vs player {player_path}");
        assert!(ball_path > 2000.0, "ball moved only {ball_path} px in 10 s");
    }

    #[test]
    fn geometry_scales_with_the_sensor() {
        let small = scene();
        let big = Scene::new(SceneConfig {
            sensor_width: 16384,
            sensor_height: 12288,
            ..SceneConfig::default()
        })
        .unwrap();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        small.ground_truth(10, &mut a);
        big.ground_truth(10, &mut b);
        let pa = a.iter().find(|g| g.id == 3).unwrap().bbox;
        let pb = b.iter().find(|g| g.id == 3).unwrap().bbox;
        let ratio = pb.h / pa.h;
        assert!((ratio - 12288.0 / 1080.0).abs() < 0.01, "height ratio {ratio}");
    }

    #[test]
    fn text_labels_use_the_alphabet() {
        let s = scene();
        let mut gt = Vec::new();
        s.ground_truth(0, &mut gt);
        for g in gt.iter().filter(|g| g.class == ObjectClass::Text) {
            let label = g.text.unwrap();
            assert!((3..=8).contains(&label.as_str().len()));
            assert!(label.as_str().bytes().all(|c| ALPHABET.contains(&c)));
            assert!((13..=28).contains(&label.char_height_px));
        }
    }
}
