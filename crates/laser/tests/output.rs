mod common;

use common::{Room, laser};
use diptych_geometry::Se2;
use diptych_laser::{
    CellState, InverseSensorModel, LaserError, MapImage, OccupancyGrid, read_map_server,
    write_map_server, write_png,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("diptych-laser-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn office_grid() -> OccupancyGrid {
    let room = Room::office();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut grid = OccupancyGrid::new(0.05).unwrap();
    for pose in [
        Se2::new(0.0, 0.0, 0.0),
        Se2::new(-2.0, 1.0, 1.0),
        Se2::new(3.0, -2.0, 2.0),
    ] {
        for _ in 0..3 {
            let scan = room.scan(&pose, &laser(), 0.01, &mut rng);
            InverseSensorModel::default()
                .integrate(&mut grid, &scan, &pose)
                .unwrap();
        }
    }
    grid
}

#[test]
fn map_server_pair_round_trips_every_cell_state() {
    let grid = office_grid();
    let dir = scratch("roundtrip");
    let (pgm, yaml) = write_map_server(&grid, &dir.join("office")).unwrap();
    let read = read_map_server(&yaml).unwrap();
    let image = MapImage::from_grid(&grid).unwrap();
    assert_eq!(read, image);
    for s in [CellState::Occupied, CellState::Free, CellState::Unknown] {
        assert!(image.states.contains(&s), "no {s:?} cell");
    }
    // Row 0 of the file is the top: the cell at the largest y.
    let bytes = std::fs::read(&pgm).unwrap();
    let header = format!("P5\n{} {}\n255\n", image.width, image.height);
    assert!(bytes.starts_with(header.as_bytes()));
    let top_left = bytes[header.len()];
    let expected = match image.states[(image.height - 1) * image.width] {
        CellState::Occupied => 0,
        CellState::Free => 254,
        CellState::Unknown => 205,
    };
    assert_eq!(top_left, expected);
    // World lookups agree with the grid.
    for k in 0..20 {
        let x = -1.0 + 0.1 * k as f64;
        let c = grid.cell_of(&nalgebra::Vector2::new(x, -4.0 + 0.001));
        let state = CellState::of_probability(grid.probability(c));
        let centre = grid.cell_centre(c);
        assert_eq!(read.state_at(centre.x, centre.y), Some(state));
        let below = grid.cell_centre((c.0, c.1 - 1));
        let wall = [state, read.state_at(below.x, below.y).unwrap()];
        assert!(wall.contains(&CellState::Occupied), "no wall at x = {x}");
    }
    assert_eq!(read.state_at(0.0, 0.0), Some(CellState::Free));
    let text = std::fs::read_to_string(&yaml).unwrap();
    assert!(text.contains("occupied_thresh: 0.65") && text.contains("free_thresh: 0.196"));
    assert!(text.contains("image: office.pgm") && text.contains("negate: 0"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn png_has_the_map_server_grey_levels() {
    let grid = office_grid();
    let dir = scratch("png");
    let path = dir.join("office.png");
    write_png(&grid, &path).unwrap();
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let image = MapImage::from_grid(&grid).unwrap();
    assert_eq!(
        (info.width as usize, info.height as usize),
        (image.width, image.height)
    );
    assert_eq!(&buf[..info.buffer_size()], &image.pixels()[..]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn malformed_files_and_failed_writes_are_typed_errors() {
    let dir = scratch("bad");
    let yaml = dir.join("m.yaml");
    let cases = [
        ("image: m.pgm\nresolution: abc\norigin: [0, 0, 0]\n", 2),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0]\n", 3),
        ("image: m.pgm\nresolution: 0.05\n", 0),
        ("image: m.pgm\nnonsense line\n", 2),
        (
            "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 2\n",
            4,
        ),
    ];
    for (text, line) in cases {
        std::fs::write(&yaml, text).unwrap();
        match read_map_server(&yaml) {
            Err(LaserError::MapFormat { line: l, path, .. }) => {
                assert_eq!((l, path), (line, yaml.clone()), "{text}");
            }
            other => panic!("{text}: {other:?}"),
        }
    }
    std::fs::write(&yaml, "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n").unwrap();
    assert!(matches!(read_map_server(&yaml), Err(LaserError::Io { .. })));
    let pgm = dir.join("m.pgm");
    for (bytes, line) in [
        (&b"P2\n2 2\n255\n"[..], 1),
        (&b"P5\n# comment\n2 x\n255\n"[..], 3),
        (&b"P5\n2 2\n65535\n\0\0"[..], 3),
        (&b"P5\n2 2\n255\n\0\0\0"[..], 0),
    ] {
        std::fs::write(&pgm, bytes).unwrap();
        match read_map_server(&yaml) {
            Err(LaserError::MapFormat { line: l, path, .. }) => {
                assert_eq!((l, path), (line, pgm.clone()))
            }
            other => panic!("{other:?}"),
        }
    }
    let grid = office_grid();
    let missing = dir.join("no-such-dir").join("map");
    assert!(matches!(
        write_map_server(&grid, &missing),
        Err(LaserError::Io { .. })
    ));
    assert!(!missing.with_extension("pgm").exists());
    let empty = OccupancyGrid::new(0.05).unwrap();
    assert!(matches!(
        write_png(&empty, &dir.join("e.png")),
        Err(LaserError::EmptyGrid)
    ));
    assert!(!dir.join("e.png").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}
