//! Valid small files, mutated at random (tokens and lines deleted,
//! duplicated, swapped or corrupted, random bytes inserted, truncation):
//! every reader returns `Ok` or `Err` and never panics. The fuzz targets in
//! `fuzz/` search the same readers' inputs with coverage guidance; these
//! run in the normal test suite.

use diptych_datasets::carmen::{CarmenReadOptions, CarmenStreamOptions, read_carmen};
use diptych_datasets::mrclam::{MrclamText, parse_mrclam};
use diptych_datasets::relations::read_relations;
use diptych_datasets::stream_embedded::{embedded_stream, mrclam7_robot1_text, victoria_park_text};
use diptych_datasets::stream_io::{stream_from_json, stream_to_json};
use diptych_datasets::victoria::{VictoriaParkText, parse_victoria_park};
use diptych_datasets::{Format, ReadOptions, embedded, read_graph_bytes, tum};
use proptest::prelude::*;
use std::io::Read;
use std::path::Path;

fn head(text: &str, lines: usize) -> String {
    text.lines().take(lines).map(|l| format!("{l}\n")).collect()
}

fn seeds() -> Vec<Vec<u8>> {
    let text = |name: &str| embedded::graph(name).expect("embedded").text;
    vec![
        text("pose2example").as_bytes().to_vec(),
        text("tinygrid3d").as_bytes().to_vec(),
        head(text("w100"), 40).into_bytes(),
        head(text("example"), 30).into_bytes(),
        head(text("victoria-park"), 40).into_bytes(),
        b"EDGE3 0 1 1 2 3 0.1 0.2 0.3 10 0 0 0 0 0 10 0 0 0 0 10 0 0 0 100 0 0 100 0 25\n\
          EDGE3 2 1 1 2 3 0.1 0.2 0.3\nPOINT3 1 0 1 2 3 10 0 0 10 0 10\n"
            .to_vec(),
        b"VERTEX_SE2 0 0 0 0\nVERTEX_XY 1 2 3\nFIX 0\nEDGE_SE2_XY 0 1 2 3 5 0 5\n\
          VERTEX_SE3:QUAT 2 0 0 0 0 0 0 1\nVERTEX_TRACKXYZ 3 1 1 1\nEDGE_SE3_TRACKXYZ 2 3 0 1 1 1 1 0 0 1 0 1\n"
            .to_vec(),
        b"# t x y z qx qy qz qw\n0 1 2 3 0 0 0 1\n0.5 1 2 3 0.5 0.5 0.5 0.5\n".to_vec(),
    ]
}

/// The readers of streams and laser logs, each with a small valid input:
/// a multi-file dataset is its texts joined by NUL bytes, in the order of
/// its text struct's fields (as the fuzz targets split them).
#[derive(Clone, Copy, Debug)]
enum StreamReader {
    StreamJson,
    Mrclam,
    VictoriaPark,
    Carmen,
    Relations,
}

const STREAM_READERS: [StreamReader; 5] = [
    StreamReader::StreamJson,
    StreamReader::Mrclam,
    StreamReader::VictoriaPark,
    StreamReader::Carmen,
    StreamReader::Relations,
];

fn joined(texts: &[(&str, usize)]) -> Vec<u8> {
    let heads: Vec<String> = texts.iter().map(|&(t, lines)| head(t, lines)).collect();
    heads.join("\0").into_bytes()
}

fn stream_seed(reader: StreamReader) -> Vec<u8> {
    match reader {
        StreamReader::StreamJson => {
            let mut stream = embedded_stream("mrclam7-r1")
                .expect("known")
                .expect("reads");
            stream.steps.truncate(20);
            stream.truth = None;
            stream_to_json(&stream).expect("json").into_bytes()
        }
        StreamReader::Mrclam => {
            let t = mrclam7_robot1_text();
            // Ground truth at 100 Hz from 6 s before the first odometry.
            joined(&[
                (t.barcodes, 25),
                (t.landmarks, 25),
                (t.odometry, 25),
                (t.measurements, 25),
                (t.groundtruth, 900),
            ])
        }
        StreamReader::VictoriaPark => {
            let t = victoria_park_text();
            // Three scans and their 25 detections.
            joined(&[
                (t.controls, 25),
                (t.scans, 4),
                (t.observations, 26),
                (t.gps, 3),
            ])
        }
        StreamReader::Carmen => {
            let log = embedded::laser_log("intel").expect("embedded");
            let mut text = String::new();
            flate2::read::GzDecoder::new(log.bytes)
                .take(40_000)
                .read_to_string(&mut text)
                .expect("gzip");
            head(&text, 12).into_bytes()
        }
        StreamReader::Relations => head(
            embedded::laser_log("intel").expect("embedded").relations,
            20,
        )
        .into_bytes(),
    }
}

fn parts(bytes: &[u8], n: usize) -> Vec<String> {
    let mut parts: Vec<String> = bytes
        .split(|&b| b == 0)
        .map(|p| String::from_utf8_lossy(p).into_owned())
        .collect();
    parts.resize(n.max(parts.len()), String::new());
    parts
}

/// Runs `reader` on `bytes`, and whatever it reads through the stream's own
/// validation: whether the input was read and is valid. A panic is the only
/// failure.
fn read_stream_input(reader: StreamReader, bytes: &[u8]) -> bool {
    let label = Path::new("mutated");
    match reader {
        StreamReader::StreamJson => stream_from_json(&String::from_utf8_lossy(bytes), label)
            .is_ok_and(|stream| stream.validate().is_ok()),
        StreamReader::Mrclam => {
            let p = parts(bytes, 5);
            let text = MrclamText {
                barcodes: &p[0],
                landmarks: &p[1],
                odometry: &p[2],
                measurements: &p[3],
                groundtruth: &p[4],
            };
            parse_mrclam(&text, label, 1).is_ok_and(|read| read.stream.validate().is_ok())
        }
        StreamReader::VictoriaPark => {
            let p = parts(bytes, 4);
            let text = VictoriaParkText {
                controls: &p[0],
                scans: &p[1],
                observations: &p[2],
                gps: &p[3],
            };
            parse_victoria_park(&text, label).is_ok_and(|stream| stream.validate().is_ok())
        }
        StreamReader::Carmen => {
            read_carmen(bytes, label, &CarmenReadOptions::default()).is_ok_and(|log| {
                log.to_stream(&CarmenStreamOptions::default())
                    .is_ok_and(|stream| stream.validate().is_ok())
            })
        }
        StreamReader::Relations => read_relations(&String::from_utf8_lossy(bytes), label)
            .is_ok_and(|relations| !relations.is_empty()),
    }
}

#[test]
fn every_unmutated_stream_seed_reads() {
    for reader in STREAM_READERS {
        assert!(
            read_stream_input(reader, &stream_seed(reader)),
            "{reader:?}"
        );
    }
}

const REPLACEMENTS: &[&str] = &[
    "nan",
    "inf",
    "-1",
    "1e309",
    "0",
    "-0",
    "99999999999999999999999",
    "#",
    "VERTEX_SE2",
    "EDGE2",
    "FIX",
    "x",
    "",
];

#[derive(Clone, Debug)]
struct Mutation {
    op: u8,
    a: usize,
    b: usize,
    bytes: Vec<u8>,
}

fn mutation() -> impl Strategy<Value = Mutation> {
    (
        0u8..9,
        any::<usize>(),
        any::<usize>(),
        prop::collection::vec(any::<u8>(), 0..6),
    )
        .prop_map(|(op, a, b, bytes)| Mutation { op, a, b, bytes })
}

fn split_lines(text: &[u8]) -> Vec<Vec<u8>> {
    text.split(|&c| c == b'\n').map(<[u8]>::to_vec).collect()
}

fn join_lines(lines: &[Vec<u8>]) -> Vec<u8> {
    lines.join(&b'\n')
}

fn mutate_token(line: &[u8], m: &Mutation) -> Vec<u8> {
    let mut tokens: Vec<Vec<u8>> = line.split(|&c| c == b' ').map(<[u8]>::to_vec).collect();
    if tokens.is_empty() {
        return line.to_vec();
    }
    let i = m.b % tokens.len();
    match m.op % 3 {
        0 => {
            tokens.remove(i);
        }
        1 => {
            let t = tokens[i].clone();
            tokens.insert(i, t);
        }
        _ => tokens[i] = REPLACEMENTS[m.a % REPLACEMENTS.len()].as_bytes().to_vec(),
    }
    tokens.join(&b' ')
}

fn apply(text: &mut Vec<u8>, m: &Mutation) {
    let mut lines = split_lines(text);
    let n = lines.len().max(1);
    match m.op {
        0..=2 => {
            let i = m.a % n;
            if let Some(line) = lines.get(i) {
                lines[i] = mutate_token(line, m);
            }
            *text = join_lines(&lines);
        }
        3 if !lines.is_empty() => {
            lines.remove(m.a % n);
            *text = join_lines(&lines);
        }
        4 if !lines.is_empty() => {
            let line = lines[m.a % n].clone();
            lines.insert(m.b % n, line);
            *text = join_lines(&lines);
        }
        5 if !lines.is_empty() => {
            lines.swap(m.a % n, m.b % n);
            *text = join_lines(&lines);
        }
        6 => {
            let at = m.a % (text.len() + 1);
            text.splice(at..at, m.bytes.iter().copied());
        }
        7 => text.truncate(m.a % (text.len() + 1)),
        _ => {
            if !text.is_empty() {
                let at = m.a % text.len();
                text[at] = m.bytes.first().copied().unwrap_or(0xff);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn readers_never_panic(seed in 0usize..8, mutations in prop::collection::vec(mutation(), 1..6)) {
        let seeds = seeds();
        let mut text = seeds[seed % seeds.len()].clone();
        for m in &mutations {
            apply(&mut text, m);
        }
        let lenient = ReadOptions { lenient: true, ..ReadOptions::default() };
        let formats = [None, Some(Format::G2o), Some(Format::Toro), Some(Format::Isam), Some(Format::IsamCovariance), Some(Format::Tum)];
        for format in formats {
            for options in [ReadOptions::default(), lenient] {
                // Ok or Err are both fine; a panic fails the test.
                let _ = read_graph_bytes(&text, "mutated", format, &options);
            }
        }
        if let Ok(s) = std::str::from_utf8(&text) {
            let _ = tum::read_trajectory(s, "mutated".as_ref());
            let _ = Format::detect(s);
        }
    }

    #[test]
    fn stream_and_laser_readers_never_panic(
        reader in 0usize..STREAM_READERS.len(),
        mutations in prop::collection::vec(mutation(), 1..6),
    ) {
        let reader = STREAM_READERS[reader];
        let mut bytes = stream_seed(reader);
        for m in &mutations {
            apply(&mut bytes, m);
        }
        // Read or refused are both fine; a panic fails the test.
        read_stream_input(reader, &bytes);
    }
}
