//! `vtinv articulate`: drive the model through a timed target sequence.

use std::path::PathBuf;

use serde::Serialize;
use vtinv::control::{articulate, ControllerSettings, MuscleWorkspace, TargetSequence};
use vtinv::model::params::TOOTH_STOP_STIFFNESS;
use vtinv::model::tract::{TractGrid, TractSettings};
use vtinv::model::{render, Model};
use vtinv::svg::{Panel, Svg};
use vtinv::Error;

#[derive(clap::Args)]
pub struct ArticulateArgs {
    /// Target sequence (TOML): [[target]] entries with time_ms and a phone or coordinates.
    pub sequence: PathBuf,
    /// Output run file (JSON): frames with node positions, named points, activations, targets.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Picture of the control-point trajectories and activation traces (SVG).
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Speaker anatomy file (JSON); default: the embedded adult male.
    #[arg(long)]
    pub speaker: Option<PathBuf>,
    /// Interval between written frames (ms).
    #[arg(long, default_value_t = 10.0)]
    pub frame_ms: f64,
    /// Stop the lower incisors under the upper teeth (as `simulate --tooth-stop`); default:
    /// the paper's model, whose jaw can close through the teeth.
    #[arg(long)]
    pub tooth_stop: bool,
}

#[derive(Serialize)]
struct Frame {
    time_s: f64,
    nodes: Vec<[f64; 3]>,
    points: std::collections::BTreeMap<String, [f64; 2]>,
    activations: std::collections::BTreeMap<String, f64>,
    targets: std::collections::BTreeMap<String, [f64; 2]>,
}

#[derive(Serialize)]
struct Run<'a> {
    version: &'a str,
    speaker: &'a str,
    units: &'a str,
    sequence: &'a TargetSequence,
    frames: Vec<Frame>,
    /// Whether the lower incisors were stopped under the upper teeth (`--tooth-stop`).
    tooth_stop: bool,
}

/// Longest sequence simulated (s), the limit of `simulate --duration`: a few seconds of
/// computing, but about 90 MB of JSON at 10 ms frames (15 KB a frame). The sequence format
/// allows 660 s (targets up to 600 s, a hold up to 60 s), which took 37 s and wrote 955 MB.
const MAX_DURATION_S: f64 = 60.0;

pub fn run(args: ArticulateArgs) -> Result<(), Error> {
    if !(args.frame_ms.is_finite() && args.frame_ms > 0.0) {
        return Err(Error::InvalidArgument(format!(
            "--frame-ms {} must be positive",
            args.frame_ms
        )));
    }
    super::check_files(
        &[
            ("SEQUENCE", Some(&args.sequence)),
            ("--speaker", args.speaker.as_deref()),
        ],
        &[
            ("--out", args.out.as_deref()),
            ("--svg", args.svg.as_deref()),
        ],
    )?;
    let speaker = super::load_speaker(args.speaker.as_ref())?;
    let text = vtinv::io::read_text(&args.sequence)?;
    let sequence = TargetSequence::from_toml(&text, &speaker)?;
    if sequence.end_s() > MAX_DURATION_S {
        return Err(Error::InvalidArgument(format!(
            "{}: the sequence lasts {} s (its last target plus the hold); `articulate` \
             simulates at most {MAX_DURATION_S} s, as `simulate` does: split it into shorter \
             sequences",
            args.sequence.display(),
            vtinv::error::compact_number(sequence.end_s())
        )));
    }
    let model = Model::new(&speaker)?;
    // The controller's model of each muscle's reach is the one without the stop (as in the
    // inversion's re-simulation): a jaw closer's probe would end on the stop.
    let workspace = MuscleWorkspace::for_model(&model)?;
    let model = if args.tooth_stop {
        let grid = TractGrid::new(&model, &TractSettings::for_speaker(&speaker))?;
        model.with_tooth_stop(Some(grid.tooth_stop(TOOTH_STOP_STIFFNESS)))
    } else {
        model
    };
    let settings = ControllerSettings::default();
    let every = ((args.frame_ms / 1000.0 / settings.step_s).round() as usize).max(1);
    let frames = articulate(&model, &workspace, &sequence, settings, every)?;
    let names = model.muscle_names();
    let mut outputs = super::Outputs::default();
    if let Some(path) = &args.svg {
        outputs.stage_bytes(
            path,
            picture(&model, &workspace, &frames, &names).as_bytes(),
        )?;
    }
    if let Some(path) = &args.out {
        let out: Vec<Frame> = frames
            .iter()
            .map(|f| Frame {
                time_s: f.time_s,
                nodes: f.positions.iter().map(|p| [p.x, p.y, p.z]).collect(),
                points: model.named_points(&f.positions),
                activations: names
                    .iter()
                    .cloned()
                    .zip(f.activations.iter().cloned())
                    .collect(),
                targets: workspace
                    .points
                    .iter()
                    .zip(&f.targets)
                    .filter_map(|(c, t)| t.map(|t| (c.name().to_string(), t)))
                    .collect(),
            })
            .collect();
        let run = Run {
            version: vtinv::VERSION,
            speaker: &model.speaker_name,
            units: "cm, s (incisor frame: x anterior, y up, z left)",
            sequence: &sequence,
            frames: out,
            tooth_stop: args.tooth_stop,
        };
        outputs.stage_json(path, &run)?;
    }
    let mut text = String::new();
    outln!(
        text,
        "articulated {} targets over {:.3} s ({} frames)",
        sequence.targets.len(),
        sequence.end_s(),
        frames.len()
    );
    if let Some(last) = frames.last() {
        for (c, t) in workspace.points.iter().zip(&last.targets) {
            if let Some(t) = t {
                let p = c.position(&model, &last.positions);
                outln!(
                    text,
                    "  {:<14} ends {:.2} mm from its last target",
                    c.name(),
                    10.0 * ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2)).sqrt()
                );
            }
        }
    }
    super::print_stdout(&text)?;
    outputs.commit()
}

fn picture(
    model: &Model,
    workspace: &MuscleWorkspace,
    frames: &[vtinv::control::ArticulationFrame],
    names: &[String],
) -> String {
    let mut svg = Svg::new(1100.0, 620.0);
    let shape = Panel::equal_aspect(60.0, 40.0, 520.0, 540.0, (-11.0, 2.0), (-11.0, 3.0));
    svg.axes(
        &shape,
        "x (cm)",
        "y (cm)",
        "control points over the midsagittal outline",
    );
    if let (Some(first), Some(last)) = (frames.first(), frames.last()) {
        render::draw_midsagittal(&mut svg, &shape, model, &first.positions, "#9ecae1", true);
        render::draw_midsagittal(&mut svg, &shape, model, &last.positions, "#fcae91", false);
    }
    let colours = [
        "#d62728", "#2ca02c", "#1f77b4", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#7f7f7f",
    ];
    for (c, point) in workspace.points.iter().enumerate() {
        let path: Vec<(f64, f64)> = frames
            .iter()
            .map(|f| {
                let p = point.position(model, &f.positions);
                (p[0], p[1])
            })
            .collect();
        svg.polyline(&shape, &path, colours[c % colours.len()], 1.5);
        for f in frames {
            if let Some(t) = f.targets[c] {
                svg.circle(&shape, t[0], t[1], 3.0, colours[c % colours.len()]);
            }
        }
        svg.legend(
            420.0,
            60.0 + 16.0 * c as f64,
            colours[c % colours.len()],
            point.name(),
        );
    }
    let end = frames.last().map(|f| f.time_s).unwrap_or(1.0).max(1e-3);
    let traces = Panel {
        left: 660.0,
        top: 40.0,
        width: 400.0,
        height: 540.0,
        x_min: 0.0,
        x_max: end,
        y_min: 0.0,
        y_max: 1.0,
    };
    svg.axes(&traces, "time (s)", "activation", "muscle activations");
    let mut k = 0;
    for (i, name) in names.iter().enumerate() {
        if frames.iter().all(|f| f.activations[i] < 0.01) {
            continue;
        }
        let line: Vec<(f64, f64)> = frames
            .iter()
            .map(|f| (f.time_s, f.activations[i]))
            .collect();
        svg.polyline(&traces, &line, colours[k % colours.len()], 1.2);
        svg.legend(
            980.0,
            60.0 + 16.0 * k as f64,
            colours[k % colours.len()],
            name,
        );
        k += 1;
    }
    svg.finish()
}
