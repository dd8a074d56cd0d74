//! `[policy]`: the receding-horizon settings and the policy that plans the ROI.

use std::path::{Path, PathBuf};

use super::raw::{Decode, Kind, RawPolicy};
use super::sensor::DriverConfig;
use super::{ConfigError, in_int_range, in_range, resolve_path};

/// The policies.
#[derive(Debug, Clone, PartialEq)]
pub enum PolicyKind {
    /// The ROI stays centred on a fixed point (normalised coordinates).
    Fixed {
        /// `(x, y)` in `[0, 1]`.
        centre: (f64, f64),
    },
    /// The ROI follows a closed path of waypoints (normalised), once per period.
    Scripted {
        /// Waypoints in `[0, 1]²`.
        path: Vec<(f64, f64)>,
        /// Seconds per loop.
        period_s: f64,
    },
    /// The largest tracked object.
    Largest,
    /// The most confident tracked object.
    Confident,
    /// Round-robin saccades over not-yet-captured objects of these classes.
    Saccade {
        /// Detector classes.
        classes: Vec<u32>,
        /// Frames per object.
        dwell: u32,
    },
    /// The object at this initial box (sensor pixels `[x, y, w, h]`).
    Follow {
        /// Initial box.
        initial: [f64; 4],
    },
    /// The ground truth (mock sensor only).
    Oracle {
        /// `ball`, `referee` or `player:<id>`.
        target: OracleTarget,
    },
    /// The learned Set Transformer policy over object tokens.
    Learned(LearnedSettings),
}

/// How the learned policy reads its plan out of the logits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LearnedDecode {
    /// The most likely object per frame.
    Argmax,
    /// A seeded sample of each frame's softmax.
    Sample {
        /// Seed.
        seed: u64,
    },
}

/// `kind = "learned"`.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedSettings {
    /// The Set Transformer (ONNX), resolved against the configuration's folder.
    pub model: PathBuf,
    /// The ROI encoder (ONNX).
    pub encoder: PathBuf,
    /// Decoding.
    pub decode: LearnedDecode,
    /// The conditioning target's initial box (sensor pixels `[x, y, w, h]`), from
    /// `policy.follow-box` or `--follow`; none: unconditioned (e.g. the text policy).
    pub condition: Option<[f64; 4]>,
}

impl PolicyKind {
    /// Whether the policy plans from tracks (and so needs the detector).
    pub fn needs_detector(&self) -> bool {
        matches!(
            self,
            Self::Largest
                | Self::Confident
                | Self::Saccade { .. }
                | Self::Follow { .. }
                | Self::Learned(_)
        )
    }

    /// The name `policy.kind` gives it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Fixed { .. } => "fixed",
            Self::Scripted { .. } => "scripted",
            Self::Largest => "largest",
            Self::Confident => "confident",
            Self::Saccade { .. } => "saccade",
            Self::Follow { .. } => "follow",
            Self::Oracle { .. } => "oracle",
            Self::Learned(_) => "learned",
        }
    }
}

/// What the oracle follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OracleTarget {
    /// The ball.
    Ball,
    /// The first referee.
    Referee,
    /// The scene object with this id (players are 1..).
    Object(u32),
}

/// Receding-horizon and policy settings.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyConfig {
    /// Policy.
    pub kind: PolicyKind,
    /// T_o: frames of history a plan is computed from.
    pub history: u32,
    /// T_p: frames each plan covers.
    pub horizon: u32,
    /// T_a: frames between replans.
    pub replan_interval: u32,
}

/// The validated `[policy]` section (whether it has the detector it needs is checked with
/// `[detector]`).
pub(super) fn policy(
    p: &RawPolicy,
    file: &str,
    base: &Path,
    driver: &DriverConfig,
) -> Result<PolicyConfig, ConfigError> {
    receding_horizon(p, file)?;
    let kind = kind(p, file, base)?;
    if matches!(kind, PolicyKind::Oracle { .. }) && !matches!(driver, DriverConfig::Mock { .. }) {
        return Err(ConfigError::key(
            file,
            "policy.kind",
            "the oracle needs the ground truth, which only the mock sensor has",
        ));
    }
    Ok(PolicyConfig {
        kind,
        history: p.history,
        horizon: p.horizon,
        replan_interval: p.replan_interval,
    })
}

/// T_o, T_p and T_a: plans must overlap and fit the plan message.
fn receding_horizon(p: &RawPolicy, file: &str) -> Result<(), ConfigError> {
    in_int_range(file, "policy.history", p.history, 1, 64, " frames")?;
    let max_h = fovea_shm::MAX_PLAN_ENTRIES as u64;
    in_int_range(file, "policy.horizon", p.horizon, 1, max_h, " frames")?;
    if p.replan_interval == 0 || p.replan_interval > p.horizon {
        return Err(ConfigError::key(
            file,
            "policy.replan-interval",
            format!(
                "must be 1..=horizon ({}) frames so plans overlap, got {}",
                p.horizon, p.replan_interval
            ),
        ));
    }
    Ok(())
}

fn kind(p: &RawPolicy, file: &str, base: &Path) -> Result<PolicyKind, ConfigError> {
    Ok(match p.kind {
        Kind::Fixed => PolicyKind::Fixed { centre: unit(file, "policy.centre", p.centre)? },
        Kind::Scripted => {
            if p.path.is_empty() {
                return Err(ConfigError::key(file, "policy.path", "needs at least one waypoint"));
            }
            in_range(file, "policy.path-period-s", p.path_period_s, 0.0, 86_400.0)?;
            let path =
                p.path.iter().map(|xy| unit(file, "policy.path", *xy)).collect::<Result<_, _>>()?;
            PolicyKind::Scripted { path, period_s: p.path_period_s }
        }
        Kind::Largest => PolicyKind::Largest,
        Kind::Confident => PolicyKind::Confident,
        Kind::Saccade => {
            if p.saccade_dwell == 0 {
                return Err(ConfigError::key(
                    file,
                    "policy.saccade-dwell",
                    "must be at least 1 frame",
                ));
            }
            PolicyKind::Saccade { classes: p.saccade_classes.clone(), dwell: p.saccade_dwell }
        }
        Kind::Follow => {
            let Some(b) = p.follow_box else {
                return Err(ConfigError::key(
                    file,
                    "policy.follow-box",
                    "required by kind = \"follow\": [x, y, width, height] in sensor pixels",
                ));
            };
            PolicyKind::Follow { initial: follow_box(file, b)? }
        }
        Kind::Oracle => PolicyKind::Oracle { target: oracle_target(&p.oracle_target, file)? },
        Kind::Learned => PolicyKind::Learned(learned(p, file, base)?),
    })
}

/// A point in normalised coordinates.
fn unit(file: &str, key: &str, xy: [f64; 2]) -> Result<(f64, f64), ConfigError> {
    if xy.iter().all(|v| (0.0..=1.0).contains(v)) {
        Ok((xy[0], xy[1]))
    } else {
        Err(ConfigError::key(file, key, format!("coordinates must be in [0, 1], got {xy:?}")))
    }
}

/// `policy.follow-box`: a real box.
fn follow_box(file: &str, b: [f64; 4]) -> Result<[f64; 4], ConfigError> {
    if b.iter().all(|v| v.is_finite()) && b[2] > 0.0 && b[3] > 0.0 {
        Ok(b)
    } else {
        Err(ConfigError::key(
            file,
            "policy.follow-box",
            format!("needs a positive width and height, got {b:?}"),
        ))
    }
}

fn oracle_target(t: &str, file: &str) -> Result<OracleTarget, ConfigError> {
    match t {
        "ball" => Ok(OracleTarget::Ball),
        "referee" => Ok(OracleTarget::Referee),
        t => t
            .strip_prefix("player:")
            .and_then(|n| n.parse::<u32>().ok())
            .map(OracleTarget::Object)
            .ok_or_else(|| {
                ConfigError::key(
                    file,
                    "policy.oracle-target",
                    format!("use ball, referee or player:<id>, got {t:?}"),
                )
            }),
    }
}

/// `kind = "learned"`: both networks must exist (whether they load and fit the detector is
/// checked by `fovea_daemon::check_models`, which loads them).
fn learned(p: &RawPolicy, file: &str, base: &Path) -> Result<LearnedSettings, ConfigError> {
    let Some(model) = p.learned_model.as_ref().map(|m| resolve_path(base, m)) else {
        return Err(ConfigError::key(
            file,
            "policy.learned-model",
            "required by kind = \"learned\": the policy ONNX file, e.g. ../models/policy/fovea-policy-tracking.onnx",
        ));
    };
    let encoder = resolve_path(base, &p.roi_encoder);
    for (key, path) in [("policy.learned-model", &model), ("policy.roi-encoder", &encoder)] {
        if !path.is_file() {
            return Err(ConfigError::key(
                file,
                key,
                format!("{} does not exist (train it with train/train.sh policy)", path.display()),
            ));
        }
    }
    let decode = match p.learned_decode {
        Decode::Argmax => LearnedDecode::Argmax,
        Decode::Sample => LearnedDecode::Sample { seed: p.learned_seed },
    };
    let condition = p.follow_box.map(|b| follow_box(file, b)).transpose()?;
    Ok(LearnedSettings { model, encoder, decode, condition })
}
