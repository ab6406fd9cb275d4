//! Timed articulatory target sequences (TOML).
//!
//! ```toml
//! hold_ms = 250            # optional: how long the last target is held (default 250)
//! [[target]]
//! time_ms = 0
//! phone = "a"              # a phone of the speaker's table (the five Japanese vowels, b d g)
//! [[target]]
//! time_ms = 250
//! tongue_dorsum_mm = [-50.0, 8.0]   # or coordinates per control point (mm, incisor frame)
//! ```
//! A target holds from its time until the next one; coordinates override the phone's for
//! the points they name. Times must increase strictly.

use serde::{Deserialize, Serialize};

use super::{ControlError, ControlPoint};
use crate::model::Speaker;

/// A phone's targets (cm, incisor frame); points left out are not driven.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PhoneTarget {
    /// Target of [`ControlPoint::TongueTip`], `[x, y]` cm.
    #[serde(default)]
    pub tongue_tip: Option<[f64; 2]>,
    /// Target of [`ControlPoint::TongueDorsum`], `[x, y]` cm.
    #[serde(default)]
    pub tongue_dorsum: Option<[f64; 2]>,
    /// Target of [`ControlPoint::Jaw`] (the lower incisor), `[x, y]` cm.
    #[serde(default)]
    pub jaw: Option<[f64; 2]>,
    /// Lip rounding: the activation of the lip muscle OO (0 = spread, 1 = fully rounded).
    #[serde(default)]
    pub lip_rounding: Option<f64>,
}

impl PhoneTarget {
    /// The target of control point `c` (cm), `None` if it is not driven.
    pub fn get(&self, c: ControlPoint) -> Option<[f64; 2]> {
        match c {
            ControlPoint::TongueTip => self.tongue_tip,
            ControlPoint::TongueDorsum => self.tongue_dorsum,
            ControlPoint::Jaw => self.jaw,
        }
    }
}

/// One timed target.
#[derive(Debug, Clone, Serialize)]
pub struct TimedTarget {
    /// When the target is switched on, s from the start of the sequence.
    pub time_s: f64,
    /// A name for reports: the phone from TOML (`point` for coordinates only); the
    /// inversion's sequences use `frame K`.
    pub label: String,
    /// The control-point targets and lip rounding in force from `time_s`.
    pub target: PhoneTarget,
    /// An explicit feed-forward (hold) activation per muscle of the model, for a target
    /// whose muscle pattern is already known (the inversion's static MAP at the target
    /// instant, whose equilibrium puts the points on the target). The controller then
    /// takes it as the hold, aims at the target itself and solves no hold. `None` (every
    /// sequence read from TOML): the hold is solved ([`super::hold_activation`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feedforward: Option<Vec<f64>>,
    /// A shape near the hold's equilibrium (node positions, cm) for its static solves to
    /// start from: the inversion's static shape at the target instant. It shortens the
    /// first solve (from the rest shape it is the longest of the hold's); the hold is the
    /// same to the solver's tolerance. `None`: start from rest.
    #[serde(skip)]
    pub warm_start: Option<std::sync::Arc<Vec<crate::model::V3>>>,
}

/// A validated target sequence.
#[derive(Debug, Clone, Serialize)]
pub struct TargetSequence {
    /// The targets, times strictly increasing.
    pub targets: Vec<TimedTarget>,
    /// How long the last target is held after its time, s.
    pub hold_s: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileFormat {
    #[serde(default)]
    hold_ms: Option<f64>,
    target: Vec<FileTarget>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileTarget {
    time_ms: f64,
    #[serde(default)]
    phone: Option<String>,
    #[serde(default, deserialize_with = "exactly_two")]
    tongue_tip_mm: Option<[f64; 2]>,
    #[serde(default, deserialize_with = "exactly_two")]
    tongue_dorsum_mm: Option<[f64; 2]>,
    #[serde(default, deserialize_with = "exactly_two")]
    jaw_mm: Option<[f64; 2]>,
    #[serde(default)]
    lip_rounding: Option<f64>,
}

/// A point `[x, y]`: exactly two numbers (serde's fixed-size array reads the first two of a
/// longer list and drops the rest silently).
fn exactly_two<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<[f64; 2]>, D::Error> {
    let v: Vec<f64> = Deserialize::deserialize(d)?;
    match v[..] {
        [x, y] => Ok(Some([x, y])),
        _ => Err(serde::de::Error::custom(format!(
            "a point is [x, y] (2 numbers, mm), got {} number(s)",
            v.len()
        ))),
    }
}

/// Most targets in one TOML sequence: each one's hold is solved (some 20 ms of work). 2000
/// are 33 targets a second over the longest sequence `articulate` runs (60 s), twice a
/// fast rate of phones; a sequence of a target every 2 ms over a minute took 13 minutes of
/// silent work before this limit.
pub const MAX_TARGETS: usize = 2000;

impl TargetSequence {
    /// Parse a TOML sequence, resolving phones through the speaker's table.
    pub fn from_toml(text: &str, speaker: &Speaker) -> Result<TargetSequence, ControlError> {
        let bad = |m: String| ControlError::Sequence(m);
        let num = crate::error::compact_number;
        let file: FileFormat =
            toml::from_str(text).map_err(|e| bad(crate::error::clipped_lines(&e.to_string())))?;
        if file.target.is_empty() {
            return Err(bad("no [[target]] entries".into()));
        }
        if file.target.len() > MAX_TARGETS {
            return Err(bad(format!(
                "{} targets: at most {MAX_TARGETS} in one sequence (each target's hold is \
                 solved, some 20 ms of work each; split a longer sequence)",
                file.target.len()
            )));
        }
        let hold_ms = file.hold_ms.unwrap_or(250.0);
        if !(hold_ms.is_finite() && (0.0..=60_000.0).contains(&hold_ms)) {
            return Err(bad(format!(
                "hold_ms {} must be in [0, 60000]",
                num(hold_ms)
            )));
        }
        let mut targets = Vec::new();
        let mut last = f64::NEG_INFINITY;
        for (k, t) in file.target.iter().enumerate() {
            if !(t.time_ms.is_finite() && t.time_ms >= 0.0 && t.time_ms <= 600_000.0) {
                return Err(bad(format!(
                    "target {}: time_ms {} must be in [0, 600000]",
                    k + 1,
                    num(t.time_ms)
                )));
            }
            if t.time_ms <= last {
                return Err(bad(format!(
                    "target {}: times must increase strictly ({} ms after {} ms)",
                    k + 1,
                    num(t.time_ms),
                    num(last)
                )));
            }
            last = t.time_ms;
            let mut target = match &t.phone {
                Some(p) => speaker.phones.get(p).cloned().ok_or_else(|| {
                    bad(format!(
                        "target {}: unknown phone '{}' (known: {})",
                        k + 1,
                        crate::error::quoted_input(p),
                        speaker
                            .phones
                            .keys()
                            .cloned()
                            .collect::<Vec<_>>()
                            .join(", ")
                    ))
                })?,
                None => PhoneTarget::default(),
            };
            let mm = |v: Option<[f64; 2]>| -> Result<Option<[f64; 2]>, ControlError> {
                match v {
                    Some([x, y])
                        if x.is_finite() && y.is_finite() && x.abs() < 300.0 && y.abs() < 300.0 =>
                    {
                        Ok(Some([x / 10.0, y / 10.0]))
                    }
                    Some(_) => Err(bad(format!(
                        "target {}: coordinates must be finite mm within 300 mm of the incisor",
                        k + 1
                    ))),
                    None => Ok(None),
                }
            };
            if let Some(p) = mm(t.tongue_tip_mm)? {
                target.tongue_tip = Some(p);
            }
            if let Some(p) = mm(t.tongue_dorsum_mm)? {
                target.tongue_dorsum = Some(p);
            }
            if let Some(p) = mm(t.jaw_mm)? {
                target.jaw = Some(p);
            }
            match t.lip_rounding {
                Some(r) if r.is_finite() && (0.0..=1.0).contains(&r) => {
                    target.lip_rounding = Some(r)
                }
                Some(r) => {
                    return Err(bad(format!(
                        "target {}: lip_rounding {} must be in [0, 1]",
                        k + 1,
                        num(r)
                    )))
                }
                None => {}
            }
            if target == PhoneTarget::default() {
                return Err(bad(format!(
                    "target {}: needs a phone or coordinates for a control point",
                    k + 1
                )));
            }
            targets.push(TimedTarget {
                time_s: t.time_ms / 1000.0,
                label: t.phone.clone().unwrap_or_else(|| "point".into()),
                target,
                feedforward: None,
                warm_start: None,
            });
        }
        Ok(TargetSequence {
            targets,
            hold_s: hold_ms / 1000.0,
        })
    }

    /// A sequence from (time, phone) pairs.
    pub fn from_phones(
        pairs: &[(f64, &str)],
        hold_s: f64,
        speaker: &Speaker,
    ) -> Result<TargetSequence, ControlError> {
        let mut text = format!("hold_ms = {}\n", hold_s * 1000.0);
        for (t, p) in pairs {
            text.push_str(&format!(
                "[[target]]\ntime_ms = {}\nphone = \"{}\"\n",
                t * 1000.0,
                p
            ));
        }
        TargetSequence::from_toml(&text, speaker)
    }

    /// End of the sequence: last target time plus the hold.
    pub fn end_s(&self) -> f64 {
        self.targets.last().map(|t| t.time_s).unwrap_or(0.0) + self.hold_s
    }

    /// The lip rounding in force at time t (the latest target at or before t that sets it;
    /// 0 before any).
    pub fn rounding_at(&self, t: f64) -> f64 {
        let mut r = 0.0;
        for tt in self.targets.iter().take_while(|tt| tt.time_s <= t + 1e-12) {
            if let Some(v) = tt.target.lip_rounding {
                r = v;
            }
        }
        r
    }

    /// The index of the target in force at time t (the latest at or before t; before the
    /// first, the first) when it carries an explicit feed-forward activation.
    pub fn feedforward_at(&self, t: f64) -> Option<usize> {
        let k = self.in_force_at(t);
        self.targets.get(k)?.feedforward.as_ref().map(|_| k)
    }

    /// The index of the target in force at time t (as [`Self::feedforward_at`]) when it
    /// carries a warm start for its hold.
    pub fn warm_start_at(&self, t: f64) -> Option<usize> {
        let k = self.in_force_at(t);
        self.targets.get(k)?.warm_start.as_ref().map(|_| k)
    }

    /// The index of the latest target at or before t (before the first, the first).
    fn in_force_at(&self, t: f64) -> usize {
        self.targets
            .iter()
            .take_while(|tt| tt.time_s <= t + 1e-12)
            .count()
            .max(1)
            - 1
    }

    /// The target of each control point at time t (the latest target at or before t that
    /// names the point; before the first target, the first one).
    pub fn targets_at(&self, t: f64, points: &[ControlPoint]) -> Vec<Option<[f64; 2]>> {
        points
            .iter()
            .map(|&c| {
                let mut current = self.targets.iter().find_map(|tt| tt.target.get(c));
                for tt in self.targets.iter().take_while(|tt| tt.time_s <= t + 1e-12) {
                    if let Some(p) = tt.target.get(c) {
                        current = Some(p);
                    }
                }
                current
            })
            .collect()
    }
}
