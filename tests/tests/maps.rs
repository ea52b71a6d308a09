//! End-to-end tests of map files: the Wean map written as a ROS map loads back to the same
//! grid, exported again gives the same files, and a ROS map given to the converter lands
//! on /map at its origin.

#![allow(clippy::unwrap_used)]

use pf_maps::{self as map_io, PlacedMap, percent_from_free};
use pf_msgs::foxglove::Grid;
use pf_msgs::{MapGrid, MessageReader, topics};

fn percents(grid: &MapGrid) -> Vec<i8> {
    grid.free_probability
        .iter()
        .map(|&f| percent_from_free(f))
        .collect()
}

fn convert(log: &std::path::Path, map: Option<&std::path::Path>, output: &std::path::Path) {
    robotlog2mcap::convert(&robotlog2mcap::ConvertOptions {
        log: log.to_owned(),
        map: map.map(std::path::Path::to_owned),
        output: output.to_owned(),
        lenient: false,
        compression: pf_msgs::Compression::Zstd,
        progress: false,
    })
    .unwrap();
}

fn map_export(input: &std::path::Path, output: &std::path::Path, mode: &str) {
    let code = pf_replay::cli::run_from_args([
        "pf-replay".as_ref(),
        "map".as_ref(),
        "export".as_ref(),
        input.as_os_str(),
        "-o".as_ref(),
        output.as_os_str(),
        "--mode".as_ref(),
        mode.as_ref(),
    ])
    .unwrap();
    assert_eq!(code, std::process::ExitCode::SUCCESS);
}

#[test]
#[cfg_attr(
    not(has_wean_data),
    ignore = "needs ../shared/data/wean or WEAN_DATA_DIR"
)]
fn the_wean_map_as_a_ros_map_loads_back_to_the_same_grid() {
    let Some(dir) = pf_tests::wean_dir() else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let wean = map_io::load_placed(&dir.join("wean.dat")).unwrap().grid;
    let raw = out.path().join("wean-raw.yaml");
    map_export(&dir.join("wean.dat"), &raw, "raw");
    let back = map_io::load_placed(&raw).unwrap().grid;
    assert_eq!(
        (back.width, back.height, back.resolution_m),
        (800, 800, 0.1)
    );
    assert_eq!(percents(&back), percents(&wean));

    // Trinary is map_saver's format: exporting what it loads gives the same bytes again.
    let trinary = out.path().join("wean.yaml");
    map_export(&dir.join("wean.dat"), &trinary, "trinary");
    let again = out.path().join("again.yaml");
    map_export(&trinary, &again, "trinary");
    assert_eq!(
        std::fs::read(out.path().join("wean.pgm")).unwrap(),
        std::fs::read(out.path().join("again.pgm")).unwrap()
    );
    let t = map_io::load_placed(&trinary).unwrap().grid;
    assert!(percents(&t).iter().all(|p| [-1, 0, 100].contains(p)));
    // Trinary keeps every cell's class: occupied above 65 %, free below 19.6 %.
    for (a, b) in percents(&wean).iter().zip(percents(&t)) {
        let class = |p: i8| {
            if p < 0 {
                -1
            } else if p > 65 {
                100
            } else if p < 20 {
                0
            } else {
                -1
            }
        };
        assert_eq!(class(*a), b);
    }
}

#[test]
fn a_ros_map_given_to_the_converter_lands_on_map_at_its_origin() {
    let dir = tempfile::tempdir().unwrap();
    let map = PlacedMap {
        grid: MapGrid {
            width: 3,
            height: 2,
            resolution_m: 0.05,
            free_probability: vec![1.0, 0.0, -1.0, 1.0, 1.0, 0.0],
        },
        origin_x_m: -10.0,
        origin_y_m: -2.5,
    };
    let yaml = dir.path().join("m.yaml");
    map_io::write_ros_map(&yaml, &map, map_io::ros::MapMode::Trinary).unwrap();
    let log = dir.path().join("tiny.log");
    std::fs::write(&log, "ODOM 0 0 0 0 0 0 1 h 1\n").unwrap();
    let mcap = dir.path().join("tiny.mcap");
    convert(&log, Some(&yaml), &mcap);
    let grid: Grid = MessageReader::open(&mcap)
        .unwrap()
        .map(|m| m.unwrap())
        .find(|m| m.topic() == topics::MAP)
        .unwrap()
        .decode()
        .unwrap();
    assert_eq!((grid.pose.position.x, grid.pose.position.y), (-10.0, -2.5));
    assert_eq!(PlacedMap::from_mcap(&mcap).unwrap(), map);
    pf_tests::assert_mcap_check(&mcap, &["/map:foxglove.Grid"]);
}

/// A recording whose `/map` has an origin (converted with a ROS `--map`) replays in the
/// `map` frame as with that map given as `--map`: the run takes the channel's origin too
/// (it used to take the grid and drop the origin, so every pose came out shifted).
#[test]
fn a_recordings_map_is_replayed_at_its_origin() {
    let dir = tempfile::tempdir().unwrap();
    let demo = pf_tests::workspace_root().join("data/demo");
    let yaml = dir.path().join("shifted.yaml");
    let code = pf_replay::cli::run_from_args([
        "pf-replay".as_ref(),
        "map".as_ref(),
        "export".as_ref(),
        demo.join("demo_map.dat").as_os_str(),
        "-o".as_ref(),
        yaml.as_os_str(),
        "--mode".as_ref(),
        "raw".as_ref(),
        "--origin".as_ref(),
        "-5,3".as_ref(),
    ])
    .unwrap();
    assert_eq!(code, std::process::ExitCode::SUCCESS);
    let recording = dir.path().join("demo.mcap");
    convert(&demo.join("demo.log"), Some(&yaml), &recording);
    let run = |out: &std::path::Path, map: Option<&std::path::Path>| {
        let mut args: Vec<&std::ffi::OsStr> = vec![
            "pf-replay".as_ref(),
            "run".as_ref(),
            recording.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            "--end".as_ref(),
            "15".as_ref(),
            "--particles".as_ref(),
            "500".as_ref(),
            "--cache-dir".as_ref(),
            dir.path().as_os_str(),
            "-q".as_ref(),
        ];
        if let Some(map) = map {
            args.extend(["--map".as_ref(), map.as_os_str()]);
        }
        let code = pf_replay::cli::run_from_args(args).unwrap();
        assert_eq!(code, std::process::ExitCode::SUCCESS);
        MessageReader::open(out)
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| m.topic() == topics::PF_POSE)
            .map(|m| m.data.to_vec())
            .collect::<Vec<_>>()
    };
    let from_channel = run(&dir.path().join("channel.mcap"), None);
    let from_file = run(&dir.path().join("file.mcap"), Some(&yaml));
    assert!(!from_channel.is_empty());
    assert!(from_channel == from_file, "the /map origin was not applied");
}

/// Builds the ACES map from the log's corrected poses and checks it against the log's own
/// scans: the end points of the hits land on (or next to) occupied cells.
#[test]
#[cfg_attr(
    not(has_carmen_data),
    ignore = "needs ../shared/data/carmen or CARMEN_DATA_DIR"
)]
fn a_map_built_from_corrected_poses_has_walls_where_the_scans_end() {
    let Some(dir) = pf_tests::carmen_dir() else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let mcap = out.path().join("aces.mcap");
    convert(&dir.join("aces-corrected.log.gz"), None, &mcap);
    let yaml = out.path().join("aces.yaml");
    let built = out.path().join("aces-map.mcap");
    let code =
        crate::support::map_build(&mcap, &yaml, &["--mcap".as_ref(), built.as_os_str()]).unwrap();
    assert_eq!(code, std::process::ExitCode::SUCCESS);
    pf_tests::assert_mcap_check(&built, &["/map:foxglove.Grid"]);
    let map = map_io::load_placed(&yaml).unwrap();
    // The MCAP keeps the percents, the trinary PGM their classes.
    let from_mcap = PlacedMap::from_mcap(&built).unwrap();
    assert_eq!(
        (
            from_mcap.grid.width,
            from_mcap.grid.height,
            from_mcap.origin_x_m,
            from_mcap.origin_y_m
        ),
        (
            map.grid.width,
            map.grid.height,
            map.origin_x_m,
            map.origin_y_m
        )
    );
    let class = |p: i8| {
        if p < 0 {
            -1
        } else if p > 65 {
            100
        } else if p < 20 {
            0
        } else {
            -1
        }
    };
    let same = percents(&from_mcap.grid)
        .iter()
        .zip(percents(&map.grid))
        .all(|(a, b)| class(*a) == b);
    assert!(same, "the PGM's classes differ from the MCAP's percents");
    let occupied = |x: f64, y: f64| {
        let r = map.grid.resolution_m;
        let (cx, cy) = (
            ((x - map.origin_x_m) / r).floor() as i64,
            ((y - map.origin_y_m) / r).floor() as i64,
        );
        (-1..=1).any(|dy| {
            (-1..=1).any(|dx| {
                let (i, j) = (cx + dx, cy + dy);
                i >= 0
                    && j >= 0
                    && (i as usize) < map.grid.width
                    && (j as usize) < map.grid.height
                    && percent_from_free(
                        map.grid.free_probability[j as usize * map.grid.width + i as usize],
                    ) == 100
            })
        })
    };
    let (mut hits, mut on_walls) = (0u32, 0u32);
    let mut scans = MessageReader::open_with_order(&mcap, pf_msgs::ReadOrder::File)
        .unwrap()
        .map(|m| m.unwrap());
    let mut index = 0;
    while let Some(m) = scans.next() {
        if m.topic() != "/scan" {
            continue;
        }
        let scan: pf_msgs::foxglove::LaserScan = m.decode().unwrap();
        // The pose follows its scan in file order.
        let p: pf_msgs::foxglove::PoseInFrame = scans
            .find(|m| m.topic() == "/reference_pose")
            .unwrap()
            .decode()
            .unwrap();
        index += 1;
        if index % 20 != 0 {
            continue;
        }
        let step = (scan.end_angle - scan.start_angle) / (scan.ranges.len() - 1) as f64;
        let yaw = p.pose.orientation.yaw();
        for (i, &z) in scan.ranges.iter().enumerate().step_by(5) {
            if z < 30.0 {
                let b = yaw + scan.start_angle + step * i as f64;
                hits += 1;
                on_walls += u32::from(occupied(
                    p.pose.position.x + z * b.cos(),
                    p.pose.position.y + z * b.sin(),
                ));
            }
        }
    }
    let fraction = f64::from(on_walls) / f64::from(hits);
    eprintln!(
        "ACES: {on_walls} of {hits} scan end points on a wall cell (+-1 cell): {fraction:.3}"
    );
    assert!(hits > 500 && fraction > 0.9, "{on_walls} of {hits}");
}

/// `map build` read the laser mount only from `/tf`, where no recording of ours states it
/// (the converters and the simulator write it on `/tf_static`), so it mapped every scan from
/// the robot's centre, 25 cm behind the Wean laser: on this run 34 % of the built walls fell
/// on the map's walls, 52 % with the mount.
#[test]
fn a_map_built_from_a_simulated_run_uses_the_recorded_laser_mount() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim.mcap");
    crate::support::simulate_demo(&sim, "3", "30", &[]);
    let yaml = dir.path().join("built.yaml");
    let args = ["--pose-topic", "/ground_truth", "--resolution", "0.1"].map(std::ffi::OsStr::new);
    let code = crate::support::map_build(&sim, &yaml, &args).unwrap();
    assert_eq!(code, std::process::ExitCode::SUCCESS);
    let built = map_io::load_placed(&yaml).unwrap();
    let truth =
        map_io::load_placed(&pf_tests::workspace_root().join("data/demo/demo_map.dat")).unwrap();
    let occupied = |m: &PlacedMap, x: f64, y: f64| {
        let r = m.grid.resolution_m;
        let (i, j) = (
            ((x - m.origin_x_m) / r).floor(),
            ((y - m.origin_y_m) / r).floor(),
        );
        i >= 0.0
            && j >= 0.0
            && (i as usize) < m.grid.width
            && (j as usize) < m.grid.height
            && percent_from_free(m.grid.free_probability[j as usize * m.grid.width + i as usize])
                >= 65
    };
    let (mut walls, mut on_truth) = (0u32, 0u32);
    let r = built.grid.resolution_m;
    for j in 0..built.grid.height {
        for i in 0..built.grid.width {
            let x = built.origin_x_m + (i as f64 + 0.5) * r;
            let y = built.origin_y_m + (j as f64 + 0.5) * r;
            if occupied(&built, x, y) {
                walls += 1;
                on_truth += u32::from(occupied(&truth, x, y));
            }
        }
    }
    let share = f64::from(on_truth) / f64::from(walls.max(1));
    assert!(
        walls > 500 && share > 0.45,
        "{on_truth} of {walls} built walls on the map's"
    );
    // Without poses of its own (no /reference_pose) the error says how to get some.
    let err = crate::support::map_build(&sim, &yaml, &[]).unwrap_err();
    let err = format!("{err:#}");
    assert!(
        err.contains("no poses on /reference_pose") && err.contains("--poses-from"),
        "{err}"
    );
}
