//! Target-based articulatory control (paper Sec. III): muscle workspaces, the stepwise
//! controller and timed target sequences.
//!
//! * A **control point** is an observed point of the model (tongue tip, tongue dorsum, jaw
//!   incisor), followed in the midsagittal plane (x, y in cm).
//! * Its **muscle workspace** is the set of muscle vectors v_i: the displacement of the point
//!   under a unit activation of muscle i alone, from the static equilibrium of the model (so it
//!   is computed once per speaker and model version, and cached).
//! * When the targets change, the **hold** activation is solved (see [`hold_activation`]): the bounded,
//!   antagonist-free activations that statically put the points on their targets, or on the
//!   nearest reachable points, which the controller then aims at (so an unreachable target
//!   ends at the nearest reachable point instead of winding the controller up).
//! * At every step the **articulatory vector** d = aim - predicted position is projected on
//!   the workspace, alpha_i = d . v_i / |v_i|^2. Only positive projections add activation
//!   (beta_i = u(alpha_i) alpha_i, the paper's solution with no co-contraction); a negative
//!   projection relaxes the muscle below its hold. The command is hold + gain x projection,
//!   so a far target is driven at full activation first and the drive falls back to the
//!   hold as the point arrives (overdrive, then settle). The feedback acts through the
//!   muscles of the hold (its synergy), each weighted by its share of the hold. Of an
//!   antagonist pair only the one with the larger drive acts. A muscle the hold saturates
//!   (activation 1) stays there: it cannot add activation, its feedback could only relax
//!   it, away from the target (anti-windup), and that one-sided feedback made unreachable
//!   targets oscillate.
//! * **Jaw recruitment.** Tongue height is jaw plus tongue: the jaw carries the tongue, and
//!   the companion work on this model controls dorsum height jointly with the jaw. So when a
//!   tongue point (dorsum or tip) has a target, the jaw has none (it is free) and the tongue's
//!   own muscles cannot hold the target (they leave more than
//!   [`HoldSettings::jaw_recruitment_cm`]), the jaw's openers and closers join the tongue
//!   point's synergy: the hold is solved again with them (by their coupling to the tongue
//!   point), the tongue's feedback acts through them too when the recruited hold reaches
//!   the target, and the jaw itself aims at its place in the hold through its own feedback
//!   (which damps the light jaw). The jaw works on a slower time scale than the tongue:
//!   the tongue's error reaches the jaw's muscles low-passed and at a reduced share
//!   ([`ControllerSettings::recruited_jaw_share`]), and the jaw's own feedback is reduced
//!   too ([`ControllerSettings::carried_jaw_share`]); at full, unfiltered gains the jaw and
//!   the tongue locked into a 12 Hz limit cycle at reachable forward-up targets. At a
//!   target still unreachable the jaw is held at its place by its own feedback alone: the
//!   tongue's error driving the fast jaw made it ring.
//!   A target the tongue reaches alone keeps the tongue's muscles only, and a jaw with its
//!   own target keeps its muscles for itself (the phones of the speaker's table all set the
//!   jaw).

mod hold;
mod sequence;
mod workspace;

pub use hold::{hold_activation, Hold, HoldSettings};
pub use sequence::{PhoneTarget, TargetSequence, TimedTarget, MAX_TARGETS};
pub use workspace::{ControlPoint, MuscleWorkspace};

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use crate::model::{Model, ModelError, Simulator, SimulatorSettings, V3};

/// Errors of the control layer.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// The target sequence is unusable: bad TOML, times, phones or values, a warm start or
    /// feed-forward pattern of the wrong size, or a run longer than [`MAX_RUN_STEPS`].
    #[error("invalid target sequence: {0}")]
    Sequence(String),
    /// The model, its simulator or a static solve failed.
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// Settings of the stepwise controller, with their defaults.
#[derive(Debug, Clone, Copy)]
pub struct ControllerSettings {
    /// Proportional gain: activation added per unit projection (dimensionless), on top of the
    /// hold, for the hold's strongest muscle (the others in proportion to their hold). A
    /// projection of 1 means "one unit activation of this muscle would move the point to the
    /// aim", so a gain above 1 overdrives a far target (the command saturates at 1) and the
    /// drive decays to the hold as the error closes. 4 is the largest gain at which the
    /// tested dorsum, tip and jaw targets settle without oscillating.
    pub proportional_gain: f64,
    /// Integral gain (1/s): the aim of each control point is shifted by the integral of its
    /// remaining error, which removes what the hold's static prediction misses (the dynamic
    /// network settles slightly off the static solution).
    pub integral_gain: f64,
    /// Anti-windup: the integral shift of an aim is at most this (cm), and it restarts from
    /// zero when the targets (and so the hold) change.
    pub max_integral_offset_cm: f64,
    /// Velocity feedback (s): the articulatory vector is taken from the point's position
    /// predicted this far ahead at its current velocity, which damps the approach (a
    /// proportional-derivative law) and keeps the light jaw from oscillating.
    pub anticipation_s: f64,
    /// Activation dynamics (s): the activation follows the controller's command through a
    /// first-order lag, as muscle activation follows neural excitation. Without it the
    /// command switches agonists and antagonists from step to step (chatter); 10 ms (the
    /// fast end of activation rise times) because a longer lag delays the damping of the
    /// light jaw enough to let it ring at ~10 Hz.
    pub activation_time_constant_s: f64,
    /// Time step of the simulation (s).
    pub step_s: f64,
    /// Recruited jaw, slow path: the tongue point's articulatory vector drives the recruited
    /// jaw's muscles low-passed (see `recruited_jaw_time_constant_s`) and scaled by this
    /// share of the drive of the tongue's own muscles. With the full, unfiltered drive (1)
    /// the light jaw and the tongue it carries lock into a ~12 Hz limit cycle at the
    /// reachable 1 cm targets forward-up and down-forward (10-35 and 315 deg: 1-5 mm of
    /// motion in the last 100 ms of 1.5 s); 0.2 low-passed at 0.2 s leaves them settled
    /// (under 0.1 mm) and still speeds the slow approach (1 cm at 315 deg: 3.0 mm left at
    /// 300 ms without it, 1.9 mm with it; 350 deg: 2.3 and 1.7 mm).
    pub recruited_jaw_share: f64,
    /// Time constant (s) of the low-pass filter on the tongue's articulatory vector that
    /// drives the recruited jaw: the jaw follows the tongue's slow error only, well below
    /// the frequency of the tongue-jaw loop (0.03 s still rings, 4.6 mm at 25 deg).
    pub recruited_jaw_time_constant_s: f64,
    /// Share of the free jaw's own feedback (towards its place in a recruited hold) relative
    /// to a targeted point's. The hold puts the jaw at its place; the feedback only trims
    /// and damps it. At full share (1) the jaw's velocity feedback saturates its muscles on
    /// the tongue's reaction forces and rings with the tongue (3-4 mm of motion at 15-25
    /// deg, the same limit cycle as the tongue's feedback driving the jaw); with none (0)
    /// the jaw's own slow ringing after a step goes undamped longer (1 cm at 25 deg: 1.3 mm
    /// left at 300 ms, 0.6 mm at 0.2).
    pub carried_jaw_share: f64,
    /// The hold (feed-forward) solver; `hold.refinements = 0` gives the linear workspace
    /// hold only, with no static solves.
    pub hold: HoldSettings,
}

impl Default for ControllerSettings {
    fn default() -> Self {
        ControllerSettings {
            proportional_gain: 4.0,
            integral_gain: 10.0,
            max_integral_offset_cm: 0.15,
            activation_time_constant_s: 0.01,
            anticipation_s: 0.04,
            step_s: 0.002,
            recruited_jaw_share: 0.2,
            recruited_jaw_time_constant_s: 0.2,
            carried_jaw_share: 0.2,
            hold: HoldSettings::default(),
        }
    }
}

/// The state of the stepwise controller.
#[derive(Debug, Clone)]
pub struct Controller {
    /// Gains, time constants and hold settings; read at every step.
    pub settings: ControllerSettings,
    /// Integral shift of each control point's aim (cm).
    integral: Vec<[f64; 2]>,
    /// Low-passed articulatory vector of each control point, which drives the recruited
    /// jaw (cm); restarts from the first vector when the hold changes.
    slow_error: Vec<Option<[f64; 2]>>,
    activation: Vec<f64>,
    previous_positions: Option<Vec<[f64; 2]>>,
    hold: Option<Hold>,
}

impl Controller {
    /// A controller for `n_muscles` muscles, all activations starting at 0, with no hold.
    pub fn new(n_muscles: usize, settings: ControllerSettings) -> Controller {
        Controller {
            settings,
            integral: Vec::new(),
            slow_error: Vec::new(),
            activation: vec![0.0; n_muscles],
            previous_positions: None,
            hold: None,
        }
    }

    /// Use `hold` as the feed-forward activation and its reached points as the aims, from
    /// now on (the integral restarts). Without a hold the controller is pure feedback on the
    /// targets themselves.
    pub fn set_hold(&mut self, hold: Option<Hold>) {
        self.hold = hold;
        self.integral.clear();
        self.slow_error.clear();
    }

    /// Activations for the next step, from the current control-point positions and targets.
    /// `targets[c]` is `None` for a control point without a target (it is left free).
    pub fn activations(
        &mut self,
        workspace: &MuscleWorkspace,
        positions: &[[f64; 2]],
        targets: &[Option<[f64; 2]>],
    ) -> Vec<f64> {
        let n = self.activation.len();
        let s = self.settings;
        let h = s.step_s;
        let lead = s.anticipation_s / h;
        let previous = self.previous_positions.replace(positions.to_vec());
        self.integral.resize(targets.len(), [0.0; 2]);
        self.slow_error.resize(targets.len(), None);
        let jaw_muscles = ControlPoint::Jaw.muscles();
        let is_jaw_muscle = |i: usize| {
            workspace
                .muscles
                .get(i)
                .is_some_and(|m| jaw_muscles.contains(&m.as_str()))
        };
        let mut projection = vec![0.0; n];
        let mut driven = vec![false; n];
        for (c, target) in targets.iter().enumerate() {
            // A targeted point aims at its hold's reached point (the target when reachable);
            // the free jaw aims at its place in the hold when its muscles joined a tongue
            // point's synergy (the hold then lists it as reached); other free points are left
            // alone.
            let Some(p) = positions.get(c) else {
                continue;
            };
            let hold = self.hold.as_ref();
            // The tongue's feedback acts through the recruited jaw's muscles only when the
            // recruited hold reaches the target. At an unreachable target the point sits on
            // the boundary of its reachable set, and a tongue error driving the light, fast
            // jaw (the tongue lags it) makes the jaw ring (DIG or TEp saturated, 4 mm of
            // motion 1 s after a 1 cm back target); there the jaw is held at its place in
            // the hold by its own feedback alone. (The jaw's own point never drives through
            // the tongue's path.)
            let via_jaw = hold
                .is_some_and(|hd| hd.jaw_recruited && hd.residual_cm <= s.hold.jaw_recruitment_cm)
                && workspace.points.get(c) != Some(&ControlPoint::Jaw);
            let vectors = workspace.synergy(c, via_jaw);
            let Some(aim) = hold
                .and_then(|hd| hd.reached.get(c).copied().flatten())
                .or(*target)
            else {
                continue;
            };
            let (vx, vy) = match previous.as_ref().and_then(|q| q.get(c)) {
                Some(q) => (p[0] - q[0], p[1] - q[1]),
                None => (0.0, 0.0),
            };
            let offset = &mut self.integral[c];
            for k in 0..2 {
                offset[k] += h * s.integral_gain * (aim[k] - p[k]);
            }
            let size = offset[0].hypot(offset[1]);
            if size > s.max_integral_offset_cm && size > 0.0 {
                let f = s.max_integral_offset_cm / size;
                offset[0] *= f;
                offset[1] *= f;
            }
            let d = [
                aim[0] + offset[0] - p[0] - lead * vx,
                aim[1] + offset[1] - p[1] - lead * vy,
            ];
            // The free jaw aimed at its place in a recruited hold (it has no target of its
            // own).
            let carried = target.is_none();
            let slow = {
                let a = (h / s.recruited_jaw_time_constant_s.max(h)).min(1.0);
                let e = self.slow_error[c].get_or_insert(d);
                e[0] += a * (d[0] - e[0]);
                e[1] += a * (d[1] - e[1]);
                *e
            };
            // The feedback acts through the hold's synergy: each muscle's projection is
            // weighted by its share of the hold (its hold over the hold's strongest muscle;
            // 0 for muscles the hold leaves off), so a minor muscle whose fast response
            // differs from its static vector (SG swings the light jaw) does not take over the
            // approach. (Normalising per control point instead makes the weakly held tip
            // muscles chatter in vowel sequences.) Without a hold every weight is 1.
            let top = hold.map_or(0.0, |hd| hd.activations.iter().copied().fold(0.0, f64::max));
            let weight = |i: usize| match hold {
                None => 1.0,
                Some(hd) => match hd.activations.get(i) {
                    Some(&a) if top > 0.0 && a > 0.0 => a / top,
                    _ => 0.0,
                },
            };
            for (i, v) in vectors.iter().enumerate().take(n) {
                let norm2 = v[0] * v[0] + v[1] * v[1];
                let w = weight(i);
                if norm2 <= 0.0 || w <= 0.0 {
                    continue;
                }
                driven[i] = true;
                // Anti-windup: a muscle the hold saturates cannot add activation, so its
                // feedback could only relax it, away from the target it pulls towards; it
                // stays at its bound and the feedback acts through the unsaturated muscles.
                // (That one-sided feedback kept SG and HG swinging at a 1 cm back target.)
                if hold.is_some_and(|hd| hd.activations.get(i).is_some_and(|&a| a >= 1.0)) {
                    continue;
                }
                // Two time scales: the tongue's own muscles follow its articulatory vector; the
                // recruited jaw's muscles follow it low-passed and at a share, and the free
                // jaw's own feedback acts at a share (see the settings).
                let (e, share) = if via_jaw && is_jaw_muscle(i) {
                    (slow, s.recruited_jaw_share)
                } else if carried {
                    (d, s.carried_jaw_share)
                } else {
                    (d, 1.0)
                };
                projection[i] += share * w * (e[0] * v[0] + e[1] * v[1]) / norm2;
            }
        }
        // Hold plus proportional drive; a negative projection only relaxes the muscle. A
        // muscle outside every point's synergy keeps its hold (0 in a solved hold, which
        // only uses synergy muscles; the given value in an explicit feed-forward one).
        let mut drive: Vec<f64> = (0..n)
            .map(|i| {
                let hold = self
                    .hold
                    .as_ref()
                    .and_then(|hd| hd.activations.get(i).copied())
                    .unwrap_or(0.0);
                if !driven[i] {
                    return hold;
                }
                hold + s.proportional_gain * projection[i]
            })
            .collect();
        // No co-contraction (the paper's assumption): of an agonist-antagonist pair, only the
        // one with the larger drive acts; the other relaxes.
        for &[a, b] in &workspace.antagonists {
            if a < n && b < n && drive[a] > 0.0 && drive[b] > 0.0 {
                let weaker = if drive[a] >= drive[b] { b } else { a };
                drive[weaker] = 0.0;
            }
        }
        let lag = (h / s.activation_time_constant_s.max(h)).min(1.0);
        let mut out = vec![0.0; n];
        for i in 0..n {
            let command = if drive[i].is_finite() {
                drive[i].clamp(0.0, 1.0)
            } else {
                0.0
            };
            self.activation[i] += lag * (command - self.activation[i]);
            out[i] = self.activation[i].clamp(0.0, 1.0);
        }
        out
    }
}

/// One frame of an articulation run.
#[derive(Debug, Clone)]
pub struct ArticulationFrame {
    /// Time of the frame from the start of the run, s.
    pub time_s: f64,
    /// Positions of every model node (cm, incisor frame), in the model's node order.
    pub positions: Vec<V3>,
    /// Activation of each muscle in [0, 1] (model muscle order) over the step that ended at
    /// `time_s`; all 0 in the frame at time 0.
    pub activations: Vec<f64>,
    /// Current target of each control point (cm), if any.
    pub targets: Vec<Option<[f64; 2]>>,
}

/// Run the model driven by the controller through a target sequence. Frames are kept every
/// `frame_every` steps (and the last one).
pub fn articulate(
    model: &Model,
    workspace: &MuscleWorkspace,
    sequence: &TargetSequence,
    settings: ControllerSettings,
    frame_every: usize,
) -> Result<Vec<ArticulationFrame>, ControlError> {
    let every = frame_every.max(1);
    run_controlled(model, workspace, sequence, settings, &|k, steps| {
        k % every == 0 || k == steps
    })
}

/// [`articulate`] keeping only the frames needed to interpolate the run at the times
/// `queries` (s): for each, the last step at or before it and the next one, plus the first and
/// the last frame. The run itself is the same, bitwise.
pub fn articulate_at(
    model: &Model,
    workspace: &MuscleWorkspace,
    sequence: &TargetSequence,
    settings: ControllerSettings,
    queries: &[f64],
) -> Result<Vec<ArticulationFrame>, ControlError> {
    let steps = run_steps(sequence, settings.step_s)?;
    let times: Vec<f64> = (0..=steps).map(|k| k as f64 * settings.step_s).collect();
    let mut keep = vec![false; steps + 1];
    keep[steps] = true;
    for &t in queries {
        let k = times.partition_point(|&s| s <= t);
        keep[k.saturating_sub(1)] = true;
        keep[k.min(steps)] = true;
    }
    run_controlled(model, workspace, sequence, settings, &|k, _| keep[k])
}

/// Most time steps of one controlled run: 20 000 s at the default 2 ms step, far beyond any
/// recording; a longer run is a mistake (a hold of 1e300 s, a step of 1 ns), refused before
/// anything is allocated for it.
pub const MAX_RUN_STEPS: usize = 10_000_000;

/// Time steps of the run through `sequence` (to its end, [`TargetSequence::end_s`]), checked:
/// the step as the simulator accepts it, a finite end, at most [`MAX_RUN_STEPS`].
fn run_steps(sequence: &TargetSequence, step_s: f64) -> Result<usize, ControlError> {
    SimulatorSettings {
        step_s,
        ..Default::default()
    }
    .validate()?;
    let end = sequence.end_s();
    let steps = end / step_s;
    if !(end.is_finite() && end >= 0.0 && steps <= MAX_RUN_STEPS as f64) {
        return Err(ControlError::Sequence(format!(
            "the run would end at {} s, more than {MAX_RUN_STEPS} steps of {} ms (check the \
             target times and hold_s)",
            crate::error::compact_number(end),
            crate::error::compact_number(1e3 * step_s)
        )));
    }
    Ok(steps.round() as usize)
}

/// The controlled run of [`articulate`]; `keep(k, steps)` says whether step k's frame is kept
/// (the frame at time 0 always is).
///
/// The holds (static solves, most of the cost) are solved while the simulation runs: every
/// distinct target set (with its lip rounding) is queued in order of first use on the rayon
/// pool, and the simulation takes a hold when its target is switched on, solving it itself if
/// no worker has started it. Each hold is a pure function of its target set, so the run does
/// not depend on the thread count or on who solved what.
fn run_controlled(
    model: &Model,
    workspace: &MuscleWorkspace,
    sequence: &TargetSequence,
    settings: ControllerSettings,
    keep: &(dyn Fn(usize, usize) -> bool + Sync),
) -> Result<Vec<ArticulationFrame>, ControlError> {
    let sim_settings = SimulatorSettings {
        step_s: settings.step_s,
        ..Default::default()
    };
    let mut sim = Simulator::new(model, sim_settings)?;
    let mut controller = Controller::new(model.muscle_names().len(), settings);
    let steps = run_steps(sequence, settings.step_s)?;
    let points = |x: &[V3]| -> Vec<[f64; 2]> {
        workspace
            .points
            .iter()
            .map(|p| p.position(model, x))
            .collect()
    };
    let mut activations = vec![0.0; model.muscle_names().len()];
    let lip_muscle = model.body.muscles.iter().position(|m| m.group == "lips");
    let mut rounding = 0.0;
    let step_time = |k: usize| k as f64 * settings.step_s;
    let n_muscles = model.muscle_names().len();
    let n_nodes = model.body.rest.len();
    for (i, tt) in sequence.targets.iter().enumerate() {
        if let Some(w) = &tt.warm_start {
            if w.len() != n_nodes || w.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
                return Err(ControlError::Sequence(format!(
                    "target {}: the warm-start shape needs {n_nodes} finite node positions",
                    i + 1
                )));
            }
        }
        if let Some(ff) = &tt.feedforward {
            if ff.len() != n_muscles || ff.iter().any(|a| !(0.0..=1.0).contains(a)) {
                return Err(ControlError::Sequence(format!(
                    "target {}: the feed-forward activation needs {n_muscles} values in [0, 1]",
                    i + 1
                )));
            }
        }
    }
    // A hold per distinct (targets, rounding, explicit feed-forward target, target with a
    // warm start).
    type HoldKey = (Vec<Option<[f64; 2]>>, f64, Option<usize>, Option<usize>);
    let key_at = |t: f64| -> HoldKey {
        (
            sequence.targets_at(t, &workspace.points),
            sequence.rounding_at(t),
            sequence.feedforward_at(t),
            sequence.warm_start_at(t),
        )
    };
    let mut keys: Vec<HoldKey> = Vec::new();
    for k in 1..=steps {
        let t = step_time(k);
        let key = key_at(t);
        if keys.last() != Some(&key) && !keys.contains(&key) {
            keys.push(key);
        }
    }
    // Each hold is solved once, by whoever claims it first.
    type Slot = Mutex<Option<Result<Hold, ModelError>>>;
    let slots: Vec<Slot> = keys.iter().map(|_| Mutex::new(None)).collect();
    let claimed: Vec<AtomicBool> = keys.iter().map(|_| AtomicBool::new(false)).collect();
    let solve = |i: usize| {
        if !claimed[i].swap(true, Ordering::AcqRel) {
            let (targets, r, explicit, warm) = &keys[i];
            let hold = match explicit.and_then(|j| sequence.targets[j].feedforward.as_ref()) {
                // The given pattern is the hold; the targets are its reached points.
                Some(ff) => Ok(Hold {
                    activations: ff.clone(),
                    reached: targets.clone(),
                    residual_cm: 0.0,
                    static_solves: 0,
                    shape: None,
                    allowed: ff.iter().map(|&a| a > 0.0).collect(),
                    jaw_recruited: false,
                }),
                None => {
                    let mut base = model.rest_map();
                    if let Some(oo) = lip_muscle {
                        base[oo] = r.clamp(0.0, 1.0);
                    }
                    let warm = warm.and_then(|j| sequence.targets[j].warm_start.as_deref());
                    hold_activation(
                        model,
                        workspace,
                        targets,
                        &base,
                        warm.map(|w| w.as_slice()),
                        &settings.hold,
                    )
                }
            };
            *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(hold);
        }
    };
    let hold_of = |i: usize| -> Result<Hold, ControlError> {
        solve(i);
        loop {
            {
                let mut slot = slots[i].lock().unwrap_or_else(|e| e.into_inner());
                match slot.as_ref() {
                    Some(Ok(h)) => return Ok(h.clone()),
                    Some(Err(_)) => {
                        if let Some(Err(e)) = slot.take() {
                            return Err(e.into());
                        }
                    }
                    None => {}
                }
            }
            // Another worker is solving it: help with the queue meanwhile.
            if rayon::yield_now() != Some(rayon::Yield::Executed) {
                std::thread::yield_now();
            }
        }
    };
    rayon::scope_fifo(|scope| {
        for i in 0..keys.len() {
            let solve = &solve;
            scope.spawn_fifo(move |_| solve(i));
        }
        let mut current: Option<usize> = None;
        let mut frames = vec![ArticulationFrame {
            time_s: 0.0,
            positions: sim.positions().to_vec(),
            activations: activations.clone(),
            targets: sequence.targets_at(0.0, &workspace.points),
        }];
        for k in 1..=steps {
            let t = step_time(k);
            let key = key_at(t);
            let index = keys.iter().position(|k| *k == key);
            if index != current {
                let hold = match index {
                    Some(i) => Some(hold_of(i)?),
                    None => None,
                };
                controller.set_hold(hold);
                current = index;
            }
            let targets = key.0;
            activations = controller.activations(workspace, &points(sim.positions()), &targets);
            // The lips are not a control point: their rounding is commanded directly, through
            // the same activation lag as the other muscles.
            if let Some(oo) = lip_muscle {
                let lag = (settings.step_s
                    / settings.activation_time_constant_s.max(settings.step_s))
                .min(1.0);
                rounding += lag * (sequence.rounding_at(t) - rounding);
                activations[oo] = rounding.clamp(0.0, 1.0);
            }
            sim.step(&activations)?;
            if keep(k, steps) {
                frames.push(ArticulationFrame {
                    time_s: t,
                    positions: sim.positions().to_vec(),
                    activations: activations.clone(),
                    targets,
                });
            }
        }
        Ok(frames)
    })
}
