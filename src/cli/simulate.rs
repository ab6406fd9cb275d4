//! `vtinv simulate`: run the model under constant muscle activations and write the frames.

use std::path::PathBuf;

use serde::Serialize;
use vtinv::acoustics::{
    area_function_of, area_function_panel, draw_area_function, draw_transfer_function, encode_wav,
    normalize_peak, spectrum, synthesize, transfer_function_panel, AreaFunction, FormantSettings,
    FormantSolver, SynthesisSettings, TransferSettings,
};
use vtinv::model::params::TOOTH_STOP_STIFFNESS;
use vtinv::model::tract::{TractGrid, TractSettings};
use vtinv::model::{render, Model, Simulator, SimulatorSettings};
use vtinv::svg::{Panel, Svg};
use vtinv::Error;

#[derive(clap::Args)]
pub struct SimulateArgs {
    /// Activations as NAME=VALUE pairs separated by commas (e.g. GGp=0.8,HG=0.1); muscles not
    /// named stay at 0.
    #[arg(long, default_value = "")]
    pub activation: String,
    /// Simulated duration (s), at most 60.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    pub duration: f64,
    /// Integration time step (ms): 0.1-20, and at most 100000 steps in all.
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    pub step_ms: f64,
    /// Interval between written frames (ms).
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub frame_ms: f64,
    /// Speaker anatomy file (JSON); default: the embedded adult male.
    #[arg(long)]
    pub speaker: Option<PathBuf>,
    /// Output run file (JSON).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Picture of the first and last midsagittal shapes with the last frame's area function
    /// and transfer function (SVG).
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Synthesised speech of the movement (16-bit WAV).
    #[arg(long)]
    pub wav: Option<PathBuf>,
    /// Area function of every written frame (CSV: time_s,section,length_cm,area_cm2; glottis
    /// first; the main tract only, without the piriform fossae side branches).
    #[arg(long)]
    pub area: Option<PathBuf>,
    /// Sample rate of --wav (Hz).
    #[arg(long, default_value_t = 16000)]
    pub sample_rate: u32,
    /// Fundamental frequency of the synthesis (Hz).
    #[arg(long, default_value_t = 120.0, allow_negative_numbers = true)]
    pub f0: f64,
    /// Stop the lower incisors under the upper teeth (a mechanical tooth stop at the tract's
    /// occlusion limit, as the inversion's re-simulation has); default: the paper's model,
    /// whose jaw closes through the teeth (README, "Known defect").
    #[arg(long)]
    pub tooth_stop: bool,
}

#[derive(Serialize)]
struct Frame {
    time_s: f64,
    nodes: Vec<[f64; 3]>,
    points: std::collections::BTreeMap<String, [f64; 2]>,
    volume_errors: Vec<f64>,
    max_volume_error: f64,
    /// F1..F5 of the frame's area function (Hz); empty through a closure.
    formants_hz: Vec<f64>,
    tract_length_cm: f64,
}

#[derive(Serialize)]
struct Run<'a> {
    version: &'a str,
    speaker: &'a str,
    units: &'a str,
    step_s: f64,
    muscles: Vec<String>,
    activations: Vec<f64>,
    frames: Vec<Frame>,
    /// Whether the lower incisors were stopped under the upper teeth (`--tooth-stop`).
    tooth_stop: bool,
}

/// Bounds of `--step-ms` (ms): below 0.1 ms the step buys no accuracy, only time; the
/// simulator itself allows at most 20 ms.
const MIN_STEP_MS: f64 = 0.1;
const MAX_STEP_MS: f64 = 20.0;
/// Most integration steps of one run (60 s at the default 2 ms is 30000), so that no
/// combination of options runs for hours.
const MAX_STEPS: usize = 100_000;

pub fn parse_activations(text: &str) -> Result<Vec<(String, f64)>, Error> {
    let mut out = Vec::new();
    for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (name, value) = item.split_once('=').ok_or_else(|| {
            Error::InvalidArgument(format!("activation '{item}' is not NAME=VALUE"))
        })?;
        let v: f64 = value.trim().parse().map_err(|_| {
            Error::InvalidArgument(format!(
                "activation value '{value}' of {name} is not a number"
            ))
        })?;
        out.push((name.trim().to_string(), v));
    }
    Ok(out)
}

pub fn run(args: SimulateArgs) -> Result<(), Error> {
    if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= 60.0) {
        return Err(Error::InvalidArgument(format!(
            "--duration {} must be in (0, 60] s",
            vtinv::error::compact_number(args.duration)
        )));
    }
    if !(args.frame_ms.is_finite() && args.frame_ms > 0.0) {
        return Err(Error::InvalidArgument(format!(
            "--frame-ms {} must be positive",
            vtinv::error::compact_number(args.frame_ms)
        )));
    }
    if !(args.step_ms.is_finite() && (MIN_STEP_MS..=MAX_STEP_MS).contains(&args.step_ms)) {
        return Err(Error::InvalidArgument(format!(
            "--step-ms {}: the integration time step must be in [{MIN_STEP_MS}, {MAX_STEP_MS}] ms",
            vtinv::error::compact_number(args.step_ms)
        )));
    }
    if args.duration < args.step_ms / 1000.0 {
        return Err(Error::InvalidArgument(format!(
            "--duration {} s is shorter than one step of --step-ms {} ms",
            vtinv::error::compact_number(args.duration),
            vtinv::error::compact_number(args.step_ms)
        )));
    }
    let steps = (args.duration / (args.step_ms / 1000.0)).round().max(1.0);
    if steps > MAX_STEPS as f64 {
        return Err(Error::InvalidArgument(format!(
            "--duration {} s in steps of {} ms is {} steps, more than {MAX_STEPS}: use a longer \
             --step-ms or a shorter --duration",
            args.duration,
            args.step_ms,
            vtinv::error::compact_number(steps)
        )));
    }
    if !(args.f0.is_finite() && (30.0..=1000.0).contains(&args.f0)) {
        return Err(Error::InvalidArgument(format!(
            "--f0 {} must be in [30, 1000] Hz",
            vtinv::error::compact_number(args.f0)
        )));
    }
    if !(8000..=192_000).contains(&args.sample_rate) {
        return Err(Error::InvalidArgument(format!(
            "--sample-rate {} must be in [8000, 192000] Hz",
            args.sample_rate
        )));
    }
    super::check_files(
        &[("--speaker", args.speaker.as_deref())],
        &[
            ("--out", args.out.as_deref()),
            ("--svg", args.svg.as_deref()),
            ("--wav", args.wav.as_deref()),
            ("--area", args.area.as_deref()),
        ],
    )?;
    let speaker = super::load_speaker(args.speaker.as_ref())?;
    let model = Model::new(&speaker)?;
    let grid = TractGrid::new(&model, &TractSettings::for_speaker(&speaker))?;
    let model = if args.tooth_stop {
        model.with_tooth_stop(Some(grid.tooth_stop(TOOTH_STOP_STIFFNESS)))
    } else {
        model
    };
    let mut solver = FormantSolver::new(TransferSettings::default(), FormantSettings::default())?;
    let map = model.map_from_pairs(&parse_activations(&args.activation)?)?;
    let settings = SimulatorSettings {
        step_s: args.step_ms / 1000.0,
        ..Default::default()
    };
    let mut sim = Simulator::new(&model, settings)?;
    let steps = (args.duration / settings.step_s).round().max(1.0) as usize;
    let every = ((args.frame_ms / args.step_ms).round() as usize).max(1);
    let mut tracts: Vec<(f64, AreaFunction)> = Vec::new();
    let mut frame = |t: f64, x: &[vtinv::model::V3]| -> Result<Frame, Error> {
        let volume_errors = model.volume_errors(x);
        let max_volume_error = volume_errors.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let af = area_function_of(&grid.area_function(&model, x, &map)?)?;
        let formants = solver.formants(&af);
        let out = Frame {
            time_s: t,
            nodes: x.iter().map(|p| [p.x, p.y, p.z]).collect(),
            points: model.named_points(x),
            volume_errors,
            max_volume_error,
            formants_hz: formants.frequencies().to_vec(),
            tract_length_cm: af.total_length_cm(),
        };
        tracts.push((t, af));
        Ok(out)
    };
    let mut frames = vec![frame(0.0, sim.positions())?];
    for k in 1..=steps {
        sim.step(&map)?;
        if k % every == 0 || k == steps {
            frames.push(frame(sim.time(), sim.positions())?);
        }
    }
    let last = frames.last().map(|f| f.max_volume_error).unwrap_or(0.0);
    let last_formants: Vec<f64> = frames
        .last()
        .map(|f| f.formants_hz.clone())
        .unwrap_or_default();
    // The synthesis for --wav can still fail after --svg and --area are staged.
    let mut outputs = super::Outputs::default();
    if let Some(path) = &args.svg {
        let title = format!("{} after {:.3} s", args.activation, sim.time());
        let picture = picture(&model, sim.positions(), &tracts, &title)?;
        outputs.stage_bytes(path, picture.as_bytes())?;
    }
    if let Some(path) = &args.area {
        let mut text = String::from("time_s,section,length_cm,area_cm2\n");
        for (t, af) in &tracts {
            for (i, sec) in af.sections().iter().enumerate() {
                text.push_str(&format!(
                    "{t:.4},{i},{:.5},{:.5}\n",
                    sec.length_cm, sec.area_cm2
                ));
            }
        }
        outputs.stage_bytes(path, text.as_bytes())?;
    }
    if let Some(path) = &args.wav {
        let synthesis = SynthesisSettings {
            sample_rate_hz: args.sample_rate,
            ..Default::default()
        };
        let f0 = args.f0;
        let mut samples = synthesize(&tracts, &|_| f0, sim.time(), &synthesis)?;
        normalize_peak(&mut samples, 0.9);
        outputs.stage_bytes(path, &encode_wav(path, &samples, args.sample_rate)?)?;
    }
    if let Some(path) = &args.out {
        let run = Run {
            version: vtinv::VERSION,
            speaker: &model.speaker_name,
            units: "cm, s (incisor frame: x anterior, y up, z left)",
            step_s: settings.step_s,
            muscles: model.muscle_names(),
            activations: map.clone(),
            frames,
            tooth_stop: args.tooth_stop,
        };
        outputs.stage_json(path, &run)?;
    }
    let mut text = String::new();
    let p = model.named_points(sim.positions());
    let r = model.named_points(&model.body.rest);
    outln!(
        text,
        "simulated {:.3} s in {} steps of {} ms",
        sim.time(),
        steps,
        args.step_ms
    );
    for name in [
        "tongue_tip",
        "tongue_blade",
        "tongue_dorsum",
        "tongue_back",
        "jaw_incisor",
        "hyoid",
    ] {
        if let (Some(a), Some(b)) = (r.get(name), p.get(name)) {
            outln!(
                text,
                "  {name:<14} moved ({:+.2}, {:+.2}) mm",
                10.0 * (b[0] - a[0]),
                10.0 * (b[1] - a[1])
            );
        }
    }
    let shown: Vec<String> = last_formants
        .iter()
        .take(4)
        .map(|f| format!("{f:.0}"))
        .collect();
    outln!(
        text,
        "  formants at the end: {} Hz",
        if shown.is_empty() {
            "none (closed tract)".into()
        } else {
            shown.join(", ")
        }
    );
    outln!(
        text,
        "  largest mesh volume error at the end: {:.2} %",
        100.0 * last
    );
    super::print_stdout(&text)?;
    outputs.commit()
}

/// The rest and final midsagittal shapes, and the last frame's area and transfer functions.
fn picture(
    model: &Model,
    last: &[vtinv::model::V3],
    tracts: &[(f64, AreaFunction)],
    title: &str,
) -> Result<String, Error> {
    let mut svg = Svg::new(1180.0, 620.0);
    let shape = Panel::equal_aspect(60.0, 40.0, 520.0, 540.0, (-11.0, 2.0), (-11.0, 3.0));
    svg.axes(&shape, "x (cm, anterior)", "y (cm)", title);
    render::draw_midsagittal(&mut svg, &shape, model, &model.body.rest, "#1f77b4", true);
    render::draw_midsagittal(&mut svg, &shape, model, last, "#d62728", false);
    svg.legend(420.0, 60.0, "#1f77b4", "rest");
    svg.legend(420.0, 76.0, "#d62728", "last frame");
    if let Some((_, af)) = tracts.last() {
        let area = area_function_panel(690.0, 40.0, 440.0, 230.0, af);
        draw_area_function(&mut svg, &area, af);
        let settings = TransferSettings::default();
        let spec = spectrum(af, &settings, 5000.0, 500)?;
        let formants = vtinv::acoustics::formants(af, &settings, &FormantSettings::default())?;
        let tf = transfer_function_panel(690.0, 350.0, 440.0, 230.0, &spec);
        draw_transfer_function(&mut svg, &tf, &spec, &formants);
    }
    Ok(svg.finish())
}
