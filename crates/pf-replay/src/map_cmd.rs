//! `pf-replay map export IN -o OUT.yaml [--mode trinary|scale|raw] [--origin X,Y]`: writes
//! any map we hold (`wean.dat`-format, ROS YAML, or the `/map` of an MCAP) as a ROS
//! map_server map (YAML + PGM) that map_server and nav2 load. `pf-replay map build`: a map
//! from a recording's scans at known poses ([`build`]). `pf-replay map floorplan`: writes
//! the simulator's generated floor plan (the demo's office, or its `twin` look-alike).

pub mod build;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::builder::TypedValueParser;
use clap::{Args, Subcommand};
use pf_maps::{MapMode, PlacedMap, write_ros_map};

/// Map files in and out.
#[derive(Debug, Args)]
pub struct MapArgs {
    #[command(subcommand)]
    pub command: MapCommand,
}

/// The `map` subcommands.
#[derive(Debug, Subcommand)]
pub enum MapCommand {
    /// Write a map (wean.dat, ROS YAML, or an MCAP's /map) as ROS map_server YAML + PGM.
    Export(ExportArgs),
    /// Build an occupancy grid from a recording's scans at known poses (log odds).
    Build(build::BuildArgs),
    /// Write a generated floor plan (wean.dat format): the demo's office, or the `twin`
    /// building whose halves are exact look-alikes (the `symmetric` scenario's test map).
    Floorplan(FloorplanArgs),
}

/// `pf-replay map floorplan`.
#[derive(Debug, Args)]
pub struct FloorplanArgs {
    /// The map file to write (wean.dat format, replaced atomically).
    #[arg(short, long, value_name = "MAP.dat")]
    pub output: PathBuf,
    /// office: the shipped demo's map (with the default seed); twin: the same kind of
    /// building made 180-degree symmetric but for two cabinets in its south corridor.
    #[arg(
        long,
        default_value = "office",
        value_parser = clap::builder::PossibleValuesParser::new(pf_sim::floorplan::Layout::NAMES)
            .try_map(|s: String| s.parse::<pf_sim::floorplan::Layout>())
    )]
    pub layout: pf_sim::floorplan::Layout,
    /// Seed of the random layout (default: the shipped demo's).
    #[arg(long, default_value_t = crate::demo::data::FLOORPLAN_SEED)]
    pub seed: u64,
}

/// `pf-replay map export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The map: a `wean.dat`-format file, a ROS map `.yaml`, or an `.mcap` with a /map grid.
    pub input: PathBuf,
    /// The YAML file to write; the image goes beside it with the extension `.pgm`.
    #[arg(short, long)]
    pub output: PathBuf,
    /// trinary (map_saver's 254 free / 0 occupied / 205 unknown, what AMCL expects), raw
    /// (the occupancy percent itself: loads back identical), or scale.
    #[arg(
        long,
        default_value = "trinary",
        value_parser = clap::builder::PossibleValuesParser::new(MapMode::NAMES)
            .try_map(|s: String| s.parse::<MapMode>())
    )]
    pub mode: MapMode,
    /// Put the map's lower-left corner here (x,y in metres) instead of where it is.
    #[arg(long, value_name = "X,Y", value_parser = parse_origin, allow_hyphen_values = true)]
    pub origin: Option<(f64, f64)>,
}

/// `X,Y` in metres, both finite (`--origin 5` used to panic on the missing y).
fn parse_origin(text: &str) -> Result<(f64, f64), String> {
    let expected = || format!("{text:?}: expected X,Y in metres, e.g. -20,-5");
    let (x, y) = text.split_once(',').ok_or_else(expected)?;
    let number = |v: &str| v.trim().parse::<f64>().ok().filter(|v| v.is_finite());
    match (number(x), number(y)) {
        (Some(x), Some(y)) => Ok((x, y)),
        _ => Err(expected()),
    }
}

/// Runs `pf-replay map ...`.
pub fn execute(args: MapArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        MapCommand::Export(args) => export(&args),
        MapCommand::Build(args) => build::execute(&args),
        MapCommand::Floorplan(args) => floorplan(&args),
    }
}

fn floorplan(args: &FloorplanArgs) -> anyhow::Result<ExitCode> {
    let plan = pf_sim::floorplan::generate(&pf_sim::floorplan::FloorPlanConfig {
        seed: args.seed,
        layout: args.layout,
        ..Default::default()
    });
    let map = robotlog::MapFile::new(
        plan.width,
        plan.height,
        plan.resolution_cm,
        plan.free_probability,
    )?;
    pf_sim::output::write_atomically(&args.output, &map.to_text(), &[])?;
    eprintln!(
        "{} floor plan (seed {}) -> {}: {} x {} cells of {} cm",
        args.layout.name(),
        args.seed,
        args.output.display(),
        plan.width,
        plan.height,
        plan.resolution_cm
    );
    Ok(ExitCode::SUCCESS)
}

fn export(args: &ExportArgs) -> anyhow::Result<ExitCode> {
    let image = args.output.with_extension("pgm");
    let input = args.input.canonicalize().unwrap_or(args.input.clone());
    for out in [&args.output, &image] {
        if out.canonicalize().is_ok_and(|o| o == input) {
            bail!("{}: refusing to write over the input", out.display());
        }
    }
    let mut map = PlacedMap::open(&args.input)
        .with_context(|| format!("reading the map {}", args.input.display()))?;
    if let Some(origin) = args.origin {
        (map.origin_x_m, map.origin_y_m) = origin;
    }
    let image = write_ros_map(&args.output, &map, args.mode)
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "{} -> {} + {}: {} x {} cells of {} m, origin ({}, {}) m",
        args.input.display(),
        args.output.display(),
        image.display(),
        map.grid.width,
        map.grid.height,
        map.grid.resolution_m,
        map.origin_x_m,
        map.origin_y_m
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_origin_is_two_finite_numbers() {
        assert_eq!(parse_origin("-20,-5"), Ok((-20.0, -5.0)));
        assert_eq!(parse_origin(" 1.5 , 2 "), Ok((1.5, 2.0)));
        for bad in ["5", "1,2,3", "1,", "a,b", "inf,0", ""] {
            let e = parse_origin(bad).unwrap_err();
            assert!(e.contains("expected X,Y"), "{bad}: {e}");
        }
    }
}
