//! What an evaluation runs: scenes (seeds and settings), budgets, methods, tasks. Read from a
//! TOML file, so other seed sets can be evaluated without touching code.

use serde::{Deserialize, Serialize};

/// A method: an acquisition baseline or a policy on the foveated acquisition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Every frame at full resolution (the reference; ignores the budget).
    Full,
    /// No ROI; the whole field of view at `sqrt(budget)`.
    Spatial,
    /// A full-resolution frame every `round(1 / budget)` frames, nothing in between.
    Temporal,
    /// Foveated, ROI fixed at the centre.
    Fixed,
    /// Foveated, ROI on the largest tracked object.
    Largest,
    /// Foveated, ROI on the most confident tracked object.
    Confident,
    /// Foveated, round-robin saccades over unread text.
    Saccade,
    /// Foveated, following the conditioned target (its initial box).
    Follow,
    /// Foveated, ROI where the ground truth says the target is (upper bound of policies).
    Oracle,
    /// Foveated, the learned Set Transformer policy (`models/policy/`).
    Learned,
}

impl Method {
    /// Every method, in table order.
    pub const ALL: [Method; 10] = [
        Method::Full,
        Method::Oracle,
        Method::Spatial,
        Method::Temporal,
        Method::Fixed,
        Method::Largest,
        Method::Confident,
        Method::Saccade,
        Method::Follow,
        Method::Learned,
    ];

    /// Name as in the spec file.
    pub fn name(self) -> &'static str {
        match self {
            Method::Full => "full",
            Method::Spatial => "spatial",
            Method::Temporal => "temporal",
            Method::Fixed => "fixed",
            Method::Largest => "largest",
            Method::Confident => "confident",
            Method::Saccade => "saccade",
            Method::Follow => "follow",
            Method::Oracle => "oracle",
            Method::Learned => "learned",
        }
    }

    /// Whether the method reads an FFoV plus an ROI (and so needs the saliency pipeline).
    pub fn is_foveated(self) -> bool {
        !matches!(self, Method::Full | Method::Spatial | Method::Temporal)
    }
}

/// A task: what the acquired pixels are for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Task {
    /// Track the ball.
    Ball,
    /// Track the (first) referee.
    Referee,
    /// Track one player, chosen from the scene seed.
    Player,
    /// Read the text patches.
    Text,
}

impl Task {
    /// Name as in the spec file.
    pub fn name(self) -> &'static str {
        match self {
            Task::Ball => "ball",
            Task::Referee => "referee",
            Task::Player => "player",
            Task::Text => "text",
        }
    }

    /// Whether this is a tracking task.
    pub fn is_tracking(self) -> bool {
        self != Task::Text
    }
}

/// One scene to evaluate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct SceneSpec {
    /// Scene seed.
    pub seed: u64,
    /// Players.
    #[serde(default = "default_players")]
    pub players: u32,
    /// Referees.
    #[serde(default = "default_one")]
    pub referees: u32,
    /// Text patches visible at a time.
    #[serde(default = "default_texts")]
    pub text_patches: u32,
    /// First frame (scene time = frame / fps).
    #[serde(default)]
    pub start_frame: u64,
}

fn default_players() -> u32 {
    14
}
fn default_one() -> u32 {
    1
}
fn default_texts() -> u32 {
    6
}

/// A whole evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct EvalSpec {
    /// Sensor `[width, height]`.
    #[serde(default = "default_sensor")]
    pub sensor: [u32; 2],
    /// Frames per second (scene time per frame).
    #[serde(default = "default_fps")]
    pub fps: f64,
    /// Frames per scene.
    #[serde(default = "default_frames")]
    pub frames: u32,
    /// Pixel budgets (fractions of the sensor's pixels per frame).
    #[serde(default = "default_budgets")]
    pub budgets: Vec<f64>,
    /// Methods.
    #[serde(default = "default_methods")]
    pub methods: Vec<Method>,
    /// Tasks.
    #[serde(default = "default_tasks")]
    pub tasks: Vec<Task>,
    /// Smallest character height, in acquired pixels, at which a text patch counts as read.
    #[serde(default = "default_text_height")]
    pub text_min_height_px: f32,
    /// T_o, frames of history (the tracker keeps it; policies see it).
    #[serde(default = "default_history")]
    pub history: u32,
    /// T_p, frames per plan.
    #[serde(default = "default_horizon")]
    pub horizon: u32,
    /// T_a, frames between plans.
    #[serde(default = "default_replan")]
    pub replan_interval: u32,
    /// Frames from the frame a plan is computed from to the first frame it can command.
    #[serde(default = "default_delay")]
    pub control_delay: u32,
    /// Saliency detector confidence threshold.
    #[serde(default = "default_conf")]
    pub confidence: f32,
    /// The scenes.
    #[serde(rename = "scene")]
    pub scenes: Vec<SceneSpec>,
}

fn default_sensor() -> [u32; 2] {
    [1920, 1080]
}
fn default_fps() -> f64 {
    30.0
}
fn default_frames() -> u32 {
    150
}
fn default_budgets() -> Vec<f64> {
    vec![0.25, 0.125, 0.0625, 0.03125]
}
fn default_methods() -> Vec<Method> {
    Method::ALL.to_vec()
}
fn default_tasks() -> Vec<Task> {
    vec![Task::Ball, Task::Referee, Task::Player, Task::Text]
}
fn default_text_height() -> f32 {
    12.0
}
fn default_history() -> u32 {
    4
}
fn default_horizon() -> u32 {
    16
}
fn default_replan() -> u32 {
    8
}
fn default_delay() -> u32 {
    2
}
fn default_conf() -> f32 {
    0.25
}

/// A spec problem.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SpecError(pub String);

impl EvalSpec {
    /// Parses and checks a spec.
    ///
    /// # Errors
    /// [`SpecError`] naming the problem.
    pub fn parse(text: &str) -> Result<Self, SpecError> {
        let spec: EvalSpec = toml::from_str(text).map_err(|e| SpecError(e.to_string()))?;
        spec.check()?;
        Ok(spec)
    }

    fn check(&self) -> Result<(), SpecError> {
        let bad = |m: String| Err(SpecError(m));
        if self.scenes.is_empty() {
            return bad("no [[scene]]".into());
        }
        if self.frames < 2 {
            return bad("frames must be at least 2".into());
        }
        if let Some(b) = self.budgets.iter().find(|b| !(**b > 0.0 && **b <= 1.0)) {
            return bad(format!("budget {b} is not in (0, 1]"));
        }
        if self.replan_interval == 0 || self.replan_interval > self.horizon || self.horizon == 0 {
            return bad("need 1 <= replan-interval <= horizon".into());
        }
        if self.control_delay == 0 || self.control_delay > self.horizon {
            return bad("need 1 <= control-delay <= horizon".into());
        }
        if self.sensor[0] < 64 || self.sensor[1] < 64 {
            return bad("sensor too small".into());
        }
        Ok(())
    }
}

/// FFoV scale of the foveated acquisition at `budget`: half the budget goes to the FFoV, half
/// to the ROI (at 1/8 this is the paper's 0.25× FFoV plus an ROI of 1/16 of the field of view).
pub fn foveated_ffov_scale(budget: f64) -> f64 {
    (budget / 2.0).sqrt()
}

/// ROI area as a fraction of the field of view at `budget` (read at full resolution).
pub fn foveated_roi_fraction(budget: f64) -> f64 {
    budget / 2.0
}

/// Frames between full-resolution frames of the temporal baseline.
pub fn temporal_period(budget: f64) -> u64 {
    (1.0 / budget).round().max(1.0) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_defaults_and_refuses_nonsense() {
        let s = EvalSpec::parse("[[scene]]\nseed = 3\n").unwrap();
        assert_eq!(s.frames, 150);
        assert_eq!(s.methods.len(), 10);
        assert_eq!(s.scenes[0].players, 14);
        assert!(EvalSpec::parse("").is_err());
        assert!(EvalSpec::parse("budgets = [2.0]\n[[scene]]\nseed = 1\n").is_err());
        assert!(EvalSpec::parse("methods = [\"magic\"]\n[[scene]]\nseed = 1\n").is_err());
        assert!(EvalSpec::parse("[[scene]]\nseed = 1\ncolour = 2\n").is_err());
    }

    #[test]
    fn budget_split() {
        assert!((foveated_ffov_scale(0.125) - 0.25).abs() < 1e-12);
        assert!((foveated_roi_fraction(0.125) - 0.0625).abs() < 1e-12);
        assert_eq!(temporal_period(0.125), 8);
        assert_eq!(temporal_period(0.03125), 32);
    }
}
