//! The soccer world: a pitch with markings, a crowd, advertising boards with words, players of
//! two teams, referees and a ball passed between the players, seen by a static wide camera or
//! by a broadcast camera that pans and zooms to follow the play.
//!
//! World units: the pitch world is [`IMAGE_HEIGHT`] units high and as wide as the image, so the
//! static camera shows it whole (image = world). The broadcast camera shows `1/zoom` of it.
//!
//! Sizes follow broadcast footage at 1920×1080: with the broadcast camera a player is 42–97
//! pixels tall (median about 60) and the ball about 6–15 pixels across, as measured on
//! 1920×1080 match footage (mean box area 1,600–2,000 px² for players at an aspect of 0.47,
//! 110–126 px² for the ball; `eval/scenes/default.toml` cites the sources).

use crate::font::Face;
use crate::hash::{Stream, hash3, unit};
use crate::scene::{
    CameraMotion, Drawable, FrameState, IMAGE_HEIGHT, Kit, MAX_OBJECTS, ObjectClass, SceneConfig,
    Shape, TextPatch, View, person, text,
};
use crate::words;

/// Far (upper) touchline, as a fraction of the world height.
pub(crate) const FAR_TOUCHLINE: f32 = 0.12;
/// Near (lower) touchline, as a fraction of the world height.
pub(crate) const NEAR_TOUCHLINE: f32 = 0.985;
/// Bottom of the stand (top of the advertising boards), world units.
pub(crate) const STAND_END: f32 = 0.085 * IMAGE_HEIGHT;
/// Bottom of the advertising boards, world units.
pub(crate) const BOARDS_END: f32 = FAR_TOUCHLINE * IMAGE_HEIGHT - 3.5;
/// Seconds from one possession (a player receives the ball) to the next.
const POSSESSION_S: f64 = 2.4;

/// The ball's holders of consecutive possessions `first..first + len` ([`Soccer::holders`]).
struct Holders {
    first: i64,
    len: usize,
    of: [usize; Holders::MAX],
}

impl Holders {
    const MAX: usize = 12;

    /// The holder of possession `k`, if it is here.
    fn get(&self, k: i64) -> Option<usize> {
        let i = usize::try_from(k.checked_sub(self.first)?).ok()?;
        (i < self.len).then(|| self.of[i])
    }
}
/// Ball radius in world units at depth scale 1.
pub(crate) const BALL_RADIUS: f32 = 5.5;
/// How much smaller people and the ball are under the broadcast camera (its zoom makes up
/// for it): median player height about 60 px at 1080 lines.
const BROADCAST_OBJECT_SCALE: f32 = 0.5;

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

/// One advertising board slot: shows a word, then the next.
#[derive(Debug, Clone, Copy)]
struct BoardSpec {
    /// Centre of the slot, world units.
    x: f32,
    /// Length of one word's cycle in seconds.
    period_s: f64,
    /// Fraction of the cycle the word is shown (the board is blank in between).
    duty: f64,
    phase_s: f64,
}

/// Ink and paper colours of the board words.
const BOARD_COLOURS: [([f32; 3], [f32; 3]); 5] = [
    ([0.97, 0.97, 0.95], [0.08, 0.18, 0.55]),
    ([0.98, 0.85, 0.10], [0.06, 0.06, 0.07]),
    ([0.05, 0.05, 0.06], [0.96, 0.96, 0.94]),
    ([0.97, 0.97, 0.95], [0.78, 0.12, 0.10]),
    ([0.97, 0.97, 0.95], [0.06, 0.45, 0.22]),
];

/// The pitch, its people, its ball and its boards.
#[derive(Debug, Clone)]
pub(crate) struct Soccer {
    seed: u64,
    world_width: f32,
    camera: CameraMotion,
    ball: bool,
    persons: Vec<PersonSpec>,
    players: usize,
    boards: Vec<BoardSpec>,
    zoom_mid: f64,
    zoom_amp: f64,
    zoom_omega: f64,
    zoom_phase: f64,
    play_omega: f64,
    play_phase: f64,
}

impl Soccer {
    pub(crate) fn new(config: &SceneConfig, world_width: f32) -> Self {
        let mut rng = Stream::new(config.seed, 1);
        let mut persons = Vec::with_capacity((config.players + config.referees) as usize);
        for i in 0..config.players {
            let team_a = i % 2 == 0;
            let kit = Kit::plain(
                if team_a { [0.82, 0.12, 0.12] } else { [0.12, 0.26, 0.85] },
                if team_a { [0.94, 0.94, 0.94] } else { [0.08, 0.08, 0.18] },
                skin_tone(rng.next_u64()),
                hair_colour(rng.next_u64()),
                BOOTS[(rng.next_u64() % BOOTS.len() as u64) as usize],
            )
            .with_number(1 + i / 2 + if team_a { 0 } else { 11 });
            persons.push(PersonSpec {
                id: 1 + i,
                class: ObjectClass::Player,
                kit,
                motion: Wander::random(&mut rng, 0.16),
            });
        }
        for i in 0..config.referees {
            let kit = Kit::plain(
                [0.95, 0.86, 0.10],
                [0.05, 0.05, 0.05],
                skin_tone(rng.next_u64()),
                hair_colour(rng.next_u64()),
                [0.05, 0.05, 0.05],
            );
            persons.push(PersonSpec {
                id: 100 + i,
                class: ObjectClass::Referee,
                kit,
                motion: Wander::random(&mut rng, 0.05),
            });
        }
        let mut brng = Stream::new(config.seed, 2);
        let n = config.text_patches.max(1) as f32;
        let boards = (0..config.text_patches)
            .map(|i| BoardSpec {
                x: (i as f32 + 0.5 + 0.3 * (brng.range_f64(-1.0, 1.0) as f32)) * world_width / n,
                period_s: brng.range_f64(5.0, 12.0),
                duty: brng.range_f64(0.7, 0.95),
                phase_s: brng.range_f64(0.0, 12.0),
            })
            .collect();
        let mut crng = Stream::new(config.seed, 4);
        Self {
            seed: config.seed,
            world_width,
            camera: config.camera,
            ball: config.ball,
            persons,
            players: config.players as usize,
            boards,
            zoom_mid: crng.range_f64(1.6, 1.9),
            zoom_amp: crng.range_f64(0.15, 0.3),
            zoom_omega: std::f64::consts::TAU / crng.range_f64(6.0, 15.0),
            zoom_phase: crng.range_f64(0.0, std::f64::consts::TAU),
            play_omega: std::f64::consts::TAU / crng.range_f64(25.0, 45.0),
            play_phase: crng.range_f64(0.0, std::f64::consts::TAU),
        }
    }

    /// Feet of the player who holds the ball during possession `k` (or a spot, without
    /// players).
    fn holder_feet(&self, k: i64, t: f64, holders: &Holders) -> (f64, f64) {
        if self.players == 0 {
            let h = hash3(self.seed, 3, k as u64, 0);
            return (0.1 + 0.8 * f64::from(unit(h)), 0.3 + 0.6 * f64::from(unit(h >> 7)));
        }
        let j = holders.get(k).unwrap_or_else(|| self.holder(k));
        self.player_at(j, t)
    }

    /// Index of the player holding the ball in possession `k`. Most passes go to one of the
    /// three players nearest the passer; every fourth is a long ball to anyone.
    fn holder(&self, k: i64) -> usize {
        let from = (!self.long_ball(k)).then(|| self.holder(k - 1));
        self.holder_after(k, from)
    }

    /// Whether possession `k` starts with a long ball to anyone (its holder does not depend
    /// on the passer's).
    fn long_ball(&self, k: i64) -> bool {
        k.rem_euclid(4) == 0 || self.players < 4
    }

    /// [`Self::holder`] of possession `k`, given the holder of possession `k - 1` where it
    /// matters (`from`: `None` exactly when [`Self::long_ball`]).
    fn holder_after(&self, k: i64, from: Option<usize>) -> usize {
        let n = self.players;
        let pick = |salt: u64| hash3(self.seed, 3, k as u64, salt);
        let Some(from) = from else {
            return (pick(1) % n as u64) as usize;
        };
        let t = k as f64 * POSSESSION_S;
        let (fu, fv) = self.player_at(from, t);
        let mut near: [(f64, usize); 3] = [(f64::INFINITY, 0); 3];
        for j in 0..n {
            if j == from {
                continue;
            }
            let (u, v) = self.player_at(j, t);
            let d = (u - fu).hypot(v - fv);
            if d < near[2].0 {
                near[2] = (d, j);
                near.sort_by(|a, b| a.0.total_cmp(&b.0));
            }
        }
        near[(pick(2) % 3) as usize].1
    }

    /// The holders of every possession the ball is in between times `from` and `to` (and the
    /// one after), each worked out once: [`Self::holder`] goes back through the passes to the
    /// last long ball, and one frame asks for the ball 10 times, and 4 more per referee.
    fn holders(&self, from: f64, to: f64) -> Holders {
        let mut h = Holders { first: 0, len: 0, of: [0; Holders::MAX] };
        if self.players == 0 {
            return h;
        }
        let lo = (from / POSSESSION_S).floor() as i64;
        let hi = (to / POSSESSION_S).floor() as i64 + 1;
        // From the last long ball at or before `lo` (one of every four possessions), whose
        // holder does not depend on an earlier one.
        h.first = (lo - 3..=lo).rev().find(|&k| self.long_ball(k)).unwrap_or(lo);
        for k in h.first..=hi {
            if h.len == Holders::MAX {
                break; // a longer span than frames ask for: the rest is worked out as asked
            }
            let from = if self.long_ball(k) {
                None
            } else if h.len == 0 {
                Some(self.holder(k - 1))
            } else {
                Some(h.of[h.len - 1])
            };
            h.of[h.len] = self.holder_after(k, from);
            h.len += 1;
        }
        h
    }

    /// Where the ball sits at its holder's feet in possession `k`: in front, beside or behind
    /// them (behind, the holder's body hides it).
    fn carry_offset(&self, k: i64) -> (f64, f64) {
        match hash3(self.seed, 5, k as u64, 0) % 4 {
            0 => (0.010, 0.006),  // in front, to the right
            1 => (-0.010, 0.006), // in front, to the left
            2 => (0.002, -0.005), // behind the legs
            _ => (0.012, -0.002), // beside
        }
    }

    /// The ball at time `t`: normalised ground position and height above it (world units).
    fn ball_at(&self, t: f64, holders: &Holders) -> (f64, f64, f64) {
        let k = (t / POSSESSION_S).floor();
        let tau = t / POSSESSION_S - k;
        let k = k as i64;
        let h = |salt: u64| f64::from(unit(hash3(self.seed, 6, k as u64, salt)));
        // Each possession: the holder keeps (dribbles) the ball for 1.1–1.8 s, then passes.
        let hold = 0.45 + 0.3 * h(1);
        let add = |p: (f64, f64), o: (f64, f64)| (p.0 + o.0, p.1 + o.1);
        if tau < hold {
            let (u, v) = add(self.holder_feet(k, t, holders), self.carry_offset(k));
            return (u, v, 0.0);
        }
        let kick = (k as f64 + hold) * POSSESSION_S;
        let from = add(self.holder_feet(k, kick, holders), self.carry_offset(k));
        let arrive = (k + 1) as f64 * POSSESSION_S;
        let to = add(self.holder_feet(k + 1, arrive, holders), self.carry_offset(k + 1));
        let s = (tau - hold) / (1.0 - hold);
        // Fast off the foot, slowing towards the receiver.
        let ease = 1.0 - (1.0 - s) * (1.0 - s);
        let (u, v) = (from.0 + (to.0 - from.0) * ease, from.1 + (to.1 - from.1) * ease);
        // Long balls are lofted more often than short passes: a parabola up to 20–70 units.
        let long = (k + 1).rem_euclid(4) == 0;
        let lofted = h(2) < if long { 0.6 } else { 0.08 };
        let height = if lofted { 4.0 * (20.0 + 50.0 * h(3)) * s * (1.0 - s) } else { 0.0 };
        (u, v, height)
    }

    fn referee_at(&self, spec: &PersonSpec, t: f64, holders: &Holders) -> (f64, f64) {
        if !self.ball {
            return spec.motion.at(t);
        }
        // The referee trails the play: a lagged, smoothed ball position plus its own wander.
        let mut bu = 0.0;
        let mut bv = 0.0;
        for lag in [0.6, 1.2, 1.8, 2.4] {
            let (u, v, _) = self.ball_at(t - lag, holders);
            bu += u / 4.0;
            bv += v / 4.0;
        }
        let (wu, wv) = spec.motion.at(t);
        let u = 0.5 + 0.75 * (bu - 0.5) + (wu - spec.motion.base.0) - 0.06;
        let v = 0.55 + 0.6 * (bv - 0.55) + (wv - spec.motion.base.1) + 0.05;
        (u.clamp(0.03, 0.97), v.clamp(f64::from(FAR_TOUCHLINE) + 0.09, 0.97))
    }

    /// Where the play is at time `t` (normalised): a slow drift up and down the pitch that
    /// the whole team shape follows.
    fn play_centre(&self, t: f64) -> (f64, f64) {
        let (a, b) = (self.play_phase, 1.7 * self.play_phase + 1.0);
        (
            0.5 + 0.22 * (self.play_omega * t + a).sin()
                + 0.08 * (2.3 * self.play_omega * t + b).sin(),
            0.56 + 0.12 * (0.7 * self.play_omega * t + b).sin(),
        )
    }

    /// Player `j`'s feet at time `t`: their own wander around a base position, with the
    /// team shape pulled towards the play and squeezed around it, so players bunch up and
    /// cross each other near the ball as in a match.
    fn player_at(&self, j: usize, t: f64) -> (f64, f64) {
        let p = &self.persons[j];
        let (u, v) = p.motion.at(t);
        let (cu, cv) = self.play_centre(t);
        let pull = 0.55 + 0.25 * f64::from(unit(hash3(self.seed, 7, j as u64, 0)));
        let (su, sv) = (u + pull * (cu - 0.5), v + pull * (cv - 0.56));
        let squeeze = 0.8;
        let u = cu + squeeze * (su - cu);
        let v = cv + squeeze * (sv - cv);
        (u.clamp(0.03, 0.97), v.clamp(f64::from(FAR_TOUCHLINE) + 0.09, 0.97))
    }

    /// Perspective scale at normalised height `v`: far players look smaller.
    fn depth_scale(v: f64) -> f32 {
        (0.72 + 0.48 * v) as f32
    }

    /// The camera at time `t`: world origin of the view and zoom.
    fn view(&self, t: f64, holders: &Holders) -> (f32, f32, f32) {
        if self.camera == CameraMotion::Static {
            return (0.0, 0.0, 1.0);
        }
        let zoom = self.zoom_mid + self.zoom_amp * (self.zoom_omega * t + self.zoom_phase).sin();
        // The operator follows the play smoothly: the ball as it was over the last 2.4 s
        // (recent positions weigh more), pulled towards the players' centroid. Pans stay
        // around 100–300 px/s; only the ball moves faster than the camera.
        let (mut bu, mut bv, mut wsum) = (0.0, 0.0, 0.0);
        for i in 0..9 {
            let lag = 0.3 * f64::from(i);
            let w = 1.0 - f64::from(i) / 9.0;
            let (u, v) = if self.ball {
                let (u, v, _) = self.ball_at(t - lag, holders);
                (u, v)
            } else {
                (0.5, 0.55)
            };
            bu += w * u;
            bv += w * v;
            wsum += w;
        }
        let (mut pu, mut pv) = (0.5, 0.55);
        if self.players > 0 {
            (pu, pv) = (0.0, 0.0);
            for j in 0..self.players {
                let (u, v) = self.player_at(j, t);
                pu += u / self.players as f64;
                pv += v / self.players as f64;
            }
        }
        let cu = 0.6 * bu / wsum + 0.4 * pu;
        let cv = 0.6 * bv / wsum + 0.4 * pv;
        let (ww, wh) = (f64::from(self.world_width), f64::from(IMAGE_HEIGHT));
        let (vw, vh) = (ww / zoom, wh / zoom);
        // Framed a little above the ball: the play ahead of it is up the screen.
        let x0 = (cu * ww - vw / 2.0).clamp(0.0, ww - vw);
        let y0 = (cv * wh - 0.55 * vh).clamp(0.0, wh - vh);
        (x0 as f32, y0 as f32, zoom as f32)
    }

    /// Everything drawn at time `t`, back to front, in image units.
    pub(crate) fn frame(&self, t: f64) -> FrameState {
        // The camera and the referee follow where the ball was over the last 2.4 s.
        let holders = self.holders(t - 2.4, t);
        let (x0, y0, zoom) = self.view(t, &holders);
        let to_img = |x: f32, y: f32| ((x - x0) * zoom, (y - y0) * zoom);
        let mut state = FrameState::new(View::Pitch { x0, y0, zoom });
        let ww = f64::from(self.world_width);
        let wh = f64::from(IMAGE_HEIGHT);
        let object_scale =
            if self.camera == CameraMotion::Broadcast { BROADCAST_OBJECT_SCALE } else { 1.0 };

        // Words on the advertising boards, first: everything else is in front of them.
        let strip = BOARDS_END - STAND_END;
        for (i, b) in self.boards.iter().enumerate() {
            let cycle_pos = (t + b.phase_s) / b.period_s;
            let cycle = cycle_pos.floor();
            if cycle_pos - cycle >= b.duty {
                continue; // the board shows no word in this part of the cycle
            }
            let c = cycle as i64 as u64;
            let h = |salt: u64| hash3(self.seed, 10 + i as u64, c, salt);
            let (label, len) = words::label(h(1));
            let face = if h(2) % 3 == 0 { Face::Serif } else { Face::Sans };
            let (ink, paper) = BOARD_COLOURS[(h(3) % BOARD_COLOURS.len() as u64) as usize];
            let centre = to_img(b.x, STAND_END + 0.5 * strip);
            let patch = TextPatch::new(
                label,
                len,
                face,
                centre,
                0.42 * strip * zoom,
                0.0,
                1.0,
                0.3,
                ink,
                paper,
            );
            state.push(text(text_id(i as u32, c), patch));
        }

        // People and the ball, painter-sorted by the height of their foot point.
        let mut movers: [Option<(f32, Drawable)>; MAX_OBJECTS] = [None; MAX_OBJECTS];
        let mut n = 0;
        let mut shadow = None;
        for spec in &self.persons {
            let (u, v) = match spec.class {
                ObjectClass::Referee => self.referee_at(spec, t, &holders),
                _ => self.player_at((spec.id - 1) as usize, t),
            };
            let scale = Self::depth_scale(v) * object_scale * zoom;
            let foot = to_img((u * ww) as f32, (v * wh) as f32);
            movers[n] = Some((foot.1, person(spec.id, Some(spec.class), foot, scale, spec.kit)));
            n += 1;
        }
        if self.ball {
            let (u, v, height) = self.ball_at(t, &holders);
            let radius = BALL_RADIUS * Self::depth_scale(v) * object_scale * zoom;
            let ground = to_img((u * ww) as f32, (v * wh) as f32);
            let centre = (ground.0, ground.1 - radius - height as f32 * zoom);
            let d = Drawable {
                id: 200,
                class: Some(ObjectClass::Ball),
                bounds: (
                    centre.0 - radius,
                    centre.1 - radius,
                    centre.0 + radius,
                    centre.1 + radius,
                ),
                shape: Shape::Ball { centre, radius, spin: (t * 9.0) as f32 },
            };
            movers[n] = Some((ground.1, d));
            n += 1;
            if height > 0.0 {
                let (rx, ry) = (1.2 * radius, 0.45 * radius);
                shadow = Some(Drawable {
                    id: 0,
                    class: None,
                    bounds: (ground.0 - rx, ground.1 - ry, ground.0 + rx, ground.1 + ry),
                    shape: Shape::Shadow { centre: ground, rx, ry },
                });
            }
        }
        if let Some(s) = shadow {
            state.push(s);
        }
        movers[..n].sort_by(|a, b| {
            let ka = a.map_or(0.0, |m| m.0);
            let kb = b.map_or(0.0, |m| m.0);
            ka.total_cmp(&kb)
        });
        for m in movers[..n].iter().flatten() {
            state.push(m.1);
        }
        state
    }
}

/// Object id of appearance `cycle` of board word `slot`.
fn text_id(slot: u32, cycle: u64) -> u32 {
    0x8000_0000 | (slot << 20) | (cycle as u32 & 0x000f_ffff)
}

/// Boot colours.
const BOOTS: [[f32; 3]; 5] = [
    [0.05, 0.05, 0.06],
    [0.95, 0.95, 0.95],
    [0.95, 0.45, 0.10],
    [0.20, 0.75, 0.30],
    [0.15, 0.35, 0.90],
];

pub(crate) fn hair_colour(h: u64) -> [f32; 3] {
    const HAIR: [[f32; 3]; 5] = [
        [0.10, 0.07, 0.05],
        [0.30, 0.18, 0.08],
        [0.62, 0.45, 0.22],
        [0.85, 0.75, 0.45],
        [0.55, 0.55, 0.55],
    ];
    HAIR[(h % HAIR.len() as u64) as usize]
}

pub(crate) fn skin_tone(h: u64) -> [f32; 3] {
    let t = unit(h);
    [0.93 - 0.55 * t, 0.74 - 0.45 * t, 0.60 - 0.38 * t]
}

#[cfg(test)]
mod tests {
    use crate::geometry::BoxF;
    use crate::scene::{CameraMotion, ObjectClass, Scene, SceneConfig};

    fn scene() -> Scene {
        Scene::new(SceneConfig::default()).unwrap()
    }

    fn broadcast(seed: u64) -> Scene {
        Scene::new(SceneConfig { seed, camera: CameraMotion::Broadcast, ..SceneConfig::default() })
            .unwrap()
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
        // Over a minute, words appear on the boards and change, with new ids.
        let mut text_ids = std::collections::HashSet::new();
        for seq in (0..1800).step_by(15) {
            s.ground_truth(seq, &mut a);
            text_ids.extend(a.iter().filter(|g| g.class == ObjectClass::Text).map(|g| g.id));
        }
        assert!(text_ids.len() > 12, "only {} words", text_ids.len());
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
        assert!(ball_path > 1500.0, "ball moved only {ball_path} px in 10 s");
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
    fn the_broadcast_camera_pans_zooms_and_loses_objects() {
        let s = broadcast(11);
        let mut gt = Vec::new();
        let (mut heights, mut balls, mut out_of_view) = (Vec::new(), Vec::new(), 0usize);
        let mut centres = Vec::new();
        for seq in (0..900).step_by(3) {
            s.ground_truth(seq, &mut gt);
            let players: Vec<_> = gt.iter().filter(|g| g.class == ObjectClass::Player).collect();
            out_of_view += 14 - players.len();
            heights.extend(players.iter().map(|g| g.bbox.h));
            if let Some(b) = gt.iter().find(|g| g.class == ObjectClass::Ball) {
                balls.push(b.bbox.w);
                centres.push(b.bbox.centre().0);
            }
        }
        heights.sort_by(f32::total_cmp);
        let median = heights[heights.len() / 2];
        assert!((45.0..80.0).contains(&median), "median player height {median}");
        balls.sort_by(f32::total_cmp);
        let ball = balls[balls.len() / 2];
        assert!((6.0..16.0).contains(&ball), "median ball width {ball}");
        assert!(out_of_view > 300, "players leave the view: {out_of_view}");
        // Following the ball keeps it near the middle more than a static camera would.
        let near_middle = centres.iter().filter(|&&x| (x - 960.0).abs() < 500.0).count();
        assert!(near_middle * 10 > centres.len() * 7, "{near_middle} of {}", centres.len());
    }

    #[test]
    fn the_broadcast_camera_pans_smoothly() {
        // How far a fixed point of the pitch moves on screen from one frame to the next.
        let cfg =
            SceneConfig { seed: 11, camera: CameraMotion::Broadcast, ..SceneConfig::default() };
        let world = super::Soccer::new(&cfg, 1920.0);
        let mut pans = Vec::new();
        for seq in 0..900u32 {
            let (t0, t1) = (f64::from(seq) / 30.0, f64::from(seq + 1) / 30.0);
            let view = |t: f64| world.view(t, &world.holders(t - 2.4, t));
            let ((x0, y0, z0), (x1, y1, z1)) = (view(t0), view(t1));
            // The pitch centre in image pixels, before and after.
            let p0 = ((960.0 - x0) * z0, (540.0 - y0) * z0);
            let p1 = ((960.0 - x1) * z1, (540.0 - y1) * z1);
            pans.push((p1.0 - p0.0).hypot(p1.1 - p0.1));
        }
        pans.sort_by(f32::total_cmp);
        let (median, max) = (pans[pans.len() / 2], pans[pans.len() - 1]);
        assert!(
            median > 0.5 && median < 8.0 && max < 25.0,
            "pan px/frame: median {median}, max {max}"
        );
    }

    #[test]
    fn a_frame_s_table_of_holders_is_the_chain_of_passes() {
        for (seed, players) in [(11, 22), (5, 3), (8, 0), (21, 9)] {
            let cfg = SceneConfig { seed, players, ..SceneConfig::default() };
            let world = super::Soccer::new(&cfg, 1920.0);
            for seq in [0u32, 1, 71, 72, 73, 500, 2999] {
                let t = f64::from(seq) / 30.0;
                let h = world.holders(t - 2.4, t);
                if players == 0 {
                    assert_eq!(h.len, 0);
                    continue;
                }
                // Every possession a frame asks for (the ball 2.4 s back, the next holder).
                let lo = ((t - 2.4) / super::POSSESSION_S).floor() as i64;
                let hi = (t / super::POSSESSION_S).floor() as i64 + 1;
                for k in lo..=hi {
                    assert_eq!(h.get(k), Some(world.holder(k)), "seed {seed}, frame {seq}, k {k}");
                }
                for (k, t2) in [(lo - 40, t - 96.0), (hi + 9, t + 30.0)] {
                    assert_eq!(h.get(k), None, "{k}");
                    // Outside the table the ball is where the chain of passes puts it.
                    let far = world.holders(t2 - 2.4, t2);
                    assert_eq!(world.ball_at(t2, &h), world.ball_at(t2, &far));
                }
            }
        }
    }

    #[test]
    fn the_ball_is_carried_lofted_and_sometimes_hidden_behind_its_holder() {
        let s = scene();
        let mut gt = Vec::new();
        let (mut hidden, mut frames) = (0, 0);
        for seq in 0..2700 {
            s.ground_truth(seq, &mut gt);
            let Some(i) = gt.iter().position(|g| g.class == ObjectClass::Ball) else { continue };
            frames += 1;
            let b = gt[i].bbox;
            // Something drawn after the ball (in front) covers half of it.
            if gt[i + 1..].iter().any(|g| {
                g.class != ObjectClass::Text && {
                    let x = (b.x + b.w).min(g.bbox.x + g.bbox.w) - b.x.max(g.bbox.x);
                    let y = (b.y + b.h).min(g.bbox.y + g.bbox.h) - b.y.max(g.bbox.y);
                    x > 0.0 && y > 0.0 && x * y >= 0.5 * b.w * b.h
                }
            }) {
                hidden += 1;
            }
        }
        assert!(hidden * 33 > frames, "the ball is hidden in {hidden} of {frames} frames");
    }

    #[test]
    fn board_words_are_real_labels() {
        let s = scene();
        let mut gt = Vec::new();
        s.ground_truth(0, &mut gt);
        let words: Vec<_> = gt.iter().filter_map(|g| g.text).collect();
        assert!(!words.is_empty());
        for w in words {
            assert!((2..=16).contains(&w.as_str().len()));
            assert!((12..=20).contains(&w.char_height_px), "{}", w.char_height_px);
        }
    }
}
